"""The real robot: the twin is seeded and deterministic, its dynamics are not the training
simulation's, and the `log` backend computes OTE from recorded trajectories exactly as for the twin."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest
from pipeline_runs import TINY

from pipeline.compose import compose_config, load_config
from pipeline.envs.factory import make_sim_env, make_twin_env
from pipeline.evaluation import run_episodes
from pipeline.robot.limits import N_JOINTS
from pipeline.runner import run_stages

pytestmark = pytest.mark.integration

RUN = ("runs", "reach", "jv", "seed0")
Q = [f"q_{j}" for j in range(N_JOINTS)]


@pytest.fixture(autouse=True)
def _mujoco_log_elsewhere(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def _overrides(root, *extra):
    return [f"paths.root={root}", "tracking=none", *TINY, *extra]


@pytest.fixture(scope="module")
def twin_run(tmp_path_factory):
    """A tiny jv reach run evaluated on the twin: train, eval_real, replay, metrics."""
    root = tmp_path_factory.mktemp("twin_run")
    run_dir = run_stages(compose_config(_overrides(root)), ["train", "eval_real", "replay", "metrics"])
    return root, run_dir


def _eval_real_elsewhere(twin_run, root, *extra):
    """eval_real of the same checkpoint in another run folder."""
    _, run_dir = twin_run
    other = root.joinpath(*RUN)
    other.mkdir(parents=True)
    shutil.copy(run_dir / "checkpoint.pt", other / "checkpoint.pt")
    run_stages(compose_config(_overrides(root, *extra)), ["eval_real"])
    return pd.read_parquet(other / "eval_real.parquet")


def test_twin_is_seeded_and_deterministic(twin_run, tmp_path):
    _, run_dir = twin_run
    first = pd.read_parquet(run_dir / "eval_real.parquet")
    again = _eval_real_elsewhere(twin_run, tmp_path / "again")
    pd.testing.assert_frame_equal(first, again)
    # Every draw of real.twin.seeds, the same episodes on each; one draw alone is that draw.
    seeds = list(load_config(["tracking=none"]).real.twin["seeds"])
    assert list(first["twin_seed"].unique()) == seeds and len(seeds) >= 3
    per_draw = [first[first["twin_seed"] == seed].reset_index(drop=True) for seed in seeds]
    alone = _eval_real_elsewhere(twin_run, tmp_path / "alone", f"real.twin.seeds=[{seeds[1]}]")
    pd.testing.assert_frame_equal(
        alone, per_draw[1].assign(episode=per_draw[1]["episode"] - per_draw[1]["episode"].min())
    )
    # The seed matters: another draw of the dynamics errors gives another trajectory.
    assert np.abs(per_draw[1][Q].to_numpy() - per_draw[0][Q].to_numpy()).max() > 1e-4


def _open_loop(env, actions, start):
    """Joint trajectory (T, 7) of one world under a fixed action sequence."""
    clock = iter(range(len(actions)))
    env.episode_steps = len(actions)
    table = run_episodes(env, lambda _obs: actions[next(clock)][None], start, np.array([0]))
    return table.sort_values("step")[Q].to_numpy()


NOISELESS = ["real.twin.q_noise=0", "real.twin.dq_noise=0"]
NOMINAL = [
    "real.twin.mass_error=0",
    "real.twin.inertia_error=0",
    "real.twin.com_error=0",
    "real.twin.coulomb_friction=[0,0,0,0,0,0,0]",
    "real.twin.viscous_friction=[0,0,0,0,0,0,0]",
    "real.twin.armature=0.1",
    "real.twin.delay_ms=0",
    "real.twin.safety.enabled=false",
]


def test_twin_dynamics_differ_from_training_sim():
    cfg = load_config(["tracking=none", *NOISELESS])
    sim, twin = make_sim_env(cfg, 1, seed=0, track_constraints=True), make_twin_env(cfg, 1, seed=0)
    s, t = sim.backend.model, twin.backend.model
    links = [int(s.jnt_bodyid[j]) for j in range(N_JOINTS)]
    # The models: perturbed link masses, joint friction, more armature.
    assert np.abs(t.body_mass[links] / s.body_mass[links] - 1).max() > 0.01
    assert np.all(s.dof_frictionloss[:N_JOINTS] == 0) and np.all(t.dof_frictionloss[:N_JOINTS] > 0)
    assert np.all(t.dof_armature[:N_JOINTS] > s.dof_armature[:N_JOINTS])
    assert np.all(t.dof_damping[:N_JOINTS] > s.dof_damping[:N_JOINTS])

    # The same open-loop actions from the same start: different joint trajectories.
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.6, 0.6, (60, sim.action_space.dim))
    start = sim.task.sample_start(np.random.default_rng(1), 1)
    q_sim = _open_loop(sim, actions, start)
    np.testing.assert_array_equal(_open_loop(sim, actions, start), q_sim)  # the simulation is deterministic
    q_twin = _open_loop(twin, actions, start)
    assert np.abs(q_twin - q_sim).mean() > 2e-3, "the twin tracks the training simulation too closely"  # ~7e-3 seen
    twin.close()

    # Part of the gap is the dynamics errors themselves: without them (and without the safety layer),
    # the twin's trajectory is another one.
    nominal_twin = make_twin_env(load_config(["tracking=none", *NOISELESS, *NOMINAL]), 1, seed=0)
    perturbed_twin = make_twin_env(
        load_config(["tracking=none", *NOISELESS, "real.twin.safety.enabled=false"]), 1, seed=0
    )
    q_nominal, q_perturbed = _open_loop(nominal_twin, actions, start), _open_loop(perturbed_twin, actions, start)
    assert np.abs(q_perturbed - q_nominal).mean() > 2e-4  # ~1e-3 seen; the encoder resolution is 1e-4 rad
    for env in (sim, nominal_twin, perturbed_twin):
        env.close()


def test_metrics_keep_each_draw_and_their_mean(twin_run):
    _, run_dir = twin_run
    result = json.loads((run_dir / "metrics.json").read_text())
    draws = result["real_draws"]
    assert list(draws) == [str(s) for s in load_config(["tracking=none"]).real.twin["seeds"]]
    for key in ("sr_real", "ecv_real", "nte_real", "ote_rad"):
        values = [d[key] for d in draws.values()]
        assert result[key] == pytest.approx(np.mean(values)), key
        assert result[f"{key}_std"] == pytest.approx(np.std(values, ddof=1)), key


def test_gap_stage_on_a_tiny_run(twin_run):
    from pipeline.real.twin import factors_for
    from pipeline.stages.metrics import key

    root, run_dir = twin_run
    run_stages(compose_config(_overrides(root)), ["gap"])
    table = pd.read_csv(run_dir / "gap.csv")
    result = json.loads((run_dir / "gap.json").read_text())
    factors = [f.name for f in factors_for("reach")]
    seeds = result["draws"]
    expected = ["twin", *(f"without_{f}" for f in factors), "ideal", *(f"only_{f}" for f in factors)]
    assert list(dict.fromkeys(table["variant"])) == expected == list(result["variants"])
    assert len(table) == len(expected) * len(seeds)
    assert set(result["factors"]) == set(factors)
    for budget in result["factors"].values():
        assert set(budget) == {"label", "sr_removed", "sr_alone"}
    assert result["evaluations"] == table["evaluated_as"].nunique() < len(table)  # equal twins ran once
    # The configured twin is eval_real's protocol: the same numbers, draw by draw.
    draws = json.loads((run_dir / "metrics.json").read_text())["real_draws"]
    twin = table[table["variant"] == "twin"].set_index("twin_seed")
    for seed in seeds:
        for metric in ("sr", "ecv", "nte", "acc_all_cm"):
            assert twin.at[seed, metric] == pytest.approx(draws[str(seed)][key(metric, "real")]), metric
    # A seed not among the best real.gap_top_k gets an empty budget (seed 1 ties seed 0, the lower wins).
    other = run_dir.parent / "seed1"
    other.mkdir()
    for name in ("checkpoint.pt", "train.csv"):
        shutil.copy(run_dir / name, other / name)
    run_stages(compose_config(_overrides(root, "seed=1", "real.gap_top_k=1", "real.select_seeds=[0,1]")), ["gap"])
    assert json.loads((other / "gap.json").read_text()) == {"selected": False}
    assert pd.read_csv(other / "gap.csv").empty


def test_log_backend_reproduces_twin_ote(twin_run, tmp_path):
    _, run_dir = twin_run
    twin_metrics = json.loads((run_dir / "metrics.json").read_text())
    recorded = tmp_path / "recorded" / "robot.parquet"
    recorded.parent.mkdir()
    shutil.copy(run_dir / "eval_real.parquet", recorded)

    root = tmp_path / "from_log"
    log_dir = run_stages(
        compose_config(_overrides(root, "real=log", f"real.log_path={recorded}")), ["eval_real", "replay", "metrics"]
    )
    assert not (log_dir / "checkpoint.pt").exists()  # no policy, no twin: only the recorded file
    pd.testing.assert_frame_equal(pd.read_parquet(log_dir / "eval_real.parquet"), pd.read_parquet(recorded))
    metrics = json.loads((log_dir / "metrics.json").read_text())
    assert metrics["ote_rad"] is not None and metrics["ote_rad"] > 0
    assert metrics["ote_rad"] == pytest.approx(twin_metrics["ote_rad"], rel=1e-9)
    assert metrics["ote_m"] == pytest.approx(twin_metrics["ote_m"], rel=1e-9)
    for key in ("sr_real", "ecv_real", "nte_real"):
        assert metrics[key] == pytest.approx(twin_metrics[key]), key

    # OTE comes from the log: another recording (joints off by 0.05 rad) gives another OTE.
    shifted = pd.read_parquet(recorded)
    shifted[Q] += 0.05
    shifted.to_parquet(recorded)
    run_stages(
        compose_config(_overrides(tmp_path / "shifted", "real=log", f"real.log_path={recorded}")),
        ["eval_real", "replay", "metrics"],
    )
    other = json.loads((tmp_path / "shifted").joinpath(*RUN, "metrics.json").read_text())
    assert abs(other["ote_rad"] - metrics["ote_rad"]) > 1e-3

    # A recording as a robot's stack writes it has no twin draws: one table, its own metrics.
    seed = next(iter(twin_metrics["real_draws"]))
    plain = pd.read_parquet(run_dir / "eval_real.parquet")
    plain[plain["twin_seed"] == int(seed)].drop(columns="twin_seed").to_parquet(recorded)
    run_stages(
        compose_config(_overrides(tmp_path / "plain", "real=log", f"real.log_path={recorded}")),
        ["eval_real", "replay", "metrics"],
    )
    single = json.loads((tmp_path / "plain").joinpath(*RUN, "metrics.json").read_text())
    assert "real_draws" not in single and "sr_real_std" not in single
    for key in ("sr_real", "ecv_real", "nte_real", "ote_rad", "acc_real_all_cm"):
        assert single[key] == pytest.approx(twin_metrics["real_draws"][seed][key]), key


def test_a_partial_twin_reset_keeps_the_other_worlds_measurement():
    # The policy has acted on the other worlds' last (noisy) measurement: a reset elsewhere must not
    # draw them a new one, or the twin's first controller tick would track a reading the policy never saw.
    env = make_twin_env(load_config(["tracking=none"]), 4, seed=0)
    try:
        env.reset()
        for _ in range(3):
            env.step(np.zeros((4, env.action_space.dim)))
        before_q, before_dq = env.backend.measured()
        mask = np.array([False, True, False, False])
        env.reset(mask)
        after_q, after_dq = env.backend.measured()
        np.testing.assert_array_equal(after_q[~mask], before_q[~mask])
        np.testing.assert_array_equal(after_dq[~mask], before_dq[~mask])
        assert not np.array_equal(after_q[mask], before_q[mask])
        np.testing.assert_array_equal(env.fb.q, after_q)  # what the action space sees is what the controller uses
    finally:
        env.close()
