"""The twin: a stand-in for the physical Panda, deliberately not the training simulation.

Per 60 Hz policy step it runs 16 or 17 ticks at 1 kHz (the action held in between). Every tick:
measure q, dq with sensor noise -> safety layer on the joint targets (5 Hz low-pass filter, rate
limiter to Franka's velocity/acceleration/jerk limits; all spaces but jt) -> joint impedance law
with gravity from the controller's *nominal* model (Pinocchio, the unperturbed MJCF) -> torque
saturation -> actuation delay -> a MuJoCo world whose dynamics differ from the training simulation:
perturbed link masses/inertias/centres of mass, joint Coulomb and viscous friction, more armature,
and a box outside the training randomisation. conf/real/twin.yaml documents every parameter.

Each way the twin differs from the training simulation is one entry of `FACTORS`, with the values
that turn it off (the training simulation's): the gap budget (pipeline/real/gap.py) derives its
variants from that list alone. `real.twin.seeds` draws the link errors several times (`TwinParams.draws`).
Constraints are judged on the training simulation's controller clock (`constraint_hz`), see
`clock_windows` and docs/real_robot.md.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout

from pipeline import metrics
from pipeline.control.action_spaces import JointCommand
from pipeline.control.jic import JointImpedance
from pipeline.control.safety import SafetyLayer
from pipeline.control.targets import JointTargets
from pipeline.envs.sim import Ticks
from pipeline.robot.limits import JOINT, N_JOINTS
from pipeline.robot.model import JointDynamics, load_pinocchio, load_scene

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


def _key(path: str):
    """A TwinParams field read from real.twin's key `path` (conf/real/twin.yaml documents each)."""
    return dataclasses.field(metadata={"key": path})


@dataclass(frozen=True)
class TwinParams:
    """One draw of the twin: the parameters of real.twin, each declared once here with its key, and
    the draw's seed. `None` for armature or a box parameter: the training simulation's value."""

    physics_hz: float = _key("physics_hz")
    constraint_hz: float = _key("constraint_hz")  # the clock constraints are judged on (the training simulation's)
    safety_enabled: bool = _key("safety.enabled")  # the safety layer at all (never for jt)
    low_pass: bool = _key("safety.low_pass")  # its low-pass filter
    rate_limit: bool = _key("safety.rate_limit")  # its rate limiter
    cutoff_hz: float = _key("safety.cutoff_hz")
    margin: float = _key("safety.margin")
    coulomb_friction: tuple = _key("coulomb_friction")
    viscous_friction: tuple = _key("viscous_friction")
    armature: float | None = _key("armature")
    mass_error: float = _key("mass_error")
    inertia_error: float = _key("inertia_error")
    com_error: float = _key("com_error")
    delay_ms: int = _key("delay_ms")
    q_noise: float = _key("q_noise")
    dq_noise: float = _key("dq_noise")
    torque_saturation: float = _key("torque_saturation")
    box_friction: float | None = _key("box_friction")
    box_mass: float | None = _key("box_mass")
    seed: int = _key("seeds")  # one of real.twin.seeds, each its own draw of the link errors

    @classmethod
    def keys(cls) -> list[str]:
        """real.twin's keys, as dotted paths."""
        return [f.metadata["key"] for f in dataclasses.fields(cls)]

    @classmethod
    def check_config(cls, twin: dict) -> None:
        """real.twin holds exactly these keys and distinct integer seeds; ConfigError naming what is not."""
        from pipeline.errors import ConfigError

        found = set(_paths(twin))
        unknown, missing = sorted(found - set(cls.keys())), [k for k in cls.keys() if k not in found]
        if unknown:
            raise ConfigError(f"real.twin.{unknown[0]} is not a twin parameter; valid: {', '.join(cls.keys())}")
        if missing:
            raise ConfigError(f"real.twin.{missing[0]} is missing (conf/real/twin.yaml has every twin parameter)")
        seeds = twin["seeds"]
        if not (
            isinstance(seeds, list)
            and seeds
            and all(isinstance(s, int) for s in seeds)
            and len(set(seeds)) == len(seeds)
        ):
            raise ConfigError(
                f"real.twin.seeds={seeds} must be a non-empty list of distinct integers (one twin draw each), e.g. [1234]"
            )

    @classmethod
    def from_config(cls, twin: dict, seed: int | None = None) -> TwinParams:
        """The draw of `seed` (default: the first of twin["seeds"])."""
        values = {}
        for f in dataclasses.fields(cls):
            value = _lookup(twin, f.metadata["key"])
            if f.name == "seed":
                values[f.name] = int(value[0] if seed is None else seed)
            elif f.type == "tuple":
                values[f.name] = tuple(float(v) for v in value)
            elif f.type == "float | None":
                values[f.name] = None if value is None else float(value)
            else:
                values[f.name] = {"float": float, "bool": bool, "int": int}[f.type](value)
        return cls(**values)

    @classmethod
    def draws(cls, twin: dict) -> list[TwinParams]:
        """One twin per seed of twin["seeds"]: the same parameters, other draws of the link errors."""
        return [cls.from_config(twin, int(seed)) for seed in twin["seeds"]]

    def safety_on(self, torque_mode: bool) -> bool:
        return self.safety_enabled and (self.low_pass or self.rate_limit) and not torque_mode

    def effective(self, scene: str, torque_mode: bool) -> TwinParams:
        """These parameters with the ones that cannot matter here normalised: two twins with equal
        effective parameters give the same trajectories (the gap stage evaluates such variants once)."""
        changes = {}
        if not self.safety_on(torque_mode):
            changes |= {"safety_enabled": False, "low_pass": False, "rate_limit": False}
        if self.mass_error == self.inertia_error == self.com_error == 0:
            changes["seed"] = 0  # the seed draws the link errors only
        if scene != "push":
            changes |= {"box_friction": None, "box_mass": None}
        return dataclasses.replace(self, **changes)


def _lookup(twin: dict, path: str):
    for part in path.split("."):
        twin = twin[part]
    return twin


def _paths(twin: dict, prefix: str = ""):
    for key, value in twin.items():
        if isinstance(value, dict):
            yield from _paths(value, f"{prefix}{key}.")
        else:
            yield prefix + key


@dataclass(frozen=True)
class Factor:
    """One way the twin differs from the training simulation, and the TwinParams that turn it off."""

    name: str
    label: str
    off: dict  # TwinParams field -> the training simulation's value
    scenes: tuple = ("reach", "push")


_NO_FRICTION = (0.0,) * N_JOINTS
#: Every twin factor, declared once; the gap budget and its report derive from this list.
FACTORS = (
    Factor("low_pass", "low-pass filter", {"low_pass": False}),
    Factor("rate_limit", "rate limiter", {"rate_limit": False}),
    Factor("delay", "actuation delay", {"delay_ms": 0}),
    Factor("friction", "joint friction", {"coulomb_friction": _NO_FRICTION, "viscous_friction": _NO_FRICTION}),
    Factor("armature", "armature", {"armature": None}),
    Factor("link_errors", "link mass/inertia/CoM errors", {"mass_error": 0.0, "inertia_error": 0.0, "com_error": 0.0}),
    Factor("sensor_noise", "sensor noise", {"q_noise": 0.0, "dq_noise": 0.0}),
    # The training simulation saturates the joint torque at tau_max too (robot/model.py).
    Factor("torque_saturation", "torque saturation", {"torque_saturation": 1.0}),
    Factor("box_friction", "box friction", {"box_friction": None}, ("push",)),
    Factor("box_mass", "box mass", {"box_mass": None}, ("push",)),
)


def factors_for(scene: str) -> tuple[Factor, ...]:
    return tuple(f for f in FACTORS if scene in f.scenes)


def without(params: TwinParams, *factors: Factor) -> TwinParams:
    """`params` with the given factors turned off."""
    return dataclasses.replace(params, **{k: v for f in factors for k, v in f.off.items()})


def twin_model(scene: str, params: TwinParams, sim: JointDynamics) -> mujoco.MjModel:
    """The twin's world: the same MJCF with its dynamics perturbed as params says (seeded); `sim` is
    the training simulation's joint dynamics (armature where params has none, the joint damping)."""
    armature = sim.armature if params.armature is None else params.armature
    model = load_scene(scene, 1.0 / params.physics_hz, JointDynamics(armature, sim.damping))
    rng = np.random.default_rng(params.seed)
    links = [int(model.jnt_bodyid[j]) for j in range(N_JOINTS)]
    hand = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "hand")
    for body in links + [hand]:
        model.body_mass[body] *= max(0.5, 1.0 + rng.normal(0.0, params.mass_error))
        model.body_inertia[body] *= np.clip(1.0 + rng.normal(0.0, params.inertia_error, 3), 0.5, 1.5)
        model.body_ipos[body] += rng.normal(0.0, params.com_error, 3)
    model.dof_damping[:N_JOINTS] += np.asarray(params.viscous_friction)
    model.dof_frictionloss[:N_JOINTS] = np.asarray(params.coulomb_friction)
    # The world has no gravity compensation of its own: the controller's nominal model provides it.
    model.body_gravcomp[:] = 0.0
    model.jnt_actgravcomp[:] = 0
    if scene == "push":
        geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "object")
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
        if params.box_friction is not None:
            model.geom_friction[geom, 0] = params.box_friction
        if params.box_mass is not None:
            model.body_inertia[body] *= params.box_mass / model.body_mass[body]
            model.body_mass[body] = params.box_mass
    # Masses, inertias and centres of mass feed constants MuJoCo derives when it compiles (the box's
    # mass matrix dof_M0, body_subtreemass, the constraint invweights): without this the 0.6 kg box
    # falls at 19.6 m/s^2 (docs/physics.md, docs/real_robot.md).
    mujoco.mj_setConst(model, mujoco.MjData(model))
    return model


def clock_windows(step: int, physics_hz: float, policy_hz: float, constraint_hz: float) -> list[int]:
    """Ticks of each window of the constraint clock in policy step `step` (counted since the twin
    started): window k ends at tick floor(k physics_hz / constraint_hz), so the windows of a step tile
    its ticks exactly (8 or 9 ms each for 120 Hz on the 1 kHz twin). A clock at or above the physics
    rate judges every tick; below it, it must be a multiple of the policy rate."""
    if constraint_hz >= physics_hz:
        ratio = physics_hz / policy_hz
        return [1] * (math.floor((step + 1) * ratio + 1e-9) - math.floor(step * ratio + 1e-9))
    per_step = round(constraint_hz / policy_hz)
    if abs(per_step * policy_hz - constraint_hz) > 1e-9 * constraint_hz:
        raise ValueError(
            f"constraint_hz={constraint_hz} must be a multiple of the policy rate {policy_hz} Hz "
            f"or at least the physics rate {physics_hz} Hz"
        )
    ratio = physics_hz / constraint_hz
    ends = [math.floor((step * per_step + j) * ratio + 1e-9) for j in range(per_step + 1)]
    return [b - a for a, b in zip(ends, ends[1:])]


class TwinBackend:
    def __init__(
        self,
        scene: str,
        n_worlds: int,
        impedance: JointImpedance,
        policy_hz: float,
        params: TwinParams,
        sim: JointDynamics,
        torque_mode: bool,
        n_threads: int = 1,
        noise_seed: int = 0,
        max_joint_speed: float = 20.0,
    ):
        self.params, self.n_worlds, self.impedance = params, n_worlds, impedance
        self.model = twin_model(scene, params, sim)
        JointImpedance(np.zeros(N_JOINTS), np.zeros(N_JOINTS)).configure_actuators(self.model)  # plain torque motors
        self.models = [self.model] * n_worlds
        self.dt, self.policy_hz = self.model.opt.timestep, policy_hz
        self.nq, self.nv = self.model.nq, self.model.nv
        self.max_joint_speed = max_joint_speed
        self.pin_model, self.pin_data = load_pinocchio()  # the controller's nominal model
        self.safety = SafetyLayer(
            params.cutoff_hz,
            self.dt,
            params.margin,
            enabled=params.safety_on(torque_mode),
            low_pass=params.low_pass,
            rate_limit=params.rate_limit,
        )
        self.targets = JointTargets(n_worlds)
        self.noise = np.random.default_rng(noise_seed)
        self._datas = [mujoco.MjData(self.model) for _ in range(max(1, n_threads))]
        self._pool = rollout.Rollout(nthread=n_threads if n_threads > 1 else 0)
        self.state = np.zeros((n_worlds, mujoco.mj_stateSize(self.model, _STATE)))
        self._delay = max(0, params.delay_ms * round(params.physics_hz / 1000))
        self._pending = np.zeros((self._delay, n_worlds, N_JOINTS))  # torques computed, not yet applied
        self._tau_limit = params.torque_saturation * JOINT.tau_max
        self._policy_steps = 0
        self.controller_tau = np.zeros((n_worlds, N_JOINTS))
        self._measured = (np.zeros((n_worlds, N_JOINTS)), np.zeros((n_worlds, N_JOINTS)))
        self.safety.reset(np.zeros((n_worlds, N_JOINTS)))  # every world gets a state; episodes reset theirs
        self._one_out = (np.zeros((n_worlds, 1, self.state.shape[1])), np.zeros((n_worlds, 1, self.model.nsensordata)))

    # Sensing -------------------------------------------------------------------------------------
    @property
    def qpos(self):
        return self.state[:, 1 : 1 + self.nq]

    @property
    def qvel(self):
        return self.state[:, 1 + self.nq : 1 + self.nq + self.nv]

    def _sense(self, mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """A new noisy measurement of every world, or of the masked ones (the others keep theirs: the
        policy has already acted on them)."""
        if mask is None or mask.all():
            q = self.qpos[:, :N_JOINTS] + self.noise.normal(0.0, self.params.q_noise, (self.n_worlds, N_JOINTS))
            dq = self.qvel[:, :N_JOINTS] + self.noise.normal(0.0, self.params.dq_noise, (self.n_worlds, N_JOINTS))
            self._measured = (q, dq)
            return q, dq
        n = int(np.count_nonzero(mask))
        q, dq = self._measured
        q[mask] = self.qpos[mask, :N_JOINTS] + self.noise.normal(0.0, self.params.q_noise, (n, N_JOINTS))
        dq[mask] = self.qvel[mask, :N_JOINTS] + self.noise.normal(0.0, self.params.dq_noise, (n, N_JOINTS))
        return q, dq

    def measured(self):
        return self._measured[0].copy(), self._measured[1].copy()

    def object_pose(self):
        return self.qpos[:, N_JOINTS : N_JOINTS + 3].copy(), self.qpos[:, N_JOINTS + 3 : N_JOINTS + 7].copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """g(q) of the nominal model, per world."""
        import pinocchio

        return np.array([pinocchio.computeGeneralizedGravity(self.pin_model, self.pin_data, qi) for qi in q])

    # Episodes ------------------------------------------------------------------------------------
    def reset(self, mask: np.ndarray, qpos: np.ndarray) -> None:
        self.state[mask] = 0.0
        self.state[mask, 1 : 1 + self.nq] = qpos
        self._sense(np.asarray(mask, bool))
        self.targets.reset(self.qpos[:, :N_JOINTS], mask)
        self.safety.reset(self.qpos[:, :N_JOINTS], mask)
        # The brakes release with the robot held: the pending torques are the holding torque.
        self._pending[:, mask] = self.gravity(self.qpos[mask, :N_JOINTS])[None]
        self.controller_tau[mask] = 0.0

    def _ticks_this_step(self) -> list[int]:
        """The ticks of this policy step, per window of the constraint clock."""
        k = self._policy_steps
        self._policy_steps += 1
        return clock_windows(k, self.params.physics_hz, self.policy_hz, self.params.constraint_hz)

    def step(self, command: JointCommand) -> tuple[Ticks, np.ndarray]:
        windows = self._ticks_this_step()
        n_ticks = sum(windows)
        q_d, dq_d, tau_ff = self.targets.ticks(command, n_ticks, self.dt)
        n = self.n_worlds
        q_out, dq_out, tau_out, q_d_out = (np.empty((n, n_ticks, N_JOINTS)) for _ in range(4))
        states, sensors = self._one_out
        for k in range(n_ticks):
            q_m, dq_m = self._sense() if k else self._measured
            q_target, dq_target = self.safety(q_d[:, k]) if self.safety.enabled else (q_d[:, k], dq_d[:, k])
            law = self.impedance.torque(q_target, dq_target, q_m, dq_m, tau_ff[:, k])
            command_tau = np.clip(law + self.gravity(q_m), -self._tau_limit, self._tau_limit)
            if self._delay:
                applied = self._pending[0].copy()
                self._pending = np.roll(self._pending, -1, axis=0)
                self._pending[-1] = command_tau
            else:
                applied = command_tau
            self._pool.rollout(
                self.models,
                self._datas,
                self.state,
                applied[:, None, :],
                state=states,
                sensordata=sensors,
                nstep=1,
                skip_checks=True,
            )
            self.state[:] = states[:, 0]
            q_out[:, k], dq_out[:, k] = self.qpos[:, :N_JOINTS], self.qvel[:, :N_JOINTS]
            tau_out[:, k], q_d_out[:, k] = applied, q_target
            self.controller_tau = law
        self._sense()
        unstable = ~np.all(np.isfinite(self.state), axis=1) | np.any(
            np.abs(self.qvel[:, :N_JOINTS]) > self.max_joint_speed, axis=1
        )
        # Judged on the constraint clock: position at each window's end, mean velocity and torque over it
        # (what the training simulation's semi-implicit step reports for one of its ticks).
        judged = (
            None
            if len(windows) == n_ticks
            else Ticks(*metrics.window_means(q_out, dq_out, tau_out, windows), q_d_out, 1.0 / self.params.constraint_hz)
        )
        return Ticks(q_out, dq_out, tau_out, q_d_out, self.dt, judged=judged), unstable

    def close(self) -> None:
        self._pool.close()
