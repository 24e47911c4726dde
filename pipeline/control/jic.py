"""Joint impedance control (JIC): tau = K (q_d - q) + D (dq_d - dq) + tau_ff + g(q).

One law, two realisations that tests hold equal:
- `torque()` computes it in numpy (the twin and the hardware backend run it at 1 kHz on measured
  feedback, adding g(q) from their own nominal model);
- `configure_actuators()` + `actuator_ctrl()` split it over MuJoCo's affine actuators
  (force = ctrl + bias_1 q + bias_2 dq) with MuJoCo's gravity compensation added at the joints,
  which lets `mujoco.batch` run the controller inside its threads in the training simulation.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from pipeline.robot.limits import N_JOINTS


@dataclass(frozen=True)
class JointImpedance:
    stiffness: np.ndarray  # K, (7,) Nm/rad
    damping: np.ndarray  # D, (7,) Nms/rad

    def __post_init__(self):
        for name in ("stiffness", "damping"):
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if value.shape != (N_JOINTS,) or np.any(value < 0) or not np.all(np.isfinite(value)):
                raise ValueError(f"JointImpedance.{name} must be {N_JOINTS} finite values >= 0, got {value.tolist()}")
            object.__setattr__(self, name, value)

    def torque(self, q_d, dq_d, q, dq, tau_ff=0.0) -> np.ndarray:
        """The law without gravity compensation (the caller adds its model's g(q))."""
        return self.stiffness * (q_d - q) + self.damping * (dq_d - dq) + tau_ff

    def actuator_ctrl(self, q_d, dq_d, tau_ff=0.0) -> np.ndarray:
        """The state-independent part of the law: MuJoCo adds -K q - D dq as actuator bias."""
        return self.stiffness * q_d + self.damping * dq_d + tau_ff

    def configure_actuators(self, model: mujoco.MjModel) -> None:
        """Turn the model's 7 affine joint actuators into this impedance law."""
        if model.nu < N_JOINTS:
            raise ValueError(f"the model needs {N_JOINTS} joint actuators, it has {model.nu}")
        model.actuator_gainprm[:N_JOINTS, 0] = 1.0
        model.actuator_biasprm[:N_JOINTS, :3] = np.stack([np.zeros(N_JOINTS), -self.stiffness, -self.damping], axis=1)
