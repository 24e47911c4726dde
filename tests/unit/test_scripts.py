"""scripts/: the README's learning table is what render_benchmarks.py makes of docs/bench/learning.jsonl; reward_terms.py;
bench/sweep.py's study estimate."""

from __future__ import annotations

import importlib.util
import re
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from pipeline.compose import compose_config

ROOT = Path(__file__).resolve().parents[2]


def _script(name: str):
    """scripts/<name>.py as a module."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _renderer():
    return _script("render_benchmarks")


def test_the_readme_learning_table_is_the_rendered_one():
    render = _renderer()
    table = render.readme_learning_table(render.load("learning"))
    readme = (ROOT / "README.md").read_text()
    assert render.replace_between(readme, "learning-table", table) == readme, (
        "README's learning table is stale: run python scripts/render_benchmarks.py"
    )


def _sample_report():
    return _script("sample_report")


def test_the_readme_sample_tables_are_the_reports():
    report = _sample_report()
    readme = (ROOT / "README.md").read_text()
    names = re.findall(r"<!-- sample-table:(\w+):begin -->", readme)
    assert "sample" in names
    for name in names:
        tables = report.readme_tables((ROOT / "docs" / name / "table.md").read_text())
        assert report.replace_between(readme, report.marker(name), tables) == readme, (
            f"README's {name} tables are not docs/{name}/table.md's: run python scripts/sample_report.py ROOT {name}"
        )


def test_readme_tables_are_the_tables_of_a_report_in_order():
    text = "# T\n\nintro\n\n## Reaching\n\n| a |\n|---|\n| 1 |\n\n## Pushing\n\n| b |\n|---|\n| 2 |\n"
    assert _sample_report().readme_tables(text) == "| a |\n|---|\n| 1 |\n\n| b |\n|---|\n| 2 |"


def test_todays_defaults_are_the_same_setups_on_any_cpu():
    # train.precision=auto is bf16 on a CPU with native bf16 and fp32 elsewhere: the docs render the
    # rows of either as default runs, whichever machine renders them
    sys.path.insert(0, str(ROOT / "bench"))
    from learning import setup_id, setup_ids

    cfg = compose_config(["task=reach", "action_space=jv"])
    both = {setup_id(cfg, "bf16"), setup_id(cfg, "fp32")}
    assert len(both) == 2 and setup_ids(cfg) == both == _renderer().current_setups("reach", "jv")
    assert setup_ids(compose_config(["task=reach", "action_space=jv", "train.precision=fp32"])) == {
        setup_id(cfg, "fp32")
    }


def test_a_run_whose_overrides_the_defaults_adopted_counts_as_a_default_run():

    render = _renderer()
    current = sorted(render.current_setups("reach", "jv"))[0]
    rows = pd.DataFrame(
        {
            "task": ["reach"] * 3,
            "action_space": ["jv"] * 3,
            "overrides": [[], ["task.ppo.lr=1e-3"], ["x=1"]],
            "setup": ["0123456789ab", "0123456789ab", current],
        }
    )
    # no overrides: a default run of its day; other overrides: an experiment; adopted since: a default run
    assert list(render.at_defaults(rows)) == [True, False, True]


def test_replace_between_keeps_what_is_outside_the_markers():
    render = _renderer()
    text = "a\n<!-- t:begin -->\nold\n<!-- t:end -->\nb"
    assert render.replace_between(text, "t", "new") == "a\n<!-- t:begin -->\nnew\n<!-- t:end -->\nb"


def test_reward_terms_averages_each_term_per_window_of_frames():

    module = _script("reward_terms")
    log = pd.DataFrame(
        {
            "frames": [100, 200, 300, 400],
            "er_mean": [1.0, 3.0, 5.0, 7.0],
            "success": [0, 0, 1, 1],
            "object_lost": [0, 1, 1, 3],
            "reward_push": [0.1, 0.3, 0.5, 0.7],
            "loss_critic": [9, 9, 9, 9],
        }
    )
    table = module.windows(log, 200)
    assert table["frames_to"].tolist() == [200, 400]
    assert table["er_mean"].tolist() == [2.0, 6.0] and table["reward_push"].round(6).tolist() == [0.2, 0.6]
    assert table["object_lost"].tolist() == [1, 2]  # train.csv's totals become the episodes lost per window
    assert "loss_critic" not in table


def _episode(episode, obj_x, goal_x, ee_x, success_at_end=False, steps=60):
    """An eval_sim episode along x: the box from obj_x[0] to obj_x[1], the hand at ee_x throughout."""
    import numpy as np

    t = np.arange(steps)
    box = np.interp(t, [0, steps // 2, steps - 1], [obj_x[0], obj_x[1], obj_x[1]])  # moves, then stalls
    rows = {"episode": episode, "step": t, "success": [False] * (steps - 1) + [success_at_end]}
    rows |= {"obj_x": box, "obj_y": 0.0, "obj_z": 0.03, "goal_x": goal_x, "goal_y": 0.0, "goal_z": 0.03}
    rows |= {"ee_x": ee_x if ee_x is not None else box + 0.05, "ee_y": 0.0, "ee_z": 0.03}
    return pd.DataFrame(rows | {f"dq_{j}": 0.1 for j in range(7)})


def test_push_episodes_names_how_each_episode_ended():
    import numpy as np

    module = _script("push_episodes")
    evaluation = pd.concat(
        [
            _episode(0, (0.5, 0.4), 0.4, None, success_at_end=True),
            _episode(1, (0.5, 0.5), 0.4, 0.9),  # the hand 40 cm away throughout
            _episode(2, (0.65, 0.64), 0.4, None),  # reached, the box moved 1 cm; it started beyond x = 0.6
            _episode(3, (0.5, 0.45), 0.4, None),  # halfway to its goal, then still
            _episode(4, (0.5, 0.6), 0.4, None),  # away from its goal
        ]
    )
    table = module.episodes(evaluation, reach_radius=0.07, object_high_x=0.6)
    assert table["outcome"].tolist() == ["success", "never reached", "box still", "closer, not in", "moved away"]
    assert table["starts_beyond"].tolist() == [False, False, True, False, False]
    assert table.loc[3, "end_to_goal"] == pytest.approx(0.05) and table.loc[3, "hand_at_box_end"] == 1.0
    assert table.loc[3, "end_along"] == pytest.approx(-0.05) and table.loc[3, "end_beside"] == pytest.approx(0.0)
    assert table.loc[4, "end_along"] == pytest.approx(-0.2)  # pushed away: 20 cm short along its line
    assert table.loc[3, "hand_behind_end"] == pytest.approx(1.0)  # the hand on the side away from the goal
    assert table.loc[3, "stalled_step"] == pytest.approx(27, abs=1)  # 90% of its progress by about step 27 of 30
    assert pd.isna(table.loc[4, "stalled_step"])  # no progress toward the goal
    assert table.loc[3, "hand_above_top_end"] == 0.0 and table.loc[3, "hand_height_end"] == pytest.approx(-0.03)
    assert table["hand_tilt_end"].isna().all()  # a table without hand_tilt
    tilted = evaluation.assign(hand_tilt=np.where(evaluation["episode"] == 3, 40.0, 5.0))
    assert module.episodes(tilted, reach_radius=0.07, object_high_x=0.6)["hand_tilt_end"].tolist() == [5, 5, 5, 40, 5]
    summary = module.outcomes(table)
    assert summary.index.tolist() == list(module.OUTCOMES) and summary["episodes"].sum() == 5
    sideways = _episode(5, (0.5, 0.4), 0.4, None)  # at the goal's x, but drifting 4 cm to the side of its line
    sideways["obj_y"] = np.linspace(0.0, 0.04, len(sideways))
    missed = module.episodes(sideways, reach_radius=0.07, object_high_x=0.6).iloc[0]
    assert missed["end_along"] == pytest.approx(0.0) and missed["end_beside"] == pytest.approx(0.04)
    distances = module.by_distance(table)  # episode 2's box starts 25 cm from its goal, the others 10 cm
    assert distances.index[0] == "0-0.15" and distances["episodes"].tolist() == [4, 1]
    assert distances["success"].tolist() == [0.25, 0.0]
    assert distances["moved"].iloc[0] == pytest.approx(0.075)  # the median of 0.1, 0, 0.05, 0.1
    # r_exact's point 5 cm behind the box: the hand 5 cm behind it is there, within 1 cm, and 2 cm above its top
    evaluation["ee_z"] = 0.08
    behind = module.episodes(evaluation, reach_radius=0.01, object_high_x=0.6, approach_offset=0.05)
    assert behind.loc[3, "hand_at_box_end"] == 0.0 and behind.loc[1, "outcome"] == "never reached"
    evaluation["ee_z"] = 0.035
    behind = module.episodes(evaluation, reach_radius=0.01, object_high_x=0.6, approach_offset=0.05)
    assert behind.loc[3, "hand_at_box_end"] == 1.0 and behind.loc[3, "hand_height_end"] == pytest.approx(-0.025)


def test_the_study_estimate_sums_five_seeds_of_every_pair_at_todays_defaults():

    sys.path.insert(0, str(ROOT / "bench"))
    from learning import setup_id
    from sweep import estimate

    def row(task, space, seconds, setup=None, threads=1):
        setup = setup or setup_id(compose_config([f"task={task}", f"action_space={space}"]))
        return {"task": task, "action_space": space, "seconds": seconds, "threads": threads, "setup": setup}

    rows = pd.DataFrame(
        [
            row("reach", "jv", 100.0),
            row("reach", "cp", 300.0),
            row("reach", "jp", 9999.0, setup="old"),
            row("push", "cp", 1000.0),
            row("push", "jv", 10.0, threads=2),  # timed alone on 2 threads: not how the study runs, left out
        ]
    )
    stages = [
        {"stage": "eval_real", "task": "reach", "seconds": 10.0},
        {"stage": "gap", "task": "reach", "seconds": 100.0},
    ]
    out = estimate(rows, stages)
    reach = (100 + 300 + 11 * 200) * 5 + 13 * (3 * 10 + 1 * 100)  # unmeasured pairs at the task's median
    push = 13 * 1000 * 5
    assert out["jobs"] == 2 and out["runs"] == 130  # one-thread runs, two at a time
    assert out["wall_s"] == round((reach + push) / 2)
    assert out["train_s_median"] == {"reach": 200, "push": 1000}
    assert "reach/jp" in out["unmeasured"] and "reach/jv" not in out["unmeasured"] and "push/jv" in out["unmeasured"]


def test_the_study_estimate_at_one_precision_counts_only_its_runs():

    sys.path.insert(0, str(ROOT / "bench"))
    from learning import setup_id
    from sweep import estimate

    def row(task, seconds, precision):
        setup = setup_id(compose_config([f"task={task}", "action_space=jv"]), precision)
        return {
            "task": task,
            "action_space": "jv",
            "seconds": seconds,
            "threads": 1,
            "precision": precision,
            "setup": setup,
        }

    rows = pd.DataFrame([row("reach", 100.0, "bf16"), row("reach", 300.0, "fp32"), row("push", 1000.0, "bf16")])
    assert estimate(rows, [], precision="bf16")["train_s_median"] == {"reach": 100, "push": 1000}
    assert estimate(rows, [])["train_s_median"] == {"reach": 200, "push": 1000}
    assert estimate(rows, [], precision="bf16")["precision"] == "bf16"
    with pytest.raises(SystemExit, match="no push run at today's defaults in fp32"):
        estimate(rows, [], precision="fp32")


def test_plot_learning_draws_the_committed_curves(tmp_path):
    import subprocess

    out = tmp_path / "curves.png"
    result = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "plot_learning.py"),
            "--task",
            "reach",
            "--spaces",
            "jv",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert "bf16" in result.stdout and out.stat().st_size > 10_000


def test_learning_bench_checks_its_overrides_against_each_space_before_training(tmp_path):
    """action_space.c exists for delta spaces only: asked for jv as well, the bench stops in one line
    naming jv, before it trains or writes anything."""
    import subprocess

    out = tmp_path / "rows.jsonl"
    done = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "learning.py"), "--spaces", "oi_delta_jv", "jv", "--out", str(out)]
        + ["--", "action_space.c=1.0"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert done.returncode == 2 and not out.exists()
    assert len(done.stderr.strip().splitlines()) == 1
    assert done.stderr.startswith("config error: with action_space=jv: action_space.c is not a config key")


def test_hand_tilt_is_zero_at_the_default_pose_and_follows_the_wrist():
    """push_episodes.hand_tilt on the bare model: at q_def the tool points straight down; turning the
    wrist about its own axis (joint 7) keeps it so, bending joint 6 by 0.3 rad tilts it by about that much."""
    import numpy as np

    from pipeline.control.action_spaces import Q_DEFAULT

    module = _script("push_episodes")
    poses = np.tile(np.asarray(Q_DEFAULT, float), (3, 1))
    poses[1, 6] += 0.5
    poses[2, 5] += 0.3
    tilt = module.hand_tilt(pd.DataFrame(poses, columns=[f"q_{j}" for j in range(7)]))
    assert tilt[0] == pytest.approx(0.0, abs=1e-6) and tilt[1] == pytest.approx(0.0, abs=1e-6)
    assert tilt[2] == pytest.approx(np.degrees(0.3), abs=0.5)


def test_push_breakdown_splits_the_chained_episodes_by_first_episode_and_start_area():

    sys.path.insert(0, str(ROOT / "bench"))
    from learning import push_breakdown

    # 2 worlds, 3 episodes each (ids 0-1 first, 2-5 chained), two rows an episode; the last row decides.
    starts = [(0.5, 0.0), (0.5, 0.1), (0.65, 0.0), (0.5, -0.2), (0.45, 0.0), (0.7, 0.2)]
    outcomes = [True, False, True, False, True, True]
    rows = [
        {"episode": e, "step": step, "success": outcomes[e] and step == 1, "start_obj_x": x, "start_obj_y": y}
        for e, (x, y) in enumerate(starts)
        for step in (1, 0)  # out of order: the breakdown sorts by step
    ]
    log = pd.DataFrame({"frames": [100_000, 400_000, 800_000, 1_000_000], "success": [0.0, 0.1, 0.5, 0.7]})
    out = push_breakdown(pd.DataFrame(rows), log, 2, [0.4, -0.15], [0.6, 0.15])
    assert out["sr_first"] == 0.5  # episodes 0 and 1
    assert out["sr_start_inside"] == round(2 / 3, 4)  # episodes 0, 1, 4
    assert out["sr_start_outside"] == round(2 / 3, 4) and out["starts_outside"] == 3  # episodes 2, 3, 5
    assert out["train_success_last"] == 0.6  # the iterations after 500k frames: 0.5 and 0.7


def test_push_frames_to_a_level_are_read_per_bin_not_from_one_lucky_iteration():

    sys.path.insert(0, str(ROOT / "bench"))
    from learning import binned, curve_points, first_reaching, frames_to

    # Bin 1 (0-250k frames) has one iteration at 0.9 but averages 0.45; bin 2 averages 0.85.
    frames = [50_000, 100_000, 200_000, 250_000, 300_000, 400_000, 500_000]
    log = pd.DataFrame({"frames": frames, "seconds": [f / 1000 for f in frames]})
    log["success"] = [0.0, 0.9, 0.4, 0.5, 0.8, 0.9, 0.85]
    assert first_reaching(log, "success", 0.8) == (100_000, 100.0)  # what single iterations said
    assert first_reaching(binned(log, "success"), "success", 0.8) == (500_000, 500.0)
    row = {"task": "push", "curve_points": curve_points(log, "success", per_bin=True), "frames_to_80": 100_000}
    assert frames_to(row, 0.8) == 500_000 and frames_to(row, 0.95) is None
    assert frames_to({"task": "reach", "frames_to_95": 40_000.0}, 0.95) == 40_000


def test_a_push_curve_does_not_end_on_its_last_iteration_alone():

    sys.path.insert(0, str(ROOT / "bench"))
    from learning import CURVE_BIN, binned, curve_of, curve_points, frames_to

    # A run of 2 bins and one iteration more (as 6,000,640 frames ends past 24 bins of 250k): that last
    # iteration's lucky 0.9 joins the bin before instead of standing as a curve point of its own.
    frames = [CURVE_BIN // 2, CURVE_BIN, 3 * CURVE_BIN // 2, 2 * CURVE_BIN, 2 * CURVE_BIN + 4096]
    log = pd.DataFrame({"frames": frames, "seconds": [f / 1000 for f in frames], "success": [0.1, 0.2, 0.5, 0.6, 0.9]})
    points = curve_points(log, "success", per_bin=True)
    assert [f for f, _ in points] == [CURVE_BIN, 2 * CURVE_BIN + 4096]
    assert points[-1][1] == round((0.5 + 0.6 + 0.9) / 3, 4)
    assert binned(log.iloc[:4], "success")["frames"].tolist() == [CURVE_BIN, 2 * CURVE_BIN]  # full bins stay
    # Rows stored before the merge end on the lone iteration; frames_to skips that point.
    stored = {"task": "push", "curve_points": [[CURVE_BIN, 0.15], [2 * CURVE_BIN, 0.55], [2 * CURVE_BIN + 4096, 0.9]]}
    assert frames_to(stored, 0.8) is None
    assert frames_to({**stored, "curve_points": stored["curve_points"][:2]}, 0.5) == 2 * CURVE_BIN
    # Reach's points are its grid evaluations, however close: none is dropped.
    assert curve_of({**stored, "task": "reach"}) == stored["curve_points"]


def test_the_tune_table_shows_each_studys_trials_with_the_best_marked():

    render = _renderer()
    rows = [
        {
            "study": study,
            "task": "push",
            "trial": trial,
            "params": {"task.ppo.lr": lr, "task.ppo.epochs": 5},
            "objective": objective,
            "sr_sim": {"jv": objective},
            "spaces": ["jv"],
            "frames": 3_000_000,
            "seconds": 600.4,
            "date": "2026-12-21",
        }
        for study, trial, lr, objective in [("a", 0, 3e-4, 0.2), ("a", 1, 1e-3, 0.5), ("b", 0, 3e-4, 0.1)]
    ]
    table = render.tune_table(pd.DataFrame(rows))
    assert "Study a: task push, spaces jv at 3,000,000 frames; 2 trials, the best trial 1 (0.500)." in table
    assert "Study b:" in table and "| **1** " in table and "| **0** " in table  # b's only trial is its best
    header = table.splitlines()[2]
    assert all(column in header for column in ("objective", "SR jv", "lr", "epochs")) and "0.001" in table


def test_push_policy_contacts_summarises_contacts_per_phase_and_world():
    import numpy as np

    sys.path.insert(0, str(ROOT / "bench"))
    from push_policy_contacts import by_phase, by_world, contact_kind

    assert contact_kind(np.array([0.0, 0.3, -0.95])) == "top" and contact_kind(np.array([1.0, 0.0, 0.2])) == "side"
    steps, n = 300, 2
    kind = np.full((steps, n), "none", dtype=object)
    kind[100:, 0] = "top"  # world 0 drags from above from step 100 on, world 1 pushes a side
    kind[100:200, 1] = "side"
    geom = np.where(kind == "none", "", "fingers_collision").astype(object)
    to_goal = np.tile(np.linspace(0.2, 0.1, steps)[:, None], (1, n))  # both halve their distance...
    to_goal[200:, 1] = 0.02  # ...and world 1 ends at its goal
    travel = np.zeros((steps, n))
    travel[100:, :] = 0.001
    record = {
        "kind": kind,
        "geom": geom,
        "travel": travel,
        "to_goal": to_goal,
        "hand_box_xy": np.full((steps, n), 0.01),
        "table_friction": np.array([0.7, 0.5]),
        "box_mass": np.array([0.5, 0.2]),
    }
    phases = by_phase(Path("run"), record)
    assert [p["phase"] for p in phases] == [[0, 50], [50, 100], [100, 150], [150, 300]]
    assert phases[0]["contact"] == 0.0 and phases[2]["contact"] == 1.0 and phases[2]["top"] == 0.5
    assert phases[2]["geoms"] == {"fingers_collision": 100} and phases[3]["box_travel_none"] == pytest.approx(
        1 / 3, abs=1e-3
    )
    worlds = by_world(Path("run"), record, success_epsilon=0.05, half_size=0.03)
    assert [w["outcome"] for w in worlds] == ["stalled", "success"]
    assert worlds[0]["stalled_step"] == 270 and worlds[0]["after"] == {"top": 30, "side": 0, "none": 0}
    assert worlds[0]["hand_over_box_after"] == 1.0 and worlds[0]["table_friction"] == 0.7


def test_a_sample_report_keeps_its_inputs_and_a_later_root_adds_to_them(tmp_path, monkeypatch):
    """scripts/sample_report.py keeps what it read in docs/NAME/runs; naming docs/NAME as a root with new
    runs rebuilds the report from both, a rerun of a (task, space, seed) replacing the kept one; a run
    not yet evaluated is left out."""
    from test_report import write_run

    report = _sample_report()
    first, later = tmp_path / "first", tmp_path / "later"
    write_run(first / "runs", "reach", "jv", 0, {"sr_sim": 1.0, "er_final": 5.0})
    write_run(first / "runs", "reach", "cp", 0, {"sr_sim": 0.5, "er_final": 4.0})
    write_run(later / "runs", "reach", "cp", 0, {"sr_sim": 0.75, "er_final": 4.5})
    (write_run(later / "runs", "reach", "cv", 0, {"sr_sim": 0.1}) / "metrics.json").unlink()  # still training
    (tmp_path / "README.md").write_text("no markers\n")
    monkeypatch.setattr(report, "ROOT", tmp_path)
    monkeypatch.setattr(report, "README", tmp_path / "README.md")
    kept = tmp_path / "docs" / "s"
    for argv in ([str(first), "--", "s"], [str(kept), str(later), "--", "s"]):
        monkeypatch.setattr(sys, "argv", ["sample_report.py", *argv])
        report.main()
    runs = pd.read_csv(kept / "runs.csv").set_index("action_space")
    assert not (kept / "runs" / "reach" / "cv").exists()
    assert sorted(runs.index) == ["cp", "jv"] and runs.loc["cp", "sr_sim"] == 0.75 and runs.loc["jv", "sr_sim"] == 1.0
    assert sorted(p.name for p in (kept / "runs" / "reach" / "cp" / "seed0").iterdir()) == [
        "config.yaml",
        "metrics.json",
        "train.csv",
    ]


def test_reruns_table_says_whether_a_rerun_ended_where_its_first_run_did():
    base = {"task": "push", "seed": 0, "setup": "s", "precision": "bf16", "bf16_units": "avx512_bf16", "threads": 1}
    rows = pd.DataFrame(
        [
            base | {"action_space": "jv", "commit": "a", "sr_sim": 0.9, "frames_to_80": 1.0, "frames_to_95": None},
            base | {"action_space": "jv", "commit": "b", "sr_sim": 0.9, "frames_to_80": 1.0, "frames_to_95": None},
            base | {"action_space": "cp", "commit": "a", "sr_sim": 0.9, "frames_to_80": 1.0, "frames_to_95": None},
            base | {"action_space": "cp", "commit": "b", "sr_sim": 0.8, "frames_to_80": 1.0, "frames_to_95": None},
            base | {"action_space": "cv", "commit": "a", "sr_sim": 0.9, "frames_to_80": 1.0, "frames_to_95": None},
            base
            | {"action_space": "cv", "commit": "b", "sr_sim": 0.9, "frames_to_80": 1.0, "frames_to_95": None}
            | {"threads": 2},  # another thread count: not a rerun of the first
        ]
    )
    table = _renderer().reruns_table(rows)
    assert table.startswith("1 of 2 reruns ended exactly where their first run did.")
    lines = {line.split("|")[2].strip(): line for line in table.splitlines() if line.startswith("| push")}
    assert (
        set(lines) == {"jv", "cp"}
        and lines["jv"].rstrip(" |").endswith("yes")
        and lines["cp"].rstrip(" |").endswith("no")
    )


@pytest.mark.parametrize("argv", [["a", "--"], ["--", "s"], ["a", "--", "s", "t"]])
def test_sample_report_names_a_malformed_command_line(argv, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["sample_report.py", *argv])
    with pytest.raises(SystemExit, match=r"give ROOT \[ROOT \.\.\.\] -- NAME"):
        _sample_report().main()


def test_precision_table_pairs_the_seeds_trained_in_both_precisions_at_todays_setup(monkeypatch):
    renderer = _renderer()
    monkeypatch.setattr(renderer, "current_setups", lambda task, space: frozenset({"f32", "b16"}))
    base = {"task": "push", "action_space": "jv"}
    rows = pd.DataFrame(
        [
            base | {"seed": 0, "precision": "fp32", "setup": "f32", "sr_sim": 0.90},
            base | {"seed": 0, "precision": "bf16", "setup": "b16", "sr_sim": 0.50},
            base | {"seed": 0, "precision": "bf16", "setup": "b16", "sr_sim": 0.95},  # the newest run counts
            base | {"seed": 1, "precision": "bf16", "setup": "b16", "sr_sim": 0.80},  # one precision only
            base | {"seed": 2, "precision": "fp32", "setup": "old", "sr_sim": 0.10},  # another setup
            base | {"seed": 2, "precision": "bf16", "setup": "b16", "sr_sim": 0.70},
        ]
    )
    table = renderer.precision_table(rows)
    assert table.startswith("push, 1 in both precisions: bf16 - fp32 a median +5.0 points (+5.0 to +5.0).")
    (line,) = [line for line in table.splitlines() if line.startswith("| push")]
    assert [cell.strip() for cell in line.strip("|").split("|")] == ["push", "jv", "0", "90", "95", "5"]
    monkeypatch.setattr(renderer, "current_setups", lambda task, space: frozenset())
    assert renderer.precision_table(rows).startswith("No seed")


def test_the_learning_bench_samples_the_load_while_a_run_goes_on():

    sys.path.insert(0, str(ROOT / "bench"))
    from learning import LoadSampler

    with LoadSampler(interval=0.01) as load:
        deadline = time.monotonic() + 0.2
        while time.monotonic() < deadline:  # busy, so the samples are of a loaded CPU
            pass
    assert len(load.samples) >= 5 and not load._thread.is_alive()
    assert load.mean == round(sum(load.samples) / len(load.samples), 2) and load.mean >= 0
