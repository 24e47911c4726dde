"""OTE of push runs: a box that leaves the table ends its episode on the robot and in the replay, each
at its own step (pipeline/stages/metrics.py ote_against_replay). Tables only, no simulator."""

import pandas as pd
import pytest

from pipeline.stages.metrics import ote_against_replay


def table(episode_steps: dict[int, int], q: float, lost_at: dict[int, int] | None = None) -> pd.DataFrame:
    """Rows for each episode's steps 0..n-1, every joint at q, the end effector at (q, 0, 0); object_lost
    set on the step given in lost_at, where that episode's rows end."""
    lost_at = lost_at or {}
    rows = []
    for episode, n in episode_steps.items():
        for step in range(lost_at.get(episode, n - 1) + 1):
            row = {"episode": episode, "step": step, "ee_x": q, "ee_y": 0.0, "ee_z": 0.0}
            rows.append(row | {f"q_{j}": q for j in range(7)} | {"object_lost": step == lost_at.get(episode)})
    return pd.DataFrame(rows)


def test_the_replay_steps_after_a_real_episode_ended_do_not_count():
    real = table({0: 5, 1: 5}, 0.0, lost_at={1: 2})  # the robot's box left the table at step 2 of episode 1
    replayed = table({0: 5, 1: 5, 7: 5}, 0.1)  # the replay ran episode 1 to the end; 7 is no real episode
    replayed.loc[(replayed.episode == 1) & (replayed.step > 2), [f"q_{j}" for j in range(7)]] = 9.0
    assert ote_against_replay(real, replayed)[0] == pytest.approx(0.1)


def test_ote_averages_over_the_steps_both_have_where_the_replay_lost_its_box_first():
    real = table({0: 5, 1: 5}, 0.0)
    replayed = table({0: 5, 1: 5}, 0.1, lost_at={1: 1})
    assert ote_against_replay(real, replayed) == pytest.approx((0.1, 0.1))


def test_a_replay_that_is_shorter_without_losing_its_box_still_fails():
    real = table({0: 5}, 0.0)
    with pytest.raises(ValueError, match="share only 3"):  # reach: the replay must reproduce every real step
        ote_against_replay(real, table({0: 3}, 0.1))


def test_no_replay_no_ote():
    assert ote_against_replay(table({0: 5}, 0.0), None) == (None, None)


def test_a_lost_box_in_one_episode_does_not_excuse_another_shorter_one():
    real = table({0: 5, 1: 5}, 0.0)
    replayed = table({0: 3, 1: 5}, 0.1, lost_at={1: 1})  # episode 0 is short with its box still on the table
    with pytest.raises(ValueError, match="share only"):
        ote_against_replay(real, replayed)
