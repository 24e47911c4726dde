"""A physical Franka Research 3 as the real-robot backend, through franky-control (libfranka 0.2x).

The same chain as the twin (pipeline/real/twin.py), split between the project and franky:
- the project, per policy step: the action space's joint targets (control/targets.py), then the
  safety layer (control/safety.py: 5 Hz low-pass filter and rate limiter) evaluated at the robot's
  1 kHz ticks for the whole step ahead (it depends on the targets only, never on the measured
  state), each tick's target checked against the joint limits and the workspace box before it is sent;
- franky, at 1 kHz: each tick's (q_d, dq_d, tau_ff) becomes the reference of its joint impedance law
  K (q_d - q) + D (dq_d - dq) + tau_ff (JointImpedanceTrackingMotion, the controller's K and D, no
  Coriolis term: the project's law), run through libfranka's torque interface; the robot adds
  gravity itself.
The 1 kHz clock is the robot's: franky calls `_Stream` once per control cycle (on its callback
thread), which records the state and hands over the next tick's reference. docs/real_robot.md says
which part does what, and what franky-sim (the tests' robot) does not model.

One robot, one world: n_worlds = 1, task reach only (the robot does not measure a box).
"""

from __future__ import annotations

import collections
import signal
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from pipeline import metrics
from pipeline.control.action_spaces import JointCommand
from pipeline.control.jic import JointImpedance
from pipeline.control.safety import SafetyLayer
from pipeline.control.targets import JointTargets
from pipeline.envs.sim import Ticks
from pipeline.errors import UserError
from pipeline.evaluation import EpisodeAborted
from pipeline.real.twin import clock_windows
from pipeline.robot.kinematics import PandaKinematics
from pipeline.robot.limits import JOINT, N_JOINTS

CONTROL_HZ = 1000.0  # libfranka's control loop
MAX_CUTOFF_HZ = 1000.0  # libfranka's kMaxCutoffFrequency: its own low-pass filter on the torque off


def import_franky():
    """franky, or UserError saying how to install it."""
    try:
        import franky
    except ImportError as error:  # not installed, or its libfranka does not load on this machine
        raise UserError(f"real=franka needs franky-control (pip install franky-control): {error}") from error
    return franky


# Plain words -------------------------------------------------------------------------------------
def _flag_words(errors) -> list[str]:
    """The set flags of a libfranka Errors object, as words ("joint velocity violation")."""
    if errors is None:
        return []
    names = [n for n in dir(errors) if not n.startswith("_")]
    return [n.replace("_", " ") for n in names if isinstance(getattr(errors, n, None), bool) and getattr(errors, n)]


def explain(error: BaseException, robot=None) -> str:
    """A franky/libfranka exception in plain words, with libfranka's own message at the end."""
    kind = type(error).__name__
    message = " ".join(str(error).split())
    flags = []
    if robot is not None:
        try:
            flags = _flag_words(robot.state.last_motion_errors)
        except Exception:  # the connection may be gone: the message alone then
            flags = []
    said = f" ({'; '.join(flags)})" if flags else ""
    if kind == "NetworkException":
        return f"lost the connection to the robot, or never got one: check the cable, the IP and that FCI is on in Desk (libfranka: {message})"
    if kind == "ControlException":
        if "reflex" in message.lower():
            return f"the robot stopped itself on a reflex{said}: free it, then unlock or recover in Desk (libfranka: {message})"
        return f"the robot aborted the motion{said} (libfranka: {message})"
    if kind == "RealtimeException":
        return (
            "this machine has no real-time kernel, which libfranka needs at 1 kHz: install a PREEMPT_RT kernel "
            f"(docs/real_robot.md); real.franka.realtime=ignore is for simulators only (libfranka: {message})"
        )
    if kind == "IncompatibleVersionException":
        return (
            "the robot's system version does not match franky-control's libfranka: franky-control 2 drives an FR3 "
            f"with a current system image; a Panda needs libfranka 0.9 (docs/real_robot.md) (libfranka: {message})"
        )
    if kind == "CommandException":
        return f"the robot refused a command: is it in FCI mode, unlocked, with the user stop released? (libfranka: {message})"
    if kind == "TorqueSignalTimeoutException":
        return f"the torque signal timed out (libfranka: {message})"
    return f"{kind}: {message}"


# Checks ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Limits:
    """What every target and measured configuration must satisfy: Franka's joint limits less a
    margin, and the tool inside a box of the robot base frame."""

    q_min: np.ndarray
    q_max: np.ndarray
    box_min: np.ndarray
    box_max: np.ndarray

    @classmethod
    def from_config(cls, franka) -> Limits:
        margin = float(franka.joint_margin)
        return cls(
            JOINT.q_min + margin,
            JOINT.q_max - margin,
            np.asarray(franka.workspace_min, float),
            np.asarray(franka.workspace_max, float),
        )

    def violation(self, q: np.ndarray, tool: np.ndarray, what: str) -> str | None:
        """None when every row of q (T, 7) and tool positions (T, 3) is inside; else one line naming
        the first row, joint or axis and value that is not."""
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(tool))):
            return f"{what} is not finite"
        for row in range(len(q)):
            low, high = q[row] < self.q_min, q[row] > self.q_max
            if low.any() or high.any():
                j = int(np.flatnonzero(low | high)[0])
                return (
                    f"{what} (tick {row}) has joint {j + 1} at {q[row, j]:.4f} rad, outside "
                    f"[{self.q_min[j]:.4f}, {self.q_max[j]:.4f}] (Franka's limits less real.franka.joint_margin)"
                )
            out = (tool[row] < self.box_min) | (tool[row] > self.box_max)
            if out.any():
                a = int(np.flatnonzero(out)[0])
                return (
                    f"{what} (tick {row}) puts the tool at {'xyz'[a]}={tool[row, a]:.4f} m, outside the workspace box "
                    f"[{self.box_min[a]}, {self.box_max[a]}] (real.franka.workspace_min/max)"
                )
        return None


# The 1 kHz side ----------------------------------------------------------------------------------
@dataclass
class _Stream:
    """Runs on franky's callback thread, once per control cycle: records the robot state and sets
    the next tick's reference from the current plan; `done` is set one cycle after the plan's last
    reference went out (that cycle's state is the step's last)."""

    franky: object
    motion: object = None
    lock: threading.Lock = field(default_factory=threading.Lock)
    plan: collections.deque = field(default_factory=collections.deque)
    records: list = field(default_factory=list)
    done: threading.Event = field(default_factory=threading.Event)
    last_sent: bool = False
    q_ref: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS))
    error: BaseException | None = None
    last_tick: float = field(default_factory=time.monotonic)

    def load(self, q_d: np.ndarray, dq_d: np.ndarray, tau_ff: np.ndarray) -> None:
        with self.lock:
            self.plan.extend(zip(q_d, dq_d, tau_ff))
            self.done.clear()
            self.last_sent = False

    def take(self) -> list:
        with self.lock:
            records, self.records = self.records, []
        return records

    def __call__(self, state, time_step, rel_time, abs_time, torques) -> None:
        try:
            self.last_tick = time.monotonic()
            with self.lock:
                self.records.append(
                    (
                        np.array(state.q),
                        np.array(state.dq),
                        np.array(state.tau_J),
                        np.array(torques.tau_J),
                        self.q_ref.copy(),
                    )
                )
                if self.last_sent and not self.plan:
                    self.last_sent = False
                    self.done.set()
                if self.plan:
                    q, dq, tau = self.plan.popleft()
                    self.motion.set_reference(self.franky.JointReference(q=q, dq=dq, tau_ff=tau))
                    self.q_ref = np.array(q)
                    self.last_sent = not self.plan
        except BaseException as error:  # noqa: BLE001 - handed to the main thread, which stops the robot
            self.error = error
            self.done.set()


class FrankaBackend:
    """The backend interface of pipeline/envs/sim.py on one physical robot (n_worlds = 1)."""

    n_worlds = 1

    def __init__(
        self,
        franka,
        model,
        impedance: JointImpedance,
        policy_hz: float,
        constraint_hz: float,
        safety: dict,
        torque_mode: bool,
        kinematics: PandaKinematics,
        ask=input,
        robot=None,
    ):
        self.cfg, self.model, self.impedance = franka, model, impedance
        self.policy_hz, self.constraint_hz, self.torque_mode = float(policy_hz), float(constraint_hz), torque_mode
        self.kinematics, self.ask = kinematics, ask
        self.limits = Limits.from_config(franka)
        self.dt = 1.0 / CONTROL_HZ
        self.safety = SafetyLayer.from_keys(safety, self.dt, torque_mode)
        self.targets = JointTargets(1)
        self.controller_tau = np.zeros((1, N_JOINTS))
        self._measured = (np.zeros((1, N_JOINTS)), np.zeros((1, N_JOINTS)))
        self._steps = 0
        self._episode = 0
        self._interrupted = False
        self._stream: _Stream | None = None
        self.franky = import_franky()
        self.robot = self._connect() if robot is None else robot
        self._read_state()

    # Connection ------------------------------------------------------------------------------------
    def _connect(self):
        franky = self.franky
        realtime = franky.RealtimeConfig.Enforce if self.cfg.realtime == "enforce" else franky.RealtimeConfig.Ignore
        try:
            robot = franky.Robot(self.cfg.host, realtime_config=realtime)
            errors = _flag_words(robot.state.current_errors) if robot.has_errors else []
            if not errors:
                robot.set_collision_behavior(float(self.cfg.collision_torque), float(self.cfg.collision_force))
        except Exception as error:  # franky's exceptions: said in plain words, before any motion
            raise UserError(f"real.franka.host={self.cfg.host}: {explain(error)}") from error
        if errors:  # e.g. a reflex of an earlier run: the operator looks at the arm before it moves again
            raise UserError(
                f"real.franka.host={self.cfg.host}: the robot reports errors ({'; '.join(errors)}): "
                f"free the arm and recover in Desk, then run again"
            )
        return robot

    def _read_state(self) -> None:
        try:
            state = self.robot.state
            q, dq = np.array(state.q, float), np.array(state.dq, float)
        except Exception as error:
            raise UserError(
                f"real.franka.host={self.cfg.host}: reading the robot state failed: {explain(error, self.robot)}"
            ) from error
        self._measured = (q[None].copy(), dq[None].copy())

    def state_report(self) -> dict:
        """What the robot says now and whether it passes the checks (the dry run's report)."""
        self._read_state()
        q = self._measured[0]
        tool = self.kinematics(q).position
        state = self.robot.state
        return {
            "host": self.cfg.host,
            "q": q[0].tolist(),
            "dq": self._measured[1][0].tolist(),
            "tau_J": np.array(state.tau_J, float).tolist(),
            "tool_position": tool[0].tolist(),
            "robot_mode": str(state.robot_mode),
            "errors": _flag_words(state.current_errors),
            "check": self.limits.violation(q, tool, "the measured configuration") or "ok",
        }

    # Backend interface -----------------------------------------------------------------------------
    def measured(self):
        return self._measured[0].copy(), self._measured[1].copy()

    def object_pose(self):
        raise NotImplementedError("the Franka backend measures no object (task=reach only)")

    def reset(self, mask: np.ndarray, qpos: np.ndarray) -> None:
        """Stop the running motion, ask the operator, move slowly to the start, start the 1 kHz law."""
        start = np.asarray(qpos, float).reshape(-1)[:N_JOINTS]
        self._episode += 1
        self._stop_motion()
        problem = self.limits.violation(start[None], self.kinematics(start[None]).position, "the start configuration")
        if problem:
            raise EpisodeAborted(problem)
        if self.cfg.confirm:
            answer = self.ask(
                f"Episode {self._episode}: move the robot slowly to the start q = "
                f"{np.round(start, 3).tolist()}? Keep the user stop at hand. [y/N] "
            )
            if str(answer).strip().lower() not in ("y", "yes"):
                raise EpisodeAborted(f"the operator declined the move to episode {self._episode}'s start")
        self._check_interrupt()
        franky = self.franky
        try:
            self.robot.move(franky.JointMotion(start, relative_dynamics_factor=float(self.cfg.start_speed)))
            self._await_idle()  # a position motion's loop ends a little after it returns; the torque motion needs it ended
            self._read_state()
            stream = _Stream(franky)
            motion = franky.JointImpedanceTrackingMotion(
                stiffness=self.impedance.stiffness, damping=self.impedance.damping, compensate_coriolis=False
            )
            stream.motion, stream.q_ref = motion, self._measured[0][0].copy()
            motion.register_callback(stream)
            motion.set_reference(franky.JointReference(q=self._measured[0][0]))
            self.robot.move(motion, asynchronous=True, limit_rate=False, cutoff_frequency=MAX_CUTOFF_HZ)
        except EpisodeAborted:
            raise
        except Exception as error:
            raise EpisodeAborted(explain(error, self.robot)) from error
        self._stream = stream
        q = self._measured[0]
        self.targets.reset(q, np.ones(1, bool))
        self.safety.reset(q)
        self.controller_tau[:] = 0.0

    def _plan(self, command: JointCommand, n_ticks: int):
        """The step's 1 kHz references: the action space's targets through the safety layer."""
        q_d, dq_d, tau_ff = self.targets.ticks(command, n_ticks, self.dt)
        q_ref, dq_ref = np.empty_like(q_d), np.empty_like(dq_d)
        for k in range(n_ticks):
            q_ref[:, k], dq_ref[:, k] = self.safety(q_d[:, k]) if self.safety.enabled else (q_d[:, k], dq_d[:, k])
        return q_ref[0], dq_ref[0], tau_ff[0]

    def step(self, command: JointCommand) -> tuple[Ticks, np.ndarray]:
        self._check_interrupt()
        windows = clock_windows(self._steps, CONTROL_HZ, self.policy_hz, self.constraint_hz)
        self._steps += 1
        q_ref, dq_ref, tau_ff = self._plan(command, sum(windows))
        problem = self.limits.violation(
            q_ref, self.kinematics(q_ref).position, f"the target of policy step {self._steps}"
        )
        if problem:
            raise EpisodeAborted(problem)  # nothing of this step was sent
        stream = self._stream
        stream.load(q_ref, dq_ref, tau_ff)
        self._wait(stream)
        records = stream.take()
        q, dq, tau, law, q_d = (np.stack([r[i] for r in records])[None] for i in range(5))
        self._measured = (q[:, -1].copy(), dq[:, -1].copy())
        self.controller_tau = law[:, -1].copy()
        problem = self.limits.violation(
            q[0], self.kinematics(q[0]).position, f"the measured state of policy step {self._steps}"
        )
        if problem:
            raise EpisodeAborted(problem)
        # Judged on the constraint clock: the recorded ticks (the plan's, and any the robot ran while the
        # policy computed) split into the step's windows.
        per_step = max(1, len(windows) if self.constraint_hz < CONTROL_HZ else q.shape[1])
        counts = [len(part) for part in np.array_split(np.arange(q.shape[1]), per_step) if len(part)]
        judged = (
            None
            if len(counts) == q.shape[1]
            else Ticks(*metrics.window_means(q, dq, tau, counts), q_d, 1.0 / self.constraint_hz)
        )
        return Ticks(q, dq, tau, q_d, self.dt, judged=judged), np.zeros(1, bool)

    def _wait(self, stream: _Stream) -> None:
        """Until the robot ran the step's plan; EpisodeAborted on a reflex, a lost connection or Ctrl-C."""
        while not stream.done.wait(0.01):
            self._check_interrupt()
            if not self.robot.is_in_control:
                self._motion_failure("the robot stopped the motion")
            if time.monotonic() - stream.last_tick > float(self.cfg.connection_timeout_s):
                self._motion_failure(
                    f"lost the connection to the robot: no state for {self.cfg.connection_timeout_s} s"
                )
        if stream.error is not None:
            raise EpisodeAborted(f"the 1 kHz callback failed: {stream.error!r}") from stream.error

    def _motion_failure(self, fallback: str) -> None:
        """Raise EpisodeAborted with the motion's own exception in plain words when franky has one."""
        try:
            self.robot.join_motion(timeout=float(self.cfg.connection_timeout_s))
        except Exception as error:
            raise EpisodeAborted(explain(error, self.robot)) from error
        raise EpisodeAborted(fallback)

    # Stopping --------------------------------------------------------------------------------------
    def _check_interrupt(self) -> None:
        if self._interrupted:
            self._interrupted = False
            raise EpisodeAborted("interrupted by the operator (Ctrl-C); the robot was stopped")

    def interrupt(self, *_args) -> None:
        """Ctrl-C: stop the robot now; the episode ends at the next check (a second Ctrl-C kills)."""
        self._interrupted = True
        signal.signal(signal.SIGINT, signal.default_int_handler)
        self._stop_motion(wait=False)

    def _stop_motion(self, wait: bool = True) -> None:
        """Bring a running torque motion to rest (franky's TorqueStopMotion: damping only, then done)."""
        self._stream = None
        try:
            if self.robot.is_in_control:
                self.robot.move(self.franky.TorqueStopMotion(), asynchronous=True)
            if wait:
                self.robot.join_motion(timeout=5.0)
                self._await_idle()
        except Exception as error:  # the motion had failed already: report it, the robot holds itself
            print(f"real.franka: stopping the robot: {explain(error, self.robot)}", file=sys.stderr)

    def _await_idle(self, timeout: float = 5.0) -> None:
        """Until no control loop runs (franky refuses a motion of another type while one does)."""
        deadline = time.monotonic() + timeout
        while self.robot.is_in_control:
            self.robot.join_motion(timeout=0.05)
            if time.monotonic() > deadline:
                raise EpisodeAborted(f"the robot's previous motion did not end within {timeout} s")

    def close(self) -> None:
        try:
            self._stop_motion()
        finally:
            self.robot = None


def make_franka_env(cfg, ask=input, robot=None):
    """The PandaVecEnv of cfg's task and action space on the physical robot of real.franka."""
    from pipeline.envs.factory import make_action_space, make_impedance, make_task, robot_safety
    from pipeline.envs.vec_env import PandaVecEnv
    from pipeline.robot.model import JointDynamics, load_scene

    model = load_scene(cfg.task.name, 1.0 / cfg.sim.physics_hz, JointDynamics(cfg.sim.armature, cfg.sim.joint_damping))
    action_space = make_action_space(cfg)
    kinematics = PandaKinematics(model)
    franka = cfg.real.franka
    constraint_hz = cfg.sim.physics_hz if franka.constraint_hz is None else franka.constraint_hz
    backend = FrankaBackend(
        franka,
        model,
        make_impedance(cfg, action_space),
        cfg.sim.policy_hz,
        constraint_hz,
        robot_safety(cfg),
        torque_mode=action_space.mode == "torque",
        kinematics=kinematics,
        ask=ask,
        robot=robot,
    )
    return PandaVecEnv(
        make_task(cfg), action_space, backend, kinematics, cfg.task.episode_steps, cfg.seed + 3, track_constraints=True
    )


#: The paper's safety layer on the targets, conf/real/twin.yaml's `safety` (real.franka.safety overrides keys).
FRANKA_SAFETY = {"enabled": True, "low_pass": True, "rate_limit": True, "cutoff_hz": 5.0, "margin": 1.0}


def is_interactive() -> bool:
    """Whether an operator can answer the confirmation prompts."""
    return sys.stdin is not None and sys.stdin.isatty()
