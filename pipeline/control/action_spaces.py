"""The 13 action spaces: 5 base spaces x {no integrator, one-step, multi-step}, minus the deltas of JT.

A base space says what its control variable v is and how a target v_d of it becomes a command for
the joint impedance controller:

    limits()           v_min, v_max (arrays of the space's dimension)
    feedback(fb)       v measured now
    command(v_d, fb)   JointCommand for the next policy step
    rate_bound()       the bound of dv/dt that the delta spaces' constant c is expressed in

An integrator says how a policy action a in [-1, 1]^k becomes v_d:

    NoIntegrator       v_d = s(a), s mapping [-1, 1] onto [v_min, v_max]
    OneStepIntegrator  v_d = clip(v + c a dt)        (v: the feedback measured now)
    MultiStepIntegrator v_d = clip(v_d_prev + c a dt) (reset sets v_d_prev = v)

`ActionSpace` composes the two. Everything is batched over N worlds and free of simulator calls, so
the same objects drive the training simulation, the twin and a real robot.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from pipeline.control import rotations
from pipeline.control.ik import joint_velocity_for_twist
from pipeline.robot.kinematics import EndEffectorState
from pipeline.robot.limits import CARTESIAN, JOINT, N_JOINTS, Q_DEFAULT

CommandMode = Literal["position", "velocity", "torque"]


@dataclass
class Feedback:
    """What the robot measures at the start of a policy step, batched over N worlds."""

    q: np.ndarray  # (N, 7) rad
    dq: np.ndarray  # (N, 7) rad/s
    tau: np.ndarray  # (N, 7) Nm: last applied joint torque without gravity compensation
    ee: EndEffectorState  # pose and Jacobian at q

    def select(self, rows) -> "Feedback":
        """The feedback of some worlds (a mask or indices), as copies."""
        return Feedback(self.q[rows], self.dq[rows], self.tau[rows], self.ee.select(rows))

    def with_rows(self, rows, fresh: "Feedback") -> "Feedback":
        """A copy with the given worlds' rows replaced by `fresh` (rows for those worlds only)."""
        def merged(old, new):
            out = old.copy()
            out[rows] = new
            return out

        ee = EndEffectorState(merged(self.ee.position, fresh.ee.position), merged(self.ee.rotation, fresh.ee.rotation),
                              merged(self.ee.jacobian, fresh.ee.jacobian))
        return Feedback(merged(self.q, fresh.q), merged(self.dq, fresh.dq), merged(self.tau, fresh.tau), ee)


@dataclass
class JointCommand:
    """What the joint impedance controller is asked to do during the next policy step."""

    mode: CommandMode  # position: hold q_d = value; velocity: integrate q_d with dq_d = value; torque: tau = value
    value: np.ndarray  # (N, 7)


def _as_joint_vector(value, name) -> np.ndarray:
    array = np.broadcast_to(np.asarray(value, dtype=np.float64), (N_JOINTS,)).copy()
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {array.tolist()}")
    return array


def _limit_joint_velocity(dq_d: np.ndarray, dq_limit: np.ndarray) -> np.ndarray:
    """Scale each world's joint velocity uniformly into the limit box: the direction (and so the
    Cartesian direction of motion) is kept, unlike per-joint clipping."""
    ratio = np.max(np.abs(dq_d) / dq_limit, axis=-1, keepdims=True)
    return dq_d / np.maximum(ratio, 1.0)


class BaseSpace:
    name: str
    mode: CommandMode
    dim: int

    def limits(self) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def feedback(self, fb: Feedback) -> np.ndarray:
        raise NotImplementedError

    def command(self, v_d: np.ndarray, fb: Feedback) -> JointCommand:
        return JointCommand(self.mode, v_d)

    def rate_bound(self) -> np.ndarray:
        raise NotImplementedError

    def centre(self) -> np.ndarray:
        """s(0): the target a fresh policy (a ~ 0) asks for; the middle of the limits by default."""
        low, high = self.limits()
        return (low + high) / 2

    # Shared by every space: s(a) and the clip of the delta spaces.
    def scale(self, a: np.ndarray) -> np.ndarray:
        """s(a): [-1, 0] linearly onto [v_min, centre], [0, 1] onto [centre, v_max]."""
        centre, above, below = self._scale_parts()
        a = np.clip(a, -1.0, 1.0)
        return centre + a * np.where(a >= 0, above, below)

    def _scale_parts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """centre, v_max - centre and centre - v_min, computed once: a space's limits are fixed at
        construction, and at N = 1 (a single Gymnasium env) their five array operations a step count."""
        parts = self.__dict__.get("_scale_parts_cache")
        if parts is None:
            low, high = self.limits()
            centre = self.centre()
            parts = self._scale_parts_cache = (centre, high - centre, centre - low)
        return parts

    def unscale(self, v: np.ndarray) -> np.ndarray:
        """s^-1(v): the action whose target is v (v within the limits), e.g. the action that holds a pose."""
        low, high = self.limits()
        centre = self.centre()
        above, below = high - centre, centre - low
        return np.where(v >= centre, (v - centre) / np.where(above > 0, above, 1.0), (v - centre) / np.where(below > 0, below, 1.0))

    def clip(self, v_d: np.ndarray) -> np.ndarray:
        low, high = self.limits()
        return np.clip(v_d, low, high)

    def advance(self, reference: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """The delta spaces' step: v_d = clip(reference + delta), |delta| <= c * rate_bound * dt."""
        return self.clip(reference + delta)


class JointTorque(BaseSpace):
    """JT: tau = s(a) (+ g(q), added by the backend); no feedback loop outside the policy."""

    name, mode, dim = "jt", "torque", N_JOINTS

    def __init__(self, torque_fraction: float = 1.0):
        self.tau_limit = torque_fraction * JOINT.tau_max

    def limits(self):
        return -self.tau_limit, self.tau_limit

    def feedback(self, fb):
        return fb.tau

    def rate_bound(self):
        return JOINT.dtau_max


class JointPosition(BaseSpace):
    """JP: q_d = s(a) over the joint range; dq_d is q_d's difference at the controller rate."""

    name, mode, dim = "jp", "position", N_JOINTS

    def limits(self):
        return JOINT.q_min, JOINT.q_max

    def centre(self):
        # q_def, where episodes start: the joint range's middle lies 0.79 rad from it in joints 2, 4 and 7,
        # so a fresh policy would first throw the arm there.
        return Q_DEFAULT

    def feedback(self, fb):
        return fb.q

    def rate_bound(self):
        return JOINT.dq_max


class JointVelocity(BaseSpace):
    """JV: dq_d = s(a) within a fraction of Franka's velocity limits; q_d integrates it."""

    name, mode, dim = "jv", "velocity", N_JOINTS

    def __init__(self, velocity_fraction: float = 1.0):
        self.dq_limit = velocity_fraction * JOINT.dq_max

    def limits(self):
        return -self.dq_limit, self.dq_limit

    def feedback(self, fb):
        return fb.dq

    def rate_bound(self):
        return JOINT.ddq_max


class CartesianVelocity(BaseSpace):
    """CV: twist (linear velocity, intrinsic XYZ Euler rates) -> dq_d by damped pseudo-inverse IK
    with a null-space pull to q_def, then as JV."""

    name, mode, dim = "cv", "velocity", 6

    def __init__(self, velocity_fraction=1.0, nullspace_gain=1.0, ik_damping=0.05):
        self.twist_limit = velocity_fraction * np.array([CARTESIAN.v_trans] * 3 + [CARTESIAN.v_rot] * 3)
        self.dq_limit = velocity_fraction * JOINT.dq_max
        self.nullspace_gain, self.ik_damping = nullspace_gain, ik_damping

    def limits(self):
        return -self.twist_limit, self.twist_limit

    def feedback(self, fb):
        twist = rotations.matvec(fb.ee.jacobian, fb.dq)
        return np.concatenate([twist[:, :3], rotations.euler_rates(rotations.euler_xyz(fb.ee.rotation), twist[:, 3:])], axis=-1)

    def rate_bound(self):
        return np.array([CARTESIAN.a_trans] * 3 + [CARTESIAN.a_rot] * 3)

    def command(self, v_d, fb):
        omega = rotations.matvec(rotations.euler_rate_matrix(rotations.euler_xyz(fb.ee.rotation)), v_d[:, 3:])
        return self._joint_velocity(np.concatenate([v_d[:, :3], omega], axis=-1), fb)

    def _joint_velocity(self, twist, fb) -> JointCommand:
        dq_d = joint_velocity_for_twist(fb.ee.jacobian, twist, fb.q, Q_DEFAULT, self.nullspace_gain, self.ik_damping)
        return JointCommand("velocity", _limit_joint_velocity(dq_d, self.dq_limit))


class CartesianPosition(CartesianVelocity):
    """CP: pose target (position in a workspace box, 6D rotation) -> twist = K_p (x_d - x), clipped to
    the Cartesian velocity limits, then as CV."""

    name, mode, dim = "cp", "velocity", 9

    def __init__(self, position_min, position_max, pose_gain=5.0, velocity_fraction=1.0, nullspace_gain=1.0, ik_damping=0.05,
                 default_pose: np.ndarray | None = None):
        super().__init__(velocity_fraction, nullspace_gain, ik_damping)
        self.position_min, self.position_max = np.asarray(position_min, float), np.asarray(position_max, float)
        self.pose_gain = pose_gain
        # s(0): the tool's pose at q_def (position, 6D rotation), clipped into the limits; the middle
        # of the 6D box is the zero vector, which is no rotation at all.
        low, high = self.limits()
        self.default_pose = np.clip(np.asarray(default_pose, float), low, high) if default_pose is not None else None

    def limits(self):
        return np.concatenate([self.position_min, -np.ones(6)]), np.concatenate([self.position_max, np.ones(6)])

    def centre(self):
        return super().centre() if self.default_pose is None else self.default_pose

    def feedback(self, fb):
        return np.concatenate([fb.ee.position, rotations.to_6d(fb.ee.rotation)], axis=-1)

    def rate_bound(self):
        # The 6D components are unit-vector entries: they change at most as fast as the rotation.
        return np.array([CARTESIAN.v_trans] * 3 + [CARTESIAN.v_rot] * 6)

    def clip(self, v_d):
        return np.concatenate([self._clip_position(v_d), rotations.to_6d(self._clip_rotation(v_d))], axis=-1)

    def _clip_position(self, v_d):
        return np.clip(v_d[:, :3], self.position_min, self.position_max)

    def _clip_rotation(self, v_d):
        # Keep the rotation part a valid 6D representation, so a multi-step target cannot drift off it.
        return rotations.from_6d(np.clip(v_d[:, 3:], -1.0, 1.0))

    def advance(self, reference, delta):
        # Gram-Schmidt in clip() can move a 6D entry up to about twice as far as its delta. Limit the
        # rotation step (geodesically, from the reference rotation) to the largest |delta| of the 6D
        # entries: every entry then moves at most that far, and the orientation target turns at most at
        # c * v_rot, as the step bound says.
        target = reference + delta
        r_ref = rotations.from_6d(reference[:, 3:])
        step = rotations.log_map(self._clip_rotation(target) @ rotations.transposed(r_ref))
        angle = np.linalg.norm(step, axis=-1, keepdims=True)
        bound = np.abs(delta[:, 3:].T).max(axis=0)[:, None]  # a reduction across rows runs elementwise
        step = step * np.minimum(1.0, bound / np.maximum(angle, 1e-12))
        return np.concatenate([self._clip_position(target), rotations.to_6d(rotations.exp_map(step) @ r_ref)], axis=-1)

    def command(self, v_d, fb):
        rotation_d = rotations.from_6d(v_d[:, 3:])
        error = np.concatenate(
            [v_d[:, :3] - fb.ee.position, rotations.log_map(rotation_d @ rotations.transposed(fb.ee.rotation))], axis=-1
        )
        twist = np.clip(self.pose_gain * error, -self.twist_limit, self.twist_limit)
        return self._joint_velocity(twist, fb)


class Integrator:
    """How an action becomes a target of the base space's control variable."""

    prefix = ""
    needs_feedback = False  # whether target() reads the measured v (computing it costs IK-level work)

    def __init__(self, base: BaseSpace, c: float, dt: float):
        self.base = base
        self.step_bound = c * base.rate_bound() * dt  # the largest |v_d - reference| one step can ask
        self.previous: np.ndarray | None = None

    def reset(self, v: np.ndarray, mask: np.ndarray) -> None:
        """Start the masked worlds from v, their measured control variable (rows for those worlds)."""
        shape = (len(mask),) + v.shape[1:]
        if self.previous is None or self.previous.shape != shape:
            self.previous = np.zeros(shape)  # worlds outside the mask start at 0 (ActionSpace resets all first)
        self.previous[mask] = v

    def target(self, a: np.ndarray, v: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class NoIntegrator(Integrator):
    def target(self, a, v):
        return self.base.scale(a)


class OneStepIntegrator(Integrator):
    prefix = "oi_delta_"
    needs_feedback = True

    def target(self, a, v):
        return self.base.advance(v, np.clip(a, -1.0, 1.0) * self.step_bound)


class MultiStepIntegrator(Integrator):
    prefix = "mi_delta_"

    def target(self, a, v):
        return self.base.advance(self.previous, np.clip(a, -1.0, 1.0) * self.step_bound)


class ActionSpace:
    """A base space composed with an integrator: the object the environments call."""

    def __init__(self, base: BaseSpace, integrator: type[Integrator] = NoIntegrator, c: float = 1.0, dt: float = 1 / 60):
        if c <= 0:
            raise ValueError(f"c must be > 0, got {c}")
        self.base = base
        self.integrator = integrator(base, c, dt)
        self.name = integrator.prefix + base.name

    @property
    def dim(self) -> int:
        return self.base.dim

    @property
    def mode(self) -> CommandMode:
        return self.base.mode

    def limits(self):
        return self.base.limits()

    def feedback(self, fb: Feedback) -> np.ndarray:
        return self.base.feedback(fb)

    def reset(self, fb: Feedback, mask: np.ndarray | None = None) -> None:
        """Start the masked worlds (all by default) from their feedback; fb holds every world."""
        n = fb.q.shape[0]
        previous = self.integrator.previous
        if mask is None or previous is None or previous.shape[0] != n:
            mask = np.ones(n, bool)  # no earlier targets: every world starts from its feedback
        mask = np.asarray(mask)
        if mask.dtype != bool:  # indices
            mask = np.isin(np.arange(n), mask)
        # Only the reset worlds' feedback: the Cartesian spaces' feedback costs kinematics-level work.
        self.integrator.reset(self.base.feedback(fb.select(mask)), mask)

    def __call__(self, a: np.ndarray, fb: Feedback) -> tuple[JointCommand, np.ndarray]:
        """Returns the command for the next policy step and the target v_d it realises."""
        v = self.base.feedback(fb) if self.integrator.needs_feedback else None
        v_d = self.integrator.target(a, v)
        # A copy: v_d goes to the caller (trajectory records), and a later masked reset writes into previous.
        self.integrator.previous = v_d.copy()
        return self.base.command(v_d, fb), v_d


BASE_SPACES = {cls.name: cls for cls in (JointTorque, JointPosition, JointVelocity, CartesianPosition, CartesianVelocity)}
INTEGRATORS = {"none": NoIntegrator, "one_step": OneStepIntegrator, "multi_step": MultiStepIntegrator}
ACTION_SPACE_NAMES = tuple(
    integrator.prefix + base
    for integrator in INTEGRATORS.values()
    for base in ("jp", "jv", "cp", "cv") + (("jt",) if integrator is NoIntegrator else ())
)
