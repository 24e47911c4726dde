"""Reach and push: observations, rewards, success, and how episodes start.

A task sees the world through `WorldState` (batched arrays) and never touches the simulator, so the
same task runs on the training simulation, the twin and recorded logs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.config import RewardConfig
from pipeline.envs import rewards
from pipeline.robot.limits import JOINT, Q_DEFAULT


@dataclass
class WorldState:
    q: np.ndarray  # (N, 7)
    dq: np.ndarray  # (N, 7)
    ee: np.ndarray  # (N, 3) end-effector position
    goal: np.ndarray  # (N, 3)
    obj: np.ndarray | None = None  # (N, 3) object position (push)
    obj_quat: np.ndarray | None = None  # (N, 4) object orientation, w x y z (push)
    # What tasks derived from this state, by task (Task.task_distance, which a step's reward, success and
    # info all read). A WorldState stands for one moment: a world that moved on needs a new one.
    derived: dict = field(default_factory=dict, repr=False, compare=False)


@dataclass
class EpisodeStart:
    q: np.ndarray  # (n, 7)
    goal: np.ndarray  # (n, 3)
    obj: np.ndarray | None = None  # (n, 3)


class Task:
    name: str
    obs_dim: int
    has_object: bool = False
    reward_names: tuple[str, ...]  # the keys of reward_terms(), in order

    def __init__(self, rewards_: RewardConfig, success_epsilon: float, goal_low, goal_high, init_noise: float):
        self.scales = rewards_
        self.success_epsilon = success_epsilon
        self.goal_low, self.goal_high = np.asarray(goal_low, float), np.asarray(goal_high, float)
        self.init_noise = init_noise

    def sample_start(self, rng: np.random.Generator, n: int, goal: np.ndarray | None = None) -> EpisodeStart:
        raise NotImplementedError

    def _initial_q(self, rng, n):
        return np.clip(Q_DEFAULT + rng.uniform(-self.init_noise, self.init_noise, (n, 7)), JOINT.q_min, JOINT.q_max)

    def observe(self, s: WorldState) -> np.ndarray:
        raise NotImplementedError

    def task_distance(self, s: WorldState) -> np.ndarray:
        """The distance that success and ACC are judged on, in metres (the task's `_distance`, once per state)."""
        d = s.derived.get(self)
        if d is None:
            d = s.derived[self] = self._distance(s)
        return d

    def _distance(self, s: WorldState) -> np.ndarray:
        raise NotImplementedError

    def reward_terms(self, s: WorldState, a: np.ndarray, a_previous: np.ndarray) -> dict[str, np.ndarray]:
        """Each term's signed contribution (penalties negative), (N,) each; the reward is their sum."""
        raise NotImplementedError

    def reward(self, s: WorldState, a: np.ndarray, a_previous: np.ndarray) -> np.ndarray:
        return self.reward_terms_and_sum(s, a, a_previous)[1]

    def reward_terms_and_sum(self, s: WorldState, a: np.ndarray, a_previous: np.ndarray) -> tuple[dict, np.ndarray]:
        """reward_terms() and the reward, their sum (added in reward_names' order)."""
        terms = self.reward_terms(s, a, a_previous)
        return terms, sum(terms.values())

    def success(self, s: WorldState) -> np.ndarray:
        return self.task_distance(s) < self.success_epsilon

    def _penalties(self, s: WorldState, a, a_previous) -> dict[str, np.ndarray]:
        k = self.scales
        return {
            "velocity": -rewards.velocity_penalty(s.dq, k.velocity),
            "smoothness": -rewards.smoothness_penalty(a, a_previous, k.smoothness),
            "neutral": -rewards.neutral_penalty(s.q, Q_DEFAULT, k.neutral),
            "limit": -rewards.limit_penalty(s.q, JOINT.q_min, JOINT.q_max, k.limit),
        }


class Reach(Task):
    """Move the end effector to a goal sampled in a workspace box."""

    name, obs_dim = "reach", 23  # q, dq, ee, goal, goal - ee

    def sample_start(self, rng, n, goal=None):
        goal = rng.uniform(self.goal_low, self.goal_high, (n, 3)) if goal is None else np.asarray(goal, float)
        return EpisodeStart(self._initial_q(rng, n), goal)

    def observe(self, s):
        return np.concatenate([s.q, s.dq, s.ee, s.goal, s.goal - s.ee], axis=-1)

    def _distance(self, s):
        return rewards.distance(s.ee, s.goal)

    reward_names = ("distance", "exact", "velocity", "smoothness", "neutral", "limit")

    def reward_terms(self, s, a, a_previous):
        k = self.scales
        d = self.task_distance(s)
        return {
            "distance": rewards.distance_reward(d, k.distance, k.length_scale),
            "exact": rewards.exact_reward(d, s.dq, k.exact_epsilon, k.exact, k.exact_stillness),
        } | self._penalties(s, a, a_previous)


class Push(Task):
    """Push a box on the table to a goal sampled on the table."""

    name, obs_dim, has_object = "push", 33, True  # q, dq, ee, obj, obj quat, goal, obj - ee, goal - obj

    def __init__(
        self,
        rewards_,
        success_epsilon,
        goal_low,
        goal_high,
        init_noise,
        object_low,
        object_high,
        object_half_size: float,
        min_goal_distance: float,
        area_margin: float = 0.0,
        moved_threshold: float = 0.01,
    ):
        super().__init__(rewards_, success_epsilon, goal_low, goal_high, init_noise)
        self.object_low, self.object_high = np.asarray(object_low, float), np.asarray(object_high, float)
        self.object_half_size, self.min_goal_distance = object_half_size, min_goal_distance
        self.area_margin, self.moved_threshold = area_margin, moved_threshold

    def sample_object(self, rng, n) -> np.ndarray:
        xy = rng.uniform(self.object_low, self.object_high, (n, 2))
        return np.concatenate([xy, np.full((n, 1), self.object_half_size)], axis=1)

    def next_objects(self, rng, start: np.ndarray, end: np.ndarray, lost: np.ndarray) -> np.ndarray:
        """Where the next episodes' boxes start, by the paper's chaining rule: where the last episode
        left them (start, end: (N, 3) positions), unless the box left the goal area by more than
        area_margin, fell off the table (lost) or moved less than moved_threshold; those start afresh."""
        moved = np.linalg.norm(end[:, :2] - start[:, :2], axis=1) >= self.moved_threshold
        low, high = self.goal_low[:2] - self.area_margin, self.goal_high[:2] + self.area_margin
        inside = np.all((end[:, :2] >= low) & (end[:, :2] <= high), axis=1)  # False for NaN too
        keep = moved & inside & ~np.asarray(lost, bool)
        kept = np.concatenate([end[:, :2], np.full((len(end), 1), self.object_half_size)], axis=1)
        return np.where(keep[:, None], kept, self.sample_object(rng, len(end)))

    def sample_goal(self, rng, obj: np.ndarray) -> np.ndarray:
        """Goals on the table at least min_goal_distance from the object (rejection sampling)."""
        goal = np.empty_like(obj)
        pending = np.ones(len(obj), bool)
        for _ in range(100):
            if not pending.any():
                break
            xy = rng.uniform(self.goal_low[:2], self.goal_high[:2], (int(pending.sum()), 2))
            goal[pending, :2], goal[pending, 2] = xy, self.object_half_size
            pending &= np.linalg.norm(goal[:, :2] - obj[:, :2], axis=1) < self.min_goal_distance
        return goal

    def sample_start(self, rng, n, goal=None, obj=None):
        obj = self.sample_object(rng, n) if obj is None else np.asarray(obj, float)
        goal = self.sample_goal(rng, obj) if goal is None else np.asarray(goal, float)
        return EpisodeStart(self._initial_q(rng, n), goal, obj)

    def observe(self, s):
        return np.concatenate([s.q, s.dq, s.ee, s.obj, s.obj_quat, s.goal, s.obj - s.ee, s.goal - s.obj], axis=-1)

    def _distance(self, s):
        return rewards.distance(s.obj, s.goal)

    reward_names = ("distance", "exact", "push", "velocity", "smoothness", "neutral", "limit", "collision")

    def reward_terms(self, s, a, a_previous):
        k = self.scales
        reach = rewards.distance(s.ee, rewards.approach_point(s.obj, s.goal, k.push_approach_offset))
        return (
            {
                "distance": rewards.distance_reward(reach, k.distance, k.length_scale),
                "exact": rewards.exact_reward(reach, s.dq, k.exact_epsilon, k.exact, k.exact_stillness),
                "push": rewards.distance_reward(self.task_distance(s), k.push, k.push_length_scale),
            }
            | self._penalties(s, a, a_previous)
            | {"collision": -rewards.collision_penalty(s.ee[:, 2], k.collision_height, k.collision)}
        )
