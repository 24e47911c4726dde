"""The action spaces: a base space (what the control variable v is) composed with an integrator (how an
action a in [-1, 1]^k becomes a target v_d of it).

A base space is one class registered in `SPACES`: it declares its label, domain, order, whether its
target is absolute, and its parameters (a `Params` dataclass, one `param` per field with a one-line
doc and its check). Everything else derives from the registry: the names, the factory, the config
schema of `action_space`, the report's taxonomy and the trajectory docs. Integrators:

    none        v_d = s(a), s mapping [-1, 1] onto [v_min, v_max]
    one_step    v_d = clip(v + c a dt)        (v: the feedback measured now)
    multi_step  v_d = clip(v_d_prev + c a dt) (reset sets v_d_prev = v)

Everything is batched over N worlds and free of simulator calls, so the same objects drive the
training simulation, the twin and a real robot.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal, Optional

import numpy as np
from omegaconf import MISSING

from pipeline.control import ik, rotations
from pipeline.control.ik import joint_velocity_for_twist
from pipeline.errors import ConfigError
from pipeline.robot.kinematics import EndEffectorState
from pipeline.robot.limits import CARTESIAN, JOINT, N_JOINTS, Q_DEFAULT

try:  # the clip ufunc that ndarray.clip calls after its Python layer (a few microseconds a call at N = 1)
    from numpy._core.umath import clip as _clip
except ImportError:  # pragma: no cover - another numpy layout: the public function, same results
    _clip = np.clip

CommandMode = Literal["position", "velocity", "torque"]
Domain = Literal["joint", "cartesian"]
Order = Literal["position", "velocity", "torque"]


@dataclass
class Feedback:
    """What the robot measures at the start of a policy step, batched over N worlds."""

    q: np.ndarray  # (N, 7) rad
    dq: np.ndarray  # (N, 7) rad/s
    tau: np.ndarray  # (N, 7) Nm: last applied joint torque without gravity compensation
    ee: EndEffectorState  # pose and Jacobian at q

    def select(self, rows) -> Feedback:
        """The feedback of some worlds (a mask or indices), as copies."""
        return Feedback(self.q[rows], self.dq[rows], self.tau[rows], self.ee.select(rows))

    def with_rows(self, rows, fresh: Feedback) -> Feedback:
        """A copy with the given worlds' rows replaced by `fresh` (rows for those worlds only)."""

        def merged(old, new):
            out = old.copy()
            out[rows] = new
            return out

        ee = EndEffectorState(
            merged(self.ee.position, fresh.ee.position),
            merged(self.ee.rotation, fresh.ee.rotation),
            merged(self.ee.jacobian, fresh.ee.jacobian),
        )
        return Feedback(merged(self.q, fresh.q), merged(self.dq, fresh.dq), merged(self.tau, fresh.tau), ee)


@dataclass
class JointCommand:
    """What the joint impedance controller is asked to do during the next policy step."""

    mode: CommandMode  # position: hold q_d = value; velocity: integrate q_d with dq_d = value; torque: tau = value
    value: np.ndarray  # (N, 7)


def _limit_joint_velocity(dq_d: np.ndarray, dq_limit: np.ndarray) -> np.ndarray:
    """Scale each world's joint velocity uniformly into the limit box: the direction (and so the
    Cartesian direction of motion) is kept, unlike per-joint clipping."""
    ratio = np.max(np.abs(dq_d) / dq_limit, axis=-1, keepdims=True)
    return dq_d / np.maximum(ratio, 1.0)


# The config schema ---------------------------------------------------------------------------------
Check = Callable[[Any], Optional[str]]


def param(doc: str, check: Check | None = None, default: Any = MISSING) -> Any:
    """A base space's parameter: a field of its `Params` with a one-line doc and a check that returns
    what is wrong with a value (None when it is valid)."""
    return field(default=default, metadata={"doc": doc, "check": check})


def positive(value) -> str | None:
    return None if value > 0 else "must be > 0"


def fraction(value) -> str | None:
    return None if 0 < value <= 1 else "must be in (0, 1]"


def point(value) -> str | None:
    return None if len(value) == 3 else f"must have 3 values, got {len(value)}"


def angle_or_none(value) -> str | None:
    return None if value is None or 0 < value <= 180 else "must be in (0, 180] degrees, or null for no bound"


TILT_CORRECTIONS = ("least_change", "keep_hand_velocity")


def tilt_correction(value) -> str | None:
    return None if value in TILT_CORRECTIONS else f"must be one of {list(TILT_CORRECTIONS)}"


def max_tilt_radians(max_tilt: float | None) -> float | None:
    """A space's max_tilt (degrees, None: no bound) as the radians its bound works in."""
    return None if max_tilt is None else np.radians(max_tilt)


def max_tilt_param(bounded: str) -> Any:
    """The tilt bound (docs/action_spaces.md, "Tilt bound"): CP bounds its targets, CV its rates, the
    joint position and velocity spaces their joint motions."""
    return param(
        f"largest tilt of the tool's axis from straight down that {bounded}, degrees (null: any)",
        angle_or_none,
        default=None,
    )


@dataclass
class ActionSpaceConfig:
    """The keys every action space has (conf/action_space/_base.yaml); a base space's `Params`
    subclass adds its own. Validated by `check()`, built by `SPACES.build`."""

    name: str = param("the space: the integrator's prefix + the base space's name")
    base: str = param("the base space, a name registered in SPACES")
    integrator: str = param("none, one_step or multi_step", default="none")
    c: Optional[float] = param(
        "delta spaces only: the step bound in units of the base space's bound of dv/dt", default=None
    )

    def params(self) -> dict[str, Any]:
        """The base space's own parameters (the fields its Params adds), by name."""
        common = {f.name for f in dataclasses.fields(ActionSpaceConfig)}
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in common}

    def check(self) -> None:
        base = SPACES.bases[self.base]
        if self.integrator not in base.integrators:
            raise ConfigError(
                f"action_space.integrator={self.integrator!r} is not available for {self.base}; "
                f"valid: {', '.join(base.integrators)}"
            )
        prefix = INTEGRATORS[self.integrator].prefix
        if self.name != prefix + self.base:
            raise ConfigError(
                f"action_space.name={self.name!r} does not match base={self.base!r} with "
                f"integrator={self.integrator!r} (that is {prefix + self.base!r})"
            )
        if self.integrator == "none" and self.c is not None:
            raise ConfigError(f"action_space.c={self.c!r} is read by the delta spaces only, not by {self.name}")
        if self.integrator != "none" and (self.c is None or self.c <= 0):
            raise ConfigError(f"action_space.c={self.c!r} must be > 0")
        for f in dataclasses.fields(self):
            check = f.metadata.get("check")
            problem = check(getattr(self, f.name)) if check else None
            if problem:
                raise ConfigError(f"action_space.{f.name}={getattr(self, f.name)!r} {problem}")


# Base spaces ---------------------------------------------------------------------------------------
class BaseSpace:
    """What the control variable v is, its limits, its feedback and how v_d becomes a joint command.

    A subclass declares the class attributes below and its `Params`, and overrides `limits`,
    `feedback` and `rate_bound` (and `command` if v is not a joint position, velocity or torque)."""

    name: ClassVar[str]  # conf/action_space/<name>.yaml for the space without integrator
    label: ClassVar[str]  # the paper's label, e.g. "JV"
    domain: ClassVar[Domain]
    order: ClassVar[Order]  # of the control variable
    absolute: ClassVar[bool]  # s(a) is an absolute target: a = s^-1(v) holds the robot, not a = 0
    variable: ClassVar[str]  # what v is, with units (the trajectory docs)
    mode: ClassVar[CommandMode]  # the joint command it ends in
    dim: ClassVar[int]
    integrators: ClassVar[tuple[str, ...]] = ("none", "one_step", "multi_step")
    panel: ClassVar[Optional[str]] = None  # the base space whose ER panel it is drawn in (None: its own)
    Params: ClassVar[type[ActionSpaceConfig]] = ActionSpaceConfig

    @classmethod
    def from_config(cls, params: ActionSpaceConfig, controller) -> BaseSpace:
        """The space for a validated config; `controller` is the ControllerConfig (IK gains)."""
        return cls(**params.params())

    def limits(self) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def feedback(self, fb: Feedback) -> np.ndarray:
        raise NotImplementedError

    def command(self, v_d: np.ndarray, fb: Feedback) -> JointCommand:
        return JointCommand(self.mode, v_d)

    def rate_bound(self) -> np.ndarray:
        raise NotImplementedError

    def bound(self, v_d: np.ndarray, fb: Feedback) -> np.ndarray:
        """The target after the bounds that need the measured state (the joint spaces' tilt bound),
        applied to every integrator's target before it is kept and commanded; unchanged by default."""
        return v_d

    def centre(self) -> np.ndarray:
        """s(0): the target a fresh policy (a ~ 0) asks for; the middle of the limits by default."""
        low, high = self.limits()
        return (low + high) / 2

    # Shared by every space: s(a) and the clip of the delta spaces.
    def scale(self, a: np.ndarray) -> np.ndarray:
        """s(a): [-1, 0] linearly onto [v_min, centre], [0, 1] onto [centre, v_max]."""
        centre, above, below = self._scale_parts()
        a = _clip(np.asarray(a), -1.0, 1.0)
        # Where the centre halves the limits (above == below), np.where would pick the same slope either way.
        return centre + a * (above if below is None else np.where(a >= 0, above, below))

    def _scale_parts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """centre, v_max - centre and centre - v_min (None where equal to v_max - centre), computed once
        (the limits are fixed at construction; at N = 1 their array operations a step count)."""
        parts = self.__dict__.get("_scale_parts_cache")
        if parts is None:
            low, high = self.limits()
            centre = self.centre()
            above, below = high - centre, centre - low
            same = np.array_equal(above, below) and np.array_equal(np.signbit(above), np.signbit(below))
            parts = self._scale_parts_cache = (centre, above, None if same else below)
        return parts

    def unscale(self, v: np.ndarray) -> np.ndarray:
        """s^-1(v): the action whose target is v (v within the limits), e.g. the action that holds a pose."""
        low, high = self.limits()
        centre = self.centre()
        above, below = high - centre, centre - low
        return np.where(
            v >= centre,
            (v - centre) / np.where(above > 0, above, 1.0),
            (v - centre) / np.where(below > 0, below, 1.0),
        )

    def clip(self, v_d: np.ndarray) -> np.ndarray:
        low, high = self.limits()
        return np.clip(v_d, low, high)

    def advance(self, reference: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """The delta spaces' step: v_d = clip(reference + delta), |delta| <= c * rate_bound * dt."""
        return self.clip(reference + delta)


class Registry:
    """The base spaces by name, in the paper's row order; the action space names derive from it."""

    def __init__(self) -> None:
        self.bases: dict[str, type[BaseSpace]] = {}

    def register(self, cls: type[BaseSpace]) -> type[BaseSpace]:
        """Class decorator: add a base space (its declarations are checked here)."""
        for attribute in ("name", "label", "domain", "order", "absolute", "variable", "mode", "dim"):
            if attribute not in dir(cls):
                raise TypeError(f"{cls.__name__} must declare {attribute!r} to be registered")
        if cls.domain not in ("joint", "cartesian") or cls.order not in ("position", "velocity", "torque"):
            raise TypeError(f"{cls.__name__}: domain={cls.domain!r}, order={cls.order!r} are not valid")
        if cls.name in self.bases and self.bases[cls.name] is not cls:
            raise TypeError(f"a base space named {cls.name!r} is registered already")
        for f in dataclasses.fields(cls.Params):
            if not f.metadata.get("doc"):
                raise TypeError(f"{cls.__name__}.Params.{f.name} needs a one-line doc (declare it with param())")
        self.bases[cls.name] = cls
        return cls

    @contextlib.contextmanager
    def added(self, cls: type[BaseSpace]):
        """The registry with `cls` added for the duration of a with block (tests, experiments)."""
        self.register(cls)
        try:
            yield cls
        finally:
            self.bases.pop(cls.name, None)

    def names(self) -> tuple[str, ...]:
        """Every action space: each base space with each integrator it allows, family by family."""
        return tuple(INTEGRATORS[i].prefix + b for b, cls in self.bases.items() for i in cls.integrators)

    def split(self, name: str) -> tuple[str, str] | None:
        """(base, integrator) of an action space name, or None when it is not registered."""
        for base, cls in self.bases.items():
            for integrator in cls.integrators:
                if INTEGRATORS[integrator].prefix + base == name:
                    return base, integrator
        return None

    def describe(self, name: str) -> dict:
        """The report's taxonomy of a space: family, variant, domain, order, label (None where it is
        not registered: an old run of a space since removed lands in no group)."""
        parts = self.split(name)
        if parts is None:
            return {"family": name, "variant": "base", "domain": None, "order": None, "label": name.upper()}
        base, integrator = parts
        cls, integ = self.bases[base], INTEGRATORS[integrator]
        return {
            "family": base,
            "variant": integ.variant,
            "domain": cls.domain,
            "order": cls.order,
            "label": integ.label + cls.label,
        }

    def panels(self) -> tuple[tuple[str, tuple[str, ...]], ...]:
        """The ER figure's panels: (title, families), one per base space that has no `panel` of its
        own, the spaces that name it drawn in it."""
        result = []
        for name, cls in self.bases.items():
            if cls.panel is None:
                guests = [b for b, other in self.bases.items() if other.panel == name]
                family = " family" if len(cls.integrators) > 1 else ""
                title = f"{cls.label}{family}" + "".join(f" and {self.bases[g].label}" for g in guests)
                result.append((title, (name, *guests)))
        return tuple(result)

    def schema(self, base: str) -> type[ActionSpaceConfig]:
        return self.bases[base].Params

    def build(self, config: ActionSpaceConfig, controller, dt: float) -> ActionSpace:
        """The action space of a validated config."""
        base = self.bases[config.base].from_config(config, controller)
        c = 1.0 if config.c is None else config.c
        return ActionSpace(base, INTEGRATORS[config.integrator], c, dt)


SPACES = Registry()


def _tilt_correction_param() -> Any:
    return param(
        "what the tilt bound changes: least_change (of the joint motion) or keep_hand_velocity",
        tilt_correction,
        default=TILT_CORRECTIONS[0],
    )


class JointTiltBound:
    """The hand's tilt bound of the spaces that command joints (JP, JV and their deltas): `bound` takes
    out the part of a joint motion that tilts the hand further where it is at or beyond max_tilt,
    along the direction tilt_correction names (rotations.bound_tilt_joint_motion). The class values
    hold for a subclass whose Params lacks the fields: no bound."""

    max_tilt: Optional[float] = None  # rad
    tilt_correction: str = TILT_CORRECTIONS[0]
    ik_damping: float = 0.05  # keep_hand_velocity's damped pseudo-inverse: controller.ik_damping

    @classmethod
    def from_config(cls, params, controller):
        space = super().from_config(params, controller)
        space.ik_damping = controller.ik_damping
        return space

    def bounded_motion(self, motion: np.ndarray, fb: Feedback) -> np.ndarray:
        """A joint motion (velocity, or offset q_d - q) without the part that tilts the hand further."""
        jacobian = fb.ee.jacobian
        turn_in_place = None
        if self.tilt_correction == "keep_hand_velocity":

            def turn_in_place(rows, axis):
                return ik.turn_in_place(jacobian[rows], axis, self.ik_damping)

        return rotations.bound_tilt_joint_motion(fb.ee.rotation, jacobian[:, 3:], motion, self.max_tilt, turn_in_place)


@SPACES.register
class JointPosition(JointTiltBound, BaseSpace):
    """JP: q_d = s(a) over the joint range; dq_d is q_d's difference at the controller rate."""

    name, label, domain, order, absolute = "jp", "JP", "joint", "position", True
    variable, mode, dim = "joint positions q, rad", "position", N_JOINTS

    @dataclass
    class Params(ActionSpaceConfig):
        max_tilt: Optional[float] = max_tilt_param("q_d - q may turn it to")
        tilt_correction: str = _tilt_correction_param()

    def __init__(self, max_tilt: float | None = None, tilt_correction: str = TILT_CORRECTIONS[0]):
        self.max_tilt, self.tilt_correction = max_tilt_radians(max_tilt), tilt_correction

    def bound(self, v_d, fb):
        return v_d if self.max_tilt is None else self.clip(fb.q + self.bounded_motion(v_d - fb.q, fb))

    def limits(self):
        return JOINT.q_min, JOINT.q_max

    def centre(self):
        # q_def, where episodes start: the range's middle lies 0.79 rad from it in joints 2, 4 and 7.
        return Q_DEFAULT

    def feedback(self, fb):
        return fb.q

    def rate_bound(self):
        return JOINT.dq_max


@SPACES.register
class JointVelocity(JointTiltBound, BaseSpace):
    """JV: dq_d = s(a) within a fraction of Franka's velocity limits; q_d integrates it."""

    name, label, domain, order, absolute = "jv", "JV", "joint", "velocity", False
    variable, mode, dim = "joint velocities dq, rad/s", "velocity", N_JOINTS

    @dataclass
    class Params(ActionSpaceConfig):
        velocity_fraction: float = param("velocity limit as a fraction of Franka's dq_max", fraction)
        max_tilt: Optional[float] = max_tilt_param("dq_d may turn it to")
        tilt_correction: str = _tilt_correction_param()

    def __init__(
        self, velocity_fraction: float = 1.0, max_tilt: float | None = None, tilt_correction: str = TILT_CORRECTIONS[0]
    ):
        self.dq_limit = velocity_fraction * JOINT.dq_max
        self.max_tilt, self.tilt_correction = max_tilt_radians(max_tilt), tilt_correction

    def bound(self, v_d, fb):
        return v_d if self.max_tilt is None else self.clip(self.bounded_motion(v_d, fb))

    def limits(self):
        return -self.dq_limit, self.dq_limit

    def feedback(self, fb):
        return fb.dq

    def rate_bound(self):
        return JOINT.ddq_max


@SPACES.register
class JointTorque(BaseSpace):
    """JT: tau = s(a) (+ g(q), added by the backend); no feedback loop outside the policy."""

    name, label, domain, order, absolute = "jt", "JT", "joint", "torque", False
    variable, mode, dim = "joint torque without gravity, Nm", "torque", N_JOINTS
    integrators = ("none",)
    panel = "jp"  # the paper draws JT beside the JP family

    @dataclass
    class Params(ActionSpaceConfig):
        torque_fraction: float = param("torque range as a fraction of Franka's tau_max", fraction)

    def __init__(self, torque_fraction: float = 1.0):
        self.tau_limit = torque_fraction * JOINT.tau_max

    def limits(self):
        return -self.tau_limit, self.tau_limit

    def feedback(self, fb):
        return fb.tau

    def rate_bound(self):
        return JOINT.dtau_max


@functools.cache
def default_tool_pose() -> np.ndarray:
    """The tool's pose at q_def as CP's control variable: position (3) and 6D rotation (6)."""
    from pipeline.robot.kinematics import PandaKinematics
    from pipeline.robot.model import load_scene

    tool = PandaKinematics(load_scene("reach", 1.0 / 120))(Q_DEFAULT)
    return np.concatenate([tool.position[0], rotations.to_6d(tool.rotation)[0]])


@SPACES.register
class CartesianPosition(BaseSpace):
    """CP: pose target (position in a workspace box, 6D rotation) -> twist = K_p (x_d - x), clipped
    to the Cartesian velocity limits, then as CV."""

    name, label, domain, order, absolute = "cp", "CP", "cartesian", "position", True
    variable = "end-effector position (m) and 6D rotation (first two columns of R)"
    mode, dim = "velocity", 9

    @dataclass
    class Params(ActionSpaceConfig):
        velocity_fraction: float = param("Cartesian and IK joint velocity limit as a fraction of Franka's", fraction)
        position_min: list[float] = param("lower corner of the position target box, m (robot base frame)", point)
        position_max: list[float] = param("upper corner of the position target box, m", point)
        pose_gain: float = param("K_p of the twist K_p (x_d - x), 1/s", positive)
        max_tilt: Optional[float] = max_tilt_param("a target may ask")

        def check(self) -> None:
            super().check()
            if not all(lo < hi for lo, hi in zip(self.position_min, self.position_max)):
                raise ConfigError(
                    f"action_space.position_min={list(self.position_min)} and position_max="
                    f"{list(self.position_max)} must be 3 values each with min < max"
                )

    @classmethod
    def from_config(cls, params, controller):
        return cls(
            params.position_min,
            params.position_max,
            params.pose_gain,
            params.velocity_fraction,
            controller.nullspace_gain,
            controller.ik_damping,
            default_pose=default_tool_pose(),
            max_tilt=params.max_tilt,
        )

    def __init__(
        self,
        position_min,
        position_max,
        pose_gain=5.0,
        velocity_fraction=1.0,
        nullspace_gain=1.0,
        ik_damping=0.05,
        default_pose: np.ndarray | None = None,
        max_tilt: float | None = None,
    ):
        self._ik = CartesianVelocity(velocity_fraction, nullspace_gain, ik_damping)
        self.max_tilt = max_tilt_radians(max_tilt)
        self.twist_limit = self._ik.twist_limit
        self.position_min, self.position_max = np.asarray(position_min, float), np.asarray(position_max, float)
        self.pose_gain = pose_gain
        # s(0): the tool's pose at q_def, clipped into the limits (the 6D box's middle is no rotation).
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
        return self._bound_tilt(rotations.from_6d(np.clip(v_d[:, 3:], -1.0, 1.0)))

    def _bound_tilt(self, rotation):
        return rotation if self.max_tilt is None else rotations.bound_tilt(rotation, self.max_tilt)

    def advance(self, reference, delta):
        # Gram-Schmidt in clip() can move a 6D entry about twice as far as its delta: limit the
        # rotation step (geodesically, from the reference) to the largest |delta| of the 6D entries,
        # so the orientation target turns at most at c * v_rot.
        target = reference + delta
        r_ref = rotations.from_6d(reference[:, 3:])
        step = rotations.log_map(self._clip_rotation(target) @ rotations.transposed(r_ref))
        angle = np.linalg.norm(step, axis=-1, keepdims=True)
        bound = np.abs(delta[:, 3:].T).max(axis=0)[:, None]  # a reduction across rows runs elementwise
        step = step * np.minimum(1.0, bound / np.maximum(angle, 1e-12))
        rotation = self._bound_tilt(rotations.exp_map(step) @ r_ref)
        return np.concatenate([self._clip_position(target), rotations.to_6d(rotation)], axis=-1)

    def command(self, v_d, fb):
        rotation_d = self._bound_tilt(rotations.from_6d(v_d[:, 3:]))  # a base target (cp) is bounded here
        error = np.concatenate(
            [v_d[:, :3] - fb.ee.position, rotations.log_map(rotation_d @ rotations.transposed(fb.ee.rotation))], axis=-1
        )
        twist = np.clip(self.pose_gain * error, -self.twist_limit, self.twist_limit)
        return self._ik.joint_velocity(twist, fb)


@SPACES.register
class CartesianVelocity(BaseSpace):
    """CV: twist (linear velocity, intrinsic XYZ Euler rates) -> dq_d by damped pseudo-inverse IK
    with a null-space pull to q_def, then as JV."""

    name, label, domain, order, absolute = "cv", "CV", "cartesian", "velocity", False
    variable = "end-effector linear velocity (m/s) and intrinsic XYZ Euler rates (rad/s)"
    mode, dim = "velocity", 6

    @dataclass
    class Params(ActionSpaceConfig):
        velocity_fraction: float = param("Cartesian and IK joint velocity limit as a fraction of Franka's", fraction)
        max_tilt: Optional[float] = max_tilt_param("a rate may turn it to")

    @classmethod
    def from_config(cls, params, controller):
        return cls(params.velocity_fraction, controller.nullspace_gain, controller.ik_damping, params.max_tilt)

    def __init__(self, velocity_fraction=1.0, nullspace_gain=1.0, ik_damping=0.05, max_tilt: float | None = None):
        self.twist_limit = velocity_fraction * np.array([CARTESIAN.v_trans] * 3 + [CARTESIAN.v_rot] * 3)
        self.dq_limit = velocity_fraction * JOINT.dq_max
        self.nullspace_gain, self.ik_damping = nullspace_gain, ik_damping
        self.max_tilt = max_tilt_radians(max_tilt)

    def limits(self):
        return -self.twist_limit, self.twist_limit

    def feedback(self, fb):
        twist = rotations.matvec(fb.ee.jacobian, fb.dq)
        euler = rotations.euler_xyz(fb.ee.rotation)
        return np.concatenate([twist[:, :3], rotations.euler_rates(euler, twist[:, 3:])], axis=-1)

    def rate_bound(self):
        return np.array([CARTESIAN.a_trans] * 3 + [CARTESIAN.a_rot] * 3)

    def command(self, v_d, fb):
        omega = rotations.matvec(rotations.euler_rate_matrix(rotations.euler_xyz(fb.ee.rotation)), v_d[:, 3:])
        if self.max_tilt is not None:
            omega = rotations.bound_tilt_rate(fb.ee.rotation, omega, self.max_tilt)
        return self.joint_velocity(np.concatenate([v_d[:, :3], omega], axis=-1), fb)

    def joint_velocity(self, twist, fb) -> JointCommand:
        """The joint velocity command realising a twist (linear velocity, angular velocity)."""
        dq_d = joint_velocity_for_twist(fb.ee.jacobian, twist, fb.q, Q_DEFAULT, self.nullspace_gain, self.ik_damping)
        return JointCommand("velocity", _limit_joint_velocity(dq_d, self.dq_limit))


# Integrators ---------------------------------------------------------------------------------------
class Integrator:
    """How an action becomes a target of the base space's control variable."""

    prefix = ""  # of the action space's name
    label = ""  # of its label
    variant = "base"  # the report's variant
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
    prefix, label, variant = "oi_delta_", "OIΔ", "oi"
    needs_feedback = True

    def target(self, a, v):
        return self.base.advance(v, np.clip(a, -1.0, 1.0) * self.step_bound)


class MultiStepIntegrator(Integrator):
    prefix, label, variant = "mi_delta_", "MIΔ", "mi"

    def target(self, a, v):
        return self.base.advance(self.previous, np.clip(a, -1.0, 1.0) * self.step_bound)


INTEGRATORS: dict[str, type[Integrator]] = {
    "none": NoIntegrator,
    "one_step": OneStepIntegrator,
    "multi_step": MultiStepIntegrator,
}


class ActionSpace:
    """A base space composed with an integrator: the object the environments call."""

    def __init__(
        self, base: BaseSpace, integrator: type[Integrator] = NoIntegrator, c: float = 1.0, dt: float = 1 / 60
    ):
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

    def hold_action(self, fb: Feedback) -> np.ndarray:
        """The action that asks to stay where the robot is: s^-1(v) for an absolute target, else 0."""
        if self.base.absolute and isinstance(self.integrator, NoIntegrator):
            return self.base.unscale(self.base.feedback(fb))
        return np.zeros((fb.q.shape[0], self.dim))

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
        v_d = self.base.bound(self.integrator.target(a, v), fb)
        # A copy: v_d goes to the caller (trajectory records), and a later masked reset writes into previous.
        self.integrator.previous = v_d.copy()
        return self.base.command(v_d, fb), v_d


#: The base spaces by name (the registry's live dict) and the names of the built-in action spaces.
BASE_SPACES = SPACES.bases
ACTION_SPACE_NAMES = SPACES.names()
