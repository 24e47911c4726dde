"""The gap budget's variants, the twin's draws and its constraint clock, without a simulator (except
the model checks at the end, which build the twin's MuJoCo model but never step it)."""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pandas as pd
import pytest

from pipeline import metrics
from pipeline.compose import load_config
from pipeline.real import gap
from pipeline.real.twin import FACTORS, TwinParams, clock_windows, factors_for, twin_model, without
from pipeline.robot.model import JointDynamics
from pipeline.stages.metrics import compute

FIELDS = [f.name for f in dataclasses.fields(TwinParams)]


def configured(*overrides) -> list[TwinParams]:
    return TwinParams.draws(dict(load_config(["tracking=none", *overrides]).real.twin))


def changed(a: TwinParams, b: TwinParams) -> set[str]:
    return {name for name in FIELDS if getattr(a, name) != getattr(b, name)}


# --- the factors and the variants ----------------------------------------------------------------


def test_draws_follow_the_seeds_and_one_draw_stays_possible():
    draws = configured()
    assert [p.seed for p in draws] == list(load_config(["tracking=none"]).real.twin["seeds"])
    assert len(draws) >= 3
    assert all(changed(draws[0], p) == {"seed"} for p in draws[1:])
    assert [p.seed for p in configured("real.twin.seeds=[1234]")] == [1234]


def test_factors_name_existing_fields_and_each_field_once():
    seen = [field for f in FACTORS for field in f.off]
    assert set(seen) <= set(FIELDS) and len(seen) == len(set(seen))
    assert {f.name for f in factors_for("reach")} == {f.name for f in FACTORS} - {"box_friction", "box_mass"}
    assert {f.name for f in factors_for("push")} == {f.name for f in FACTORS}


@pytest.mark.parametrize("scene", ["reach", "push"])
def test_each_variant_changes_exactly_its_factor(scene):
    draws = configured()
    variants = {v.name: v for v in gap.variants(draws, scene)}
    factors = factors_for(scene)
    assert list(variants) == [
        "twin",
        *(f"without_{f.name}" for f in factors),
        "ideal",
        *(f"only_{f.name}" for f in factors),
    ]
    for i, twin in enumerate(draws):
        assert variants["twin"].params[i] == twin
        ideal = variants["ideal"].params[i]
        assert changed(twin, ideal) <= {k for f in factors for k in f.off}
        for f in factors:
            off = variants[f"without_{f.name}"].params[i]
            # Without the factor: its fields at the training simulation's values, nothing else touched.
            assert changed(twin, off) <= set(f.off) and all(getattr(off, k) == v for k, v in f.off.items())
            only = variants[f"only_{f.name}"].params[i]
            # Only the factor: the ideal twin with its fields as configured.
            assert changed(ideal, only) <= set(f.off) and all(getattr(only, k) == getattr(twin, k) for k in f.off)
    # Every configured factor but torque saturation (1.0: the simulation's too) differs from the simulation.
    real = {f.name for f in factors if changed(draws[0], without(draws[0], f))}
    assert real == {f.name for f in factors} - {"torque_saturation"}


def test_plan_evaluates_each_distinct_twin_once():
    draws = configured()
    k = len(draws)
    for scene, torque_mode in [("reach", False), ("push", False), ("reach", True)]:
        variants = gap.variants(draws, scene)
        todo = gap.plan(variants, scene, torque_mode)
        uses = [use for group in todo.values() for use in group]
        assert sorted(uses) == sorted(
            (v.name, p.seed) for v in variants for p in v.params
        )  # every (variant, draw), once
        evaluated_with = {use: key for key, group in todo.items() for use in group}
        seeds = [p.seed for p in draws]
        # The link errors are the only thing a draw changes: without them every draw is one twin.
        for name in ("without_link_errors", "ideal", "only_delay"):
            assert len({evaluated_with[(name, s)] for s in seeds}) == 1
        assert len({evaluated_with[("only_link_errors", s)] for s in seeds}) == k
        # Torque saturation as configured is the simulation's: that variant is the twin.
        assert evaluated_with[("without_torque_saturation", seeds[0])] == evaluated_with[("twin", seeds[0])]
        if torque_mode:  # jt has no safety layer: its filter and limiter variants are the twin
            assert evaluated_with[("without_low_pass", seeds[1])] == evaluated_with[("twin", seeds[1])]
            assert evaluated_with[("only_rate_limit", seeds[0])] == evaluated_with[("ideal", seeds[0])]
        # twin, each factor off, the ideal twin and each factor alone; per draw only what has link errors:
        # 8K + 8 on reach (torque saturation spared twice), 10K + 10 on push (the box), 6K + 6 for jt.
        expected = {("reach", False): 8 * k + 8, ("push", False): 10 * k + 10, ("reach", True): 6 * k + 6}
        assert len(todo) == expected[(scene, torque_mode)]


def test_summary_and_budget():
    rows = [
        {
            "variant": v,
            "kind": kind,
            "factor": f,
            "twin_seed": s,
            "sr": sr,
            "acc_cm": 1.0,
            "acc_all_cm": 2.0,
            "ecv": 0.1,
            "nte": None,
        }
        for v, kind, f, pairs in [
            ("twin", "twin", None, [(1, 0.5), (2, 0.7)]),
            ("without_delay", "without", "delay", [(1, 0.9), (2, 0.9)]),
            ("ideal", "ideal", None, [(1, 1.0), (2, 1.0)]),
            ("only_delay", "only", "delay", [(1, 0.8), (2, 0.6)]),
        ]
        for s, sr in pairs
    ]
    summary = gap.summarise(rows)
    assert summary["twin"]["sr"] == pytest.approx(0.6) and summary["twin"]["sr_std"] == pytest.approx(math.sqrt(0.02))
    assert summary["twin"]["nte"] is None and summary["twin"]["by_draw"]["2"]["sr"] == 0.7
    factor = gap.Factor("delay", "actuation delay", {"delay_ms": 0})
    budget = gap.budget(summary, "reach", sr_sim=1.0, factors=(factor,))
    assert budget["factors"]["delay"]["sr_removed"] == pytest.approx(0.3)
    assert budget["factors"]["delay"]["sr_alone"] == pytest.approx(0.3)
    assert budget["sr_twin_gap"] == pytest.approx(0.4) and budget["sr_ideal_gap"] == pytest.approx(0.0)


# --- the constraint clock ------------------------------------------------------------------------


def test_clock_windows_tile_the_twins_ticks():
    steps = [clock_windows(k, 1000, 60, 120) for k in range(600)]
    assert all(len(w) == 2 and set(w) <= {8, 9} for w in steps)
    ticks = [sum(w) for w in steps]
    assert set(ticks) == {16, 17} and sum(ticks) == 10_000  # exactly 60 Hz over 10 s
    ends = np.cumsum([n for w in steps for n in w])
    np.testing.assert_array_equal(ends, np.floor(np.arange(1, 1201) * 1000 / 120 + 1e-9))
    assert clock_windows(5, 120, 60, 120) == [1, 1]  # the training simulation: every tick its own window
    assert [len(clock_windows(k, 1000, 60, 1000)) for k in range(3)] == [16, 17, 17]  # 1 kHz: every twin tick
    with pytest.raises(ValueError, match="multiple of the policy rate"):
        clock_windows(0, 1000, 60, 100)


def test_window_means_are_what_a_coarse_semi_implicit_step_reports():
    rng = np.random.default_rng(0)
    dt, counts = 1e-3, [8, 9]
    dq = rng.normal(size=(3, 17, 7))
    q = np.cumsum(dq * dt, axis=1)  # q_k = q_{k-1} + dt dq_k
    tau = rng.normal(size=(3, 17, 7))
    q_w, dq_w, tau_w = metrics.window_means(q, dq, tau, counts)
    np.testing.assert_allclose(q_w, q[:, [7, 16]])
    np.testing.assert_allclose(dq_w[:, 0], q[:, 7] / (8 * dt))  # displacement over the window's duration
    np.testing.assert_allclose(dq_w[:, 1], (q[:, 16] - q[:, 7]) / (9 * dt))
    np.testing.assert_allclose(tau_w[:, 1], tau[:, 8:].mean(axis=1))
    with pytest.raises(ValueError, match="counts"):
        metrics.window_means(q, dq, tau, [8, 8])


# --- metrics over several draws ------------------------------------------------------------------


def _table(episodes, success, episode_offset=0):
    rows = []
    for e, ok in zip(range(episodes), success):
        for step in range(2):
            rows.append(
                {
                    "episode": e + episode_offset,
                    "step": step,
                    "success": bool(ok) and step == 1,
                    "violation": step == 0,
                    "ee_x": 0.0,
                    "ee_y": 0.0,
                    "ee_z": 0.0,
                    "goal_x": 0.01 if ok else 0.1,
                    "goal_y": 0.0,
                    "goal_z": 0.0,
                    **{f"viol_{c}": c == "torque" and step == 0 for c in metrics.CONSTRAINTS},
                    "target_0": 0.0,
                    "next_feedback_0": 0.5,
                }
            )
    return pd.DataFrame(rows)


def test_metrics_over_draws_mean_std_and_each_draw(tmp_path):
    draws = [_table(4, [1, 1, 0, 0]).assign(twin_seed=7), _table(4, [1, 1, 1, 1], 4).assign(twin_seed=8)]
    pd.concat(draws).to_parquet(tmp_path / "eval_real.parquet")
    out = compute(tmp_path, np.array([-1.0]), np.array([1.0]))
    assert out["real_draws"]["7"]["sr_real"] == 0.5 and out["real_draws"]["8"]["sr_real"] == 1.0
    assert out["sr_real"] == pytest.approx(0.75) and out["sr_real_std"] == pytest.approx(math.sqrt(0.125))
    assert out["ecv_real"] == 0.5 and out["ecv_breakdown_real"]["torque"] == 0.5 and out["ecv_real_std"] == 0.0
    assert out["acc_real_cm"] == pytest.approx(1.0) and out["nte_real"] == pytest.approx(0.25)


def test_a_table_without_draws_is_one_draw_as_before(tmp_path):
    # real=log: a recording has no twin_seed; its metrics are those of the table itself.
    table = _table(4, [1, 0, 0, 0])
    table.to_parquet(tmp_path / "eval_real.parquet")
    out = compute(tmp_path, np.array([-1.0]), np.array([1.0]))
    assert "real_draws" not in out and "sr_real_std" not in out
    assert out["sr_real"] == metrics.success_rate(table) == 0.25
    assert out["ecv_breakdown_real"] == metrics.ecv_breakdown(table)


# --- the twin's models ---------------------------------------------------------------------------

MODEL_FIELDS = (
    "body_mass",
    "body_inertia",
    "body_ipos",
    "dof_armature",
    "dof_damping",
    "dof_frictionloss",
    "geom_friction",
)


@pytest.mark.parametrize("name", ["friction", "armature", "link_errors", "box_friction", "box_mass"])
def test_a_model_ablation_changes_only_its_model_fields(name):
    twin = configured()[0]
    factor = next(f for f in FACTORS if f.name == name)
    sim = JointDynamics(0.1, 1.0)
    a, b = twin_model("push", twin, sim), twin_model("push", without(twin, factor), sim)
    differ = {field for field in MODEL_FIELDS if not np.array_equal(getattr(a, field), getattr(b, field))}
    expected = {
        "friction": {"dof_damping", "dof_frictionloss"},
        "armature": {"dof_armature"},
        "link_errors": {"body_mass", "body_inertia", "body_ipos"},
        "box_friction": {"geom_friction"},
        "box_mass": {"body_mass", "body_inertia"},
    }[name]
    assert differ == expected
    if name == "armature":
        np.testing.assert_array_equal(b.dof_armature[:7], sim.armature)


def test_the_twins_box_falls_at_g():
    """The twin's 0.6 kg box: its mass matrix follows its mass (mj_setConst), so it falls at g, not 2 g."""
    model = twin_model("push", configured("task=push")[0], JointDynamics(0.1, 1.0))
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    data = mujoco.MjData(model)
    data.qpos[7:10] = [0.5, 0.0, 0.5]  # in the air, away from the arm
    mujoco.mj_forward(model, data)
    dof = model.jnt_dofadr[model.body_jntadr[body]]
    assert model.body_mass[body] == 0.6
    assert data.qacc[dof + 2] == pytest.approx(-9.81, rel=1e-6)
