"""N worlds of one (task, action space, backend), stepped together in numpy.

This is the environment every stage uses: training wraps it for TorchRL (envs/torchrl_env.py),
evaluation and replay call it directly. The backend is the only part that differs between the
training simulation and the real robot (twin, hardware).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline import metrics
from pipeline.control.action_spaces import ActionSpace, Feedback
from pipeline.envs import single
from pipeline.envs.table import Table
from pipeline.envs.tasks import EpisodeStart, Task, WorldState
from pipeline.robot.kinematics import PandaKinematics

IDENTITY_QUAT = np.array([1.0, 0.0, 0.0, 0.0])
# No valid state of the arm or the box is this many metres or rad/s from zero; a blown-up world can stay
# finite in float64 for a few steps (a box flung off at 1e10 m/s), but not within this bound, which
# float32 (the policy's dtype) holds with room to spare.
OBSERVATION_BOUND = 1e6


@dataclass
class StepResult:
    obs: np.ndarray  # (N, obs_dim), finite
    reward: np.ndarray  # (N,)
    done: np.ndarray  # (N,) the episode ended (time limit, instability or the object lost)
    success: np.ndarray  # (N,) task distance below the success threshold now
    unstable: np.ndarray  # (N,) the physics blew up during this step; the world was reset
    record: dict = field(default_factory=dict)  # per-step trajectory fields (see `PandaVecEnv.step`)
    reward_terms: dict = field(default_factory=dict)  # (N,) per term of task.reward_names; they sum to reward
    object_lost: np.ndarray | None = None  # (N,) the box left the table in this step: a terminal state
    distance: np.ndarray | None = None  # (N,) task.task_distance at the step's end (before any reset)


class ObjectRandomization:
    """Per-episode friction and mass of the pushed box, uniform in the given ranges (conf/dr/)."""

    def __init__(self, friction: tuple[float, float], mass: tuple[float, float], geom: int, body: int):
        self.friction, self.mass, self.geom, self.body = friction, mass, geom, body

    def apply(self, backend, worlds: np.ndarray, rng: np.random.Generator) -> None:
        """Draw new parameters for the given worlds (indices) into the backend's per-world model fields."""
        model = backend.model  # the nominal box, which the per-world values scale
        mass = rng.uniform(*self.mass, len(worlds))
        friction = rng.uniform(*self.friction, len(worlds))
        backend.per_world("geom_friction")[worlds, self.geom, 0] = friction
        backend.per_world("body_mass")[worlds, self.body] = mass
        backend.per_world("body_inertia")[worlds, self.body] = (
            model.body_inertia[self.body] * (mass / model.body_mass[self.body])[:, None]
        )
        # Mass and inertia feed constants MuJoCo derives at compile time (the box's mass matrix, dof_M0):
        # without recomputing them the box's dynamics mix the new and the nominal mass (docs/physics.md).
        backend.refresh_constants(worlds)


class PandaVecEnv:
    def __init__(
        self,
        task: Task,
        action_space: ActionSpace,
        backend,
        kinematics: PandaKinematics,
        episode_steps: int,
        seed: int,
        randomization: ObjectRandomization | None = None,
        track_constraints: bool = False,
        stagger_episodes: bool = False,
    ):
        self.task, self.action_space, self.backend, self.kinematics = task, action_space, backend, kinematics
        # Training: the first full reset gives each world a random head start on its time limit, so
        # the worlds' episodes end at different steps and every rollout holds every phase of an episode.
        self._stagger = stagger_episodes
        # Push training: a new episode's box starts where the last one left it, by the evaluation's
        # chaining rule (Push.next_objects), so training starts boxes where evaluation does. Off until
        # training switches it on (task.chain_episodes, from task.chain_episodes_after frames on).
        self._chain = False
        self.n_worlds, self.episode_steps = backend.n_worlds, episode_steps
        self.randomization, self.track_constraints = randomization, track_constraints
        self.seed(seed)
        n = self.n_worlds
        self.goal = np.zeros((n, 3))
        self.steps = np.zeros(n, dtype=np.int64)
        self.previous_action = np.zeros((n, action_space.dim))
        self.obs = np.zeros((n, task.obs_dim))
        self._history = None
        # The constraint flags' function (metrics.constraint_violations' signature and results); the
        # single Gymnasium env sets envs/single.py's, the same flags at a fraction of the cost for N = 1.
        self.constraint_violations = metrics.constraint_violations
        # The reward terms' function and their sum (Task.reward_terms_and_sum's signature and results); the
        # single env sets envs/single.py's RewardTerms, which computes them for one world on Python floats.
        self.reward_terms_and_sum = task.reward_terms_and_sum
        self.fb: Feedback | None = None  # the feedback measured at the end of the last step or reset
        self._fresh = np.ones(n, bool)
        self.unstable_total = 0  # worlds reset because their physics blew up, since construction
        # Push: episodes ended because the box left the table (a terminal state), since construction.
        self.table = Table.from_model(backend.model) if task.has_object else None
        self.object_lost_total = 0
        self._object_off = np.zeros(n, bool)  # the box is off the table in this episode already
        self._episode_obj = np.full((n, 3), np.nan)  # where each world's box started its episode (NaN: none yet)

    def seed(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    # What the robot and the world look like now -----------------------------------------------
    def _feedback(self, worlds: np.ndarray | None = None) -> Feedback:
        """What the robot measures now, in every world or in the given ones (indices)."""
        q, dq = self.backend.measured()
        tau = self.backend.controller_tau
        if worlds is not None:
            q, dq, tau = q[worlds], dq[worlds], tau[worlds]
        return Feedback(q, dq, tau.copy(), self.kinematics(q))

    def _world(self, fb: Feedback) -> WorldState:
        obj = obj_quat = None
        if self.task.has_object:
            obj, obj_quat = self.backend.object_pose()
        return WorldState(fb.q, fb.dq, fb.ee.position, self.goal, obj, obj_quat)

    # Episodes ------------------------------------------------------------------------------------
    def reset(self, mask: np.ndarray | None = None, start: EpisodeStart | None = None) -> np.ndarray:
        """Start new episodes in the masked worlds (all by default); `start` fixes their initial
        configuration, goal and object (rows for the masked worlds), else the task samples them."""
        if mask is None and getattr(self, "_restored", False):
            self._restored = False  # resuming: the worlds continue, the reset only hands out their observation
            return self.obs
        mask = np.ones(self.n_worlds, bool) if mask is None else np.asarray(mask, bool)
        worlds = np.flatnonzero(mask)
        if len(worlds) == 0:
            return self.obs
        start = start or self._sample_start(worlds)
        qpos = start.q
        if self.task.has_object:
            self._episode_obj[worlds] = start.obj
            qpos = np.concatenate([start.q, start.obj, np.tile(IDENTITY_QUAT, (len(worlds), 1))], axis=1)
            if self.randomization is not None:
                self.randomization.apply(self.backend, worlds, self.rng)
        self.backend.reset(mask, qpos)
        self.goal[mask] = start.goal
        self.steps[mask] = 0
        if self._stagger and mask.all():
            self.steps[:] = self.rng.integers(0, self.episode_steps, self.n_worlds)
            self._stagger = False
        self.previous_action[mask] = 0.0
        self._fresh |= mask
        self._object_off[mask] = False
        # A partial reset (a few worlds ending off the beat) measures only those worlds.
        partial = len(worlds) < self.n_worlds and self.fb is not None
        self.fb = self.fb.with_rows(worlds, self._feedback(worlds)) if partial else self._feedback()
        self.action_space.reset(self.fb, mask)
        self.obs = self.task.observe(self._world(self.fb))
        return self.obs

    @property
    def chain_episodes(self) -> bool:
        """Whether a new episode's box starts where the last one left it (tasks with an object only)."""
        return self._chain

    @chain_episodes.setter
    def chain_episodes(self, on: bool) -> None:
        self._chain = bool(on) and self.task.has_object

    def _sample_start(self, worlds: np.ndarray):
        """The task's random start for these worlds; with chained episodes each box starts where its
        last episode left it, unless the chaining rule starts it afresh."""
        if not self._chain:
            return self.task.sample_start(self.rng, len(worlds))
        end, _ = self.backend.object_pose()
        objects = self.task.next_objects(self.rng, self._episode_obj[worlds], end[worlds], self._object_off[worlds])
        return self.task.sample_start(self.rng, len(worlds), obj=objects)

    def step(self, action: np.ndarray) -> StepResult:
        action = np.asarray(action, dtype=np.float64)
        fb = self.fb
        command, target = self.action_space(action, fb)
        ticks, unstable = self.backend.step(command)
        next_fb = self._feedback()
        world = self._world(next_fb)
        reward_terms, reward = self.reward_terms_and_sum(world, action, self.previous_action)
        success = self.task.success(world)
        distance = self.task.task_distance(world)  # success's (computed once), before a reset moves a goal
        obs = self.task.observe(world)
        record = {}
        if self.track_constraints:
            judged = ticks.for_constraints
            flags, self._history = self.constraint_violations(
                judged.q, judged.dq, judged.tau, judged.dt, history=self._history, fresh=self._fresh
            )
            record = {
                "a": action,
                "target": target,
                "feedback": self.action_space.feedback(fb),
                "next_feedback": self.action_space.feedback(next_fb),
                "q": next_fb.q,
                "dq": next_fb.dq,
                "tau": ticks.tau[:, -1],
                "ee": world.ee,
                "goal": self.goal.copy(),
                "obj": world.obj,
                "obj_quat": world.obj_quat,
                "reward": reward,
                "success": success,
                "viol": flags,
            }
        self._fresh[:] = False
        self.steps += 1
        self.previous_action = action.copy()
        done = self.steps >= self.episode_steps
        # A world that blew up ends its episode with the last finite observation and no reward, and is
        # reset at once so that no NaN ever reaches the policy or the learner.
        unstable |= self._out_of_bounds(obs, reward)
        # A box off the table ends its episode in a terminal state (no success, no bootstrap), flagged in
        # the step it leaves; its world stays as it is until the caller resets it, as at a time limit.
        if self.table is None:  # no box to lose
            lost = np.zeros(self.n_worlds, bool)
        else:
            off = self.table.object_lost(world.obj) & ~unstable
            lost, self._object_off = off & ~self._object_off, self._object_off | off
            if lost.any():
                self.object_lost_total += int(lost.sum())
                success[lost] = False
                done |= lost
        if unstable.any():
            self.unstable_total += int(unstable.sum())
            obs[unstable], reward[unstable], success[unstable] = self.obs[unstable], 0.0, False
            for term in reward_terms.values():
                term[unstable] = 0.0
            done |= unstable
            self.fb = next_fb  # the other worlds' feedback, which the reset keeps
            self.reset(unstable)  # new episodes in those worlds; this step still returns the kept obs
            next_fb = self.fb
        record["unstable"] = unstable
        record["object_lost"] = lost
        self.fb = next_fb
        self.obs = obs
        return StepResult(obs, reward, done, success, unstable, record, reward_terms, lost, distance)

    def _out_of_bounds(self, obs: np.ndarray, reward: np.ndarray) -> np.ndarray:
        """Worlds with an observation beyond OBSERVATION_BOUND or a reward not finite (NaN fails both), (N,)
        bool. One world's on Python floats, where numpy's cost per call is most of the test's time
        (tests/unit/test_single_world.py holds both equal)."""
        if self.n_worlds == 1:
            return single.out_of_bounds(obs, reward, OBSERVATION_BOUND)
        return ~((np.abs(obs) < OBSERVATION_BOUND).all(axis=1) & np.isfinite(reward))

    # Checkpointing -------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """Everything needed to continue exactly where the worlds are (numpy arrays and the RNG)."""
        return {
            "backend": self.backend.state_dict(),
            "integrator": None
            if self.action_space.integrator.previous is None
            else self.action_space.integrator.previous.copy(),
            "goal": self.goal.copy(),
            "steps": self.steps.copy(),
            "previous_action": self.previous_action.copy(),
            "obs": self.obs.copy(),
            "fresh": self._fresh.copy(),
            "history": self._history,
            "object_off": self._object_off.copy(),
            "episode_obj": self._episode_obj.copy(),
            "rng": self.rng.bit_generator.state,
            "unstable_total": self.unstable_total,
            "object_lost_total": self.object_lost_total,
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore the worlds; the next full reset() (the collector's first) keeps them as they are."""
        self.backend.load_state_dict(state["backend"])
        self.action_space.integrator.previous = None if state["integrator"] is None else state["integrator"].copy()
        self.goal, self.steps = state["goal"].copy(), state["steps"].copy()
        self.previous_action, self.obs = state["previous_action"].copy(), state["obs"].copy()
        self._fresh, self._history = state["fresh"].copy(), state["history"]
        self._object_off = np.asarray(state.get("object_off", np.zeros(self.n_worlds, bool))).copy()
        self._episode_obj = np.asarray(state.get("episode_obj", np.full((self.n_worlds, 3), np.nan))).copy()
        self.rng.bit_generator.state = state["rng"]
        self.unstable_total = int(state.get("unstable_total", 0))
        self.object_lost_total = int(state.get("object_lost_total", 0))
        self.fb = self._feedback()
        self._restored = True

    def close(self) -> None:
        self.backend.close()
