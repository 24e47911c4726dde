"""The 13 action spaces x reach/push as Gymnasium environments, registered on import.

    import gymnasium as gym
    import pipeline.gym  # registers ActionSpaceStudy/Panda{Reach,Push}[-Twin]-v0
    env = gym.make("ActionSpaceStudy/PandaReach-v0", action_space="oi_delta_jv")
    envs = gym.make_vec("ActionSpaceStudy/PandaReach-v0", num_envs=256, vectorization_mode="vector_entry_point")

`gym.make("pipeline.gym:ActionSpaceStudy/PandaReach-v0", ...)` imports this module itself (Gymnasium
1.x has no plugin entry points: an environment package registers when it is imported). `-Twin-v0`
runs the same policy interface on the twin, the stand-in for the real robot (docs/real_robot.md).
"""

from __future__ import annotations

import gymnasium

from pipeline.gym.env import PandaEnv, PandaVectorEnv, env_config

__all__ = ["PandaEnv", "PandaVectorEnv", "env_config", "register_envs", "ENV_IDS"]

NAMESPACE = "ActionSpaceStudy"
ENV_IDS = {
    f"{NAMESPACE}/Panda{task.capitalize()}{suffix}-v0": {"task": task, "backend": backend}
    for task in ("reach", "push")
    for suffix, backend in (("", "sim"), ("-Twin", "twin"))
}


def register_envs() -> None:
    """Register the four ids (idempotent). Episodes end by themselves (task.episode_steps), so no
    TimeLimit wrapper is added: the time limit is the pipeline's, truncation included."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                env_id,
                entry_point="pipeline.gym.env:PandaEnv",
                vector_entry_point="pipeline.gym.env:PandaVectorEnv",
                kwargs=kwargs,
            )


register_envs()
