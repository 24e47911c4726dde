"""real=franka without a robot: its config is checked before any work, the checks that every target
passes, and libfranka's errors in plain words (the protocol itself: tests/integration/test_franka.py)."""

from __future__ import annotations

import io

import numpy as np
import pytest

from pipeline.compose import load_config
from pipeline.config import ConfigError
from pipeline.errors import UserError
from pipeline.real.franka import Limits, explain
from pipeline.robot.limits import JOINT, Q_DEFAULT

FRANKA = ["tracking=none", "real=franka", "real.franka.host=172.16.0.2"]


@pytest.mark.parametrize(
    "overrides,message",
    [
        (["tracking=none", "real=franka"], r"real.franka.host=None must name the robot's FCI address"),
        ([*FRANKA, "task=push"], r"real=franka runs task=reach only, not task='push'"),
        ([*FRANKA, "real.franka.realtime=soft"], r"real.franka.realtime='soft' is unknown; valid: enforce, ignore"),
        ([*FRANKA, "real.franka.start_speed=2"], r"real.franka.start_speed=2.0 must be in \(0, 1\]"),
        (
            [*FRANKA, "real.franka.workspace_min=[1,0,0]"],
            r"real.franka.workspace_min=\[1.0, 0.0, 0.0\] and workspace_max",
        ),
        ([*FRANKA, "+real.franka.safety.cutoff=3"], r"real.franka.safety has unknown keys \['cutoff'\]"),
        (
            [*FRANKA, "stages=[gap]"],
            r"the gap stage varies the twin's factors and needs real.backend=twin, not 'franka'",
        ),
    ],
)
def test_bad_franka_config_is_refused_before_any_work(overrides, message):
    with pytest.raises(ConfigError, match=message):
        load_config(overrides)


def test_the_default_franka_config_is_the_papers_chain():
    franka = load_config(FRANKA).real.franka
    assert not franka.dry_run and franka.confirm and franka.realtime == "enforce"
    assert franka.safety == {"enabled": True, "low_pass": True, "rate_limit": True, "cutoff_hz": 5.0, "margin": 1.0}
    assert franka.constraint_hz == load_config(FRANKA).sim.physics_hz


def test_confirmation_without_a_terminal_is_refused_before_connecting(tmp_path, monkeypatch):
    from pipeline.stages.eval_real import evaluate_franka

    monkeypatch.setattr("sys.stdin", io.StringIO(""))
    with pytest.raises(UserError, match=r"real.franka.confirm=true asks the operator .* set real.franka.confirm=false"):
        evaluate_franka(load_config(FRANKA), tmp_path)


def _limits(**changes):
    franka = load_config(FRANKA).real.franka
    for key, value in changes.items():
        setattr(franka, key, value)
    return Limits.from_config(franka)


def test_a_target_inside_passes_and_the_first_bad_tick_is_named():
    limits = _limits()
    q = np.tile(Q_DEFAULT, (3, 1))
    tool = np.tile([0.5, 0.0, 0.4], (3, 1))
    assert limits.violation(q, tool, "the target") is None
    q[2, 3] = JOINT.q_max[3] - 0.01  # inside Franka's limit, not inside the 0.05 rad margin
    assert limits.violation(q, tool, "the target") == (
        "the target (tick 2) has joint 4 at -0.0798 rad, outside [-3.0218, -0.1198] (Franka's limits less real.franka.joint_margin)"
    )
    q[2] = Q_DEFAULT
    tool[1, 2] = 0.95
    assert "the target (tick 1) puts the tool at z=0.9500 m, outside the workspace box [0.05, 0.9]" in limits.violation(
        q, tool, "the target"
    )
    tool[1, 2] = np.nan
    assert limits.violation(q, tool, "the target") == "the target is not finite"


class NetworkException(Exception):
    """Named as franky's: explain() goes by the exception's type name."""


class ControlException(Exception):
    pass


class RealtimeException(Exception):
    pass


def test_libfrankas_errors_in_plain_words():
    assert explain(NetworkException("libfranka: UDP receive: Timeout")).startswith("lost the connection to the robot")
    said = explain(
        ControlException('libfranka: Move command aborted: motion aborted by reflex! ["joint_velocity_violation"]')
    )
    assert said.startswith("the robot stopped itself on a reflex") and "joint_velocity_violation" in said
    assert "PREEMPT_RT" in explain(RealtimeException("libfranka: Running kernel does not have realtime capabilities."))
    assert explain(ValueError("x")) == "ValueError: x"
