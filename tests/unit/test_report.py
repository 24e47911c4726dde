"""Unit tests for pipeline.report on synthetic run folders with known numbers.

The main fixture builds a whole study whose 3 best seeds per (task, space) have the paper's mean
and std exactly (values mean - std, mean, mean + std) and whose 2 other seeds hold wild values, so
the table must reproduce the paper's Table `tab:sim2real` cell for cell, and only if the best-3
selection, the units and the std are right.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from pipeline.control.action_spaces import ACTION_SPACE_NAMES as SPACE_ORDER
from pipeline.report import claims, collect, tables, write_report
from pipeline.report.collect import METRIC_KEYS, IncompleteRunWarning

TEX = Path(__file__).resolve().parents[3] / "shared" / "reference" / "action-space-study.tex"
TEX_COLUMNS = [("reach", k) for k in ("sr_sim", "sr_real", "acc_cm", "ecv", "ote_rad")] + [
    ("push", k) for k in ("sr_sim", "sr_real", "acc_cm", "ecv")
]
ER_OFFSETS = (3.0, 0.5, 2.0, 0.0, 1.0)  # per seed: seeds 0, 2, 4 are the best three
BEST_SEEDS = (0, 2, 4)
WILD = {"sr_sim": 0.0, "sr_real": 0.0, "acc_real_cm": 50.0, "ecv_sim": 1.0, "ote_rad": 5.0}


# --- building run folders ------------------------------------------------------------------------


def curve_for(level: float, tau: float, n: int = 20, step: float = 2e4) -> pd.DataFrame:
    frames = step * np.arange(1, n + 1)
    er = level * (1 - np.exp(-frames / tau))
    return pd.DataFrame(
        {
            "iteration": np.arange(n),
            "frames": frames,
            "er_mean": er,
            "er_std": 0.1,
            "success": 0.5,
            "seconds": np.arange(n) * 1.0,
        }
    )


def write_run(
    root: Path,
    task: str,
    space: str,
    seed: int,
    metrics: dict,
    curve: pd.DataFrame | None = None,
    velocity_fraction: float | None = None,
) -> Path:
    run = root / task / space / f"seed{seed}"
    run.mkdir(parents=True)
    full = {k: None for k in METRIC_KEYS} | {"ecv_breakdown_sim": None, "ecv_breakdown_real": None}
    full |= {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in metrics.items()}
    (run / "metrics.json").write_text(json.dumps(full))
    config = {"task": {"name": task}, "action_space": {"name": space}, "seed": seed}
    if velocity_fraction is not None:
        config["action_space"]["velocity_fraction"] = velocity_fraction
    (run / "config.yaml").write_text(yaml.safe_dump(config))
    # Every run trains; a test about missing files deletes them.
    (curve if curve is not None else curve_for(1.0, 1e5)).to_csv(run / "train.csv", index=False)
    return run


def er_level(task: str, space: str) -> float:
    """Push: Cartesian spaces learn to a higher reward; velocity spaces above position ones."""
    info = collect.describe_space(space)
    return (
        10.0
        + (2.0 if task == "push" and info["domain"] == "cartesian" else 0.0)
        + (1.0 if info["order"] == "velocity" else 0.0)
    )


def build_paper_study(root: Path) -> None:
    paper = tables.load_paper_table()
    rank = {s: i for i, s in enumerate(BEST_SEEDS)}
    for _, ref in paper.iterrows():
        task, space = ref["task"], ref["action_space"]
        tau = 5e4 if (task, space) == ("reach", "jt") else 1e5
        for seed, offset in enumerate(ER_OFFSETS):
            level = er_level(task, space) + offset
            if seed in rank:
                sign = (-1.0, 0.0, 1.0)[rank[seed]]
                metrics = {
                    c.metric: (ref[f"{c.key}_mean"] + sign * ref[f"{c.key}_std"]) / c.scale for c in tables.COLUMNS
                }
                metrics |= {"nte_sim": 0.1, "nte_real": 0.1}
            else:
                metrics = dict(WILD)
            if math.isnan(ref["sr_real_mean"]):  # JT push never ran on the real robot
                metrics |= {"sr_real": None, "acc_real_cm": None}
            metrics["er_final"] = level
            write_run(root, task, space, seed, metrics, curve_for(level, tau))


def build_sweep(root: Path) -> None:
    """OIΔJV keeps its real SR across velocity limits, MIΔJV does not, and tracks worse."""
    for fraction, mi_sr in [(0.25, 0.3), (0.5, 0.6), (1.0, 0.9)]:
        sweep_root = root / f"vf{fraction}"
        for seed in range(3):
            for space, sr, nte in [("oi_delta_jv", 0.9, 0.05), ("mi_delta_jv", mi_sr, 0.2 * fraction + 0.1)]:
                write_run(
                    sweep_root,
                    "push",
                    space,
                    seed,
                    {"sr_real": sr + 0.01 * seed, "nte_real": nte, "er_final": 1.0 + seed},
                    curve_for(1.0 + seed, 1e5),
                    velocity_fraction=fraction,
                )


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    base = tmp_path_factory.mktemp("study")
    build_paper_study(base / "runs")
    build_sweep(base / "sweep")
    out = base / "report"
    result = write_report([base / "runs"], out, robustness_roots=sorted((base / "sweep").iterdir()))
    return {"out": out, "result": result, "table": pd.read_csv(out / "table.csv")}


def tex_table() -> tuple[dict, dict]:
    """Every (task, label, column) cell of the paper's table: value (mean, std) and bold flag."""
    # The paper's source lies in the project's shared/ folder, beside the repo (CI has it too).
    assert TEX.is_file(), f"{TEX} not found: the transcription is checked against the paper's source"
    body = TEX.read_text().split(r"\label{tab:sim2real}")[1].split(r"\bottomrule")[0].split(r"\midrule", 1)[1]
    values, bold = {}, {}
    for line in body.splitlines():
        if "&" not in line:
            continue
        cells = [c.strip() for c in line.rstrip("\\ ").split("&")]
        label = cells[0].replace(r"$\Delta$", "Δ")
        numbers = [c for c in cells[1:] if c]
        for i, (task, key) in enumerate(TEX_COLUMNS):
            mean, std = numbers[2 * i], numbers[2 * i + 1]
            parse = lambda c: math.nan if r"\text{-}" in c else float(c.replace(r"\bfseries", ""))  # noqa: E731
            values[(task, label, key)] = (parse(mean), parse(std))
            bold[(task, label, key)] = r"\bfseries" in mean
    return values, bold


# --- the paper's reference numbers ---------------------------------------------------------------


def test_paper_reference_is_complete():
    paper = tables.load_paper_table()
    assert len(paper) == 26
    assert set(zip(paper["task"], paper["action_space"])) == {(t, s) for t in ("reach", "push") for s in SPACE_ORDER}
    stats = [c for c in paper.columns if c.endswith(("_mean", "_std"))]
    reach, push = paper[paper["task"] == "reach"], paper[paper["task"] == "push"]
    assert reach[stats].notna().all().all()
    assert (
        push[[c for c in stats if not c.startswith("ote")]]
        .drop(push.index[push["action_space"] == "jt"])
        .notna()
        .all()
        .all()
    )
    jt_push = push[push["action_space"] == "jt"].iloc[0]
    assert math.isnan(jt_push["sr_real_mean"]) and math.isnan(jt_push["acc_cm_std"])
    assert (jt_push["sr_sim_mean"], jt_push["sr_sim_std"], jt_push["ecv_mean"]) == (40, 49, 89)


def test_paper_reference_matches_the_tex():
    values, _ = tex_table()
    paper = tables.load_paper_table().set_index(["task", "label"])
    assert len(values) == 13 * len(TEX_COLUMNS)
    for (task, label, key), (mean, std) in values.items():
        row = paper.loc[(task, label)]
        assert row[f"{key}_mean"] == pytest.approx(mean, nan_ok=True), (task, label, key)
        assert row[f"{key}_std"] == pytest.approx(std, nan_ok=True), (task, label, key)
    # A few by eye, in case the parser and the transcription share a mistake.
    assert tuple(paper.loc[("reach", "JV"), ["acc_cm_mean", "acc_cm_std"]]) == (1.17, 0.11)
    assert tuple(paper.loc[("push", "MIΔJV"), ["sr_real_mean", "sr_real_std"]]) == (96, 4)
    assert tuple(paper.loc[("reach", "OIΔCV"), ["ote_rad_mean", "ote_rad_std"]]) == (0.40, 0.01)
    assert tuple(paper.loc[("reach", "MIΔJV"), ["ecv_mean", "ecv_std"]]) == (37, 37)


# --- collecting runs -----------------------------------------------------------------------------


def test_best_three_by_er_final_are_evaluated(tmp_path):
    er = [1.0, 5.0, 3.0, 4.0, 2.0]  # best three: seeds 1, 3, 2
    for seed, value in enumerate(er):
        # Every seed has real numbers: the selection must not lean on which runs have them.
        write_run(tmp_path, "reach", "jv", seed, {"er_final": value, "sr_real": 0.1 * seed, "sr_sim": 1.0})
    runs = collect.collect(tmp_path).runs
    assert set(runs.loc[runs["evaluated"], "seed"]) == {1, 2, 3}
    cell = tables.build_table(runs, tables.load_paper_table()).set_index(["task", "action_space", "column"])
    sr_real = cell.loc[("reach", "jv", "sr_real")]
    assert sr_real["mean"] == pytest.approx(20.0)  # 10, 20, 30 percent
    assert sr_real["std"] == pytest.approx(10.0)  # sample std (ddof=1)
    assert sr_real["n"] == 3 and sr_real["n_runs"] == 5


def test_runs_without_er_final_are_never_selected(tmp_path):
    write_run(tmp_path, "push", "cv", 0, {"er_final": None, "sr_real": 1.0})
    write_run(tmp_path, "push", "cv", 1, {"er_final": 2.0, "sr_real": 0.5})
    runs = collect.collect(tmp_path).runs
    assert runs.set_index("seed")["evaluated"].to_dict() == {0: False, 1: True}


def test_incomplete_folders_are_skipped_with_a_warning(tmp_path):
    write_run(tmp_path, "reach", "jv", 0, {"er_final": 1.0, "sr_sim": 0.9}, curve_for(1.0, 1e5))
    broken = write_run(tmp_path, "reach", "jv", 1, {"er_final": 2.0})
    (broken / "metrics.json").write_text("{not json")
    no_metrics = write_run(tmp_path, "reach", "jv", 2, {}, curve_for(2.0, 1e5))
    (no_metrics / "metrics.json").unlink()
    odd = write_run(tmp_path, "reach", "jv", 3, {"er_final": "lots", "sr_sim": 0.5})
    (odd / "config.yaml").write_text(yaml.safe_dump({"task": {"name": "push"}, "action_space": {"name": "jv"}}))
    (tmp_path / "reach" / "jv" / "seed4").mkdir()  # an empty folder
    with pytest.warns(IncompleteRunWarning):
        found = collect.collect([tmp_path, tmp_path / "absent"])
    assert sorted(found.runs["seed"]) == [0, 3]
    assert math.isnan(found.runs.set_index("seed").loc[3, "er_final"])
    assert sorted(found.curves["seed"].unique()) == [0, 1, 2, 3]  # curves count without metrics
    text = "\n".join(found.problems)
    for expected in (
        "seed1/metrics.json: unreadable",
        "seed2/metrics.json: missing",
        "non-numeric er_final",
        "config says task='push'",
        "seed4/metrics.json: missing",
        "absent: runs root does not exist",
    ):
        assert expected in text


def test_curve_summaries():
    curve = pd.DataFrame({"frames": [0.0, 10.0, 20.0], "er_mean": [0.0, 10.0, 10.0]})
    summary = collect.summarise_curve(curve)
    assert summary["er_auc"] == pytest.approx(7.5)  # trapezoid: (5 + 10) * 10 / 20
    assert summary["er_max"] == 10.0 and summary["frames_total"] == 20.0
    assert summary["frames_to_converge"] == 10.0


# --- the table -----------------------------------------------------------------------------------


def test_table_reproduces_the_paper_cell_for_cell(study):
    table = study["table"]
    known = table.dropna(subset=["paper_mean"])
    assert len(known) == 13 * len(TEX_COLUMNS) - 2  # JT push has no real SR or ACC
    for _, row in known.iterrows():
        d = tables._decimals(row["column"])
        assert round(row["mean"], d) == pytest.approx(row["paper_mean"]), (row["task"], row["label"], row["column"])
        assert round(row["std"], d) == pytest.approx(row["paper_std"]), (row["task"], row["label"], row["column"])
        assert row["n"] == 3 and row["n_runs"] == 5
    jt_push = table[(table["task"] == "push") & (table["action_space"] == "jt") & (table["column"] == "sr_real")].iloc[
        0
    ]
    assert jt_push["n"] == 0 and math.isnan(jt_push["mean"])
    assert set(table[table["task"] == "push"]["column"]) == {"sr_sim", "sr_real", "acc_cm", "ecv"}


def test_bold_marks_the_best_of_each_column_as_in_the_paper(study):
    _, bold = tex_table()
    table = study["table"].set_index(["task", "label", "column"])
    for key, is_bold in bold.items():
        assert bool(table.loc[key, "best"]) == is_bold, key
        assert bool(table.loc[key, "paper_best"]) == is_bold, key


def test_bolding_picks_max_for_sr_and_min_for_the_rest(tmp_path):
    write_run(tmp_path, "push", "jv", 0, {"er_final": 1.0, "sr_real": 0.9, "acc_real_cm": 2.0, "ecv_sim": 0.5})
    write_run(tmp_path, "push", "cv", 0, {"er_final": 1.0, "sr_real": 0.7, "acc_real_cm": 1.0, "ecv_sim": 0.5})
    table = tables.build_table(collect.collect(tmp_path).runs, tables.load_paper_table())
    best = table[table["best"]].groupby("column")["action_space"].apply(set).to_dict()
    assert best == {"sr_real": {"jv"}, "acc_cm": {"cv"}, "ecv": {"jv", "cv"}}  # a tie bolds both
    markdown = tables.to_markdown(table)
    assert "**90**" in markdown and "**1.00**" in markdown and "**70**" not in markdown
    assert r"$\mathbf{90}$" in tables.to_latex(table)


def test_report_files(study):
    out, result = study["out"], study["result"]
    for name in ("table.md", "table.tex", "table.csv", "claims.md", "runs.csv"):
        assert (out / name).stat().st_size > 0
    tex = (out / "table.tex").read_text()
    assert all(s in tex for s in (r"\toprule", r"\midrule", r"\bottomrule", r"OI$\Delta$JP"))
    markdown = (out / "table.md").read_text()
    assert "## Reaching" in markdown and "## Pushing" in markdown
    assert "| JV | 3/5 | **100 ± 0** | **100 ± 0** |" in markdown
    assert result["n_runs"] == 130 and result["n_robustness_runs"] == 18


def test_figures_are_nonempty_pngs(study):
    names = {p.name for p in study["result"]["figures"]}
    assert names == {
        "er_curves_reach.png",
        "er_curves_push.png",
        "er_aggregates_reach.png",
        "er_aggregates_push.png",
        "nte_sim_vs_sr_real.png",
        "nte_real_vs_sr_real.png",
        "robustness_velocity_limit.png",
    }
    for path in study["result"]["figures"]:
        data = Path(path).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


# --- the claims ----------------------------------------------------------------------------------


def test_claims_on_the_paper_like_study_match_the_paper_and_the_synthetic_design(study):
    ours, on_paper = study["result"]["claims"], study["result"]["paper_claims"]
    assert set(ours) == {c.id for c in claims.CLAIMS}
    assert claims.ERROR not in ours.values() and claims.ERROR not in on_paper.values()
    # Same means and stds as the paper: every rule decidable on the paper's table agrees.
    for claim_id, status in on_paper.items():
        if status != claims.INSUFFICIENT:
            assert ours[claim_id] == status, claim_id
    # Learning curves and the sweep were built for these outcomes.
    for claim_id in (
        "push_cartesian_sample_efficient",
        "velocity_more_sample_efficient",
        "jt_fastest_reach",
        "oi_delta_jv_more_robust",
        "oi_delta_jv_lower_nte_in_sweep",
    ):
        assert ours[claim_id] == claims.SUPPORTED, claim_id
    assert ours["low_nte_transfers_better"] == claims.NOT_SUPPORTED  # NTE is flat at 0.1
    text = (study["out"] / "claims.md").read_text()
    assert "Rule:" in text and "kendall tau-b" in text


def test_claims_on_the_papers_own_table():
    verdicts = claims.evaluate_claims(claims.paper_as_runs(tables.load_paper_table())).set_index("id")["status"]
    # Worked out by hand from tab:sim2real.
    assert verdicts["jp_loses_sr"] == claims.SUPPORTED  # JP keeps 6/100 and 4/87
    assert verdicts["jt_highest_ote"] == claims.SUPPORTED  # 0.52 rad, next 0.45
    assert verdicts["mi_lower_ote_than_oi"] == claims.SUPPORTED  # 3 of 4 families (not CP: 0.28 vs 0.27)
    assert verdicts["jv_lowest_ecv"] == claims.NOT_SUPPORTED  # reach: CV family 11% < JV family 16.7%
    assert verdicts["sim_sr_does_not_predict_real"] == claims.SUPPORTED
    assert verdicts["jp_high_reach_low_push"] == claims.INSUFFICIENT  # needs learning curves


def runs_frame(rows: list[dict]) -> pd.DataFrame:
    """A bare runs table, as a claim function gets it: every run evaluated unless said."""
    return pd.DataFrame([{"seed": 0} | r for r in rows])


def test_jv_lowest_ecv_follows_the_data():
    rows = [
        {"task": "reach", "action_space": s, "ecv_sim": e}
        for s, e in [("jv", 0.1), ("oi_delta_jv", 0.2), ("jp", 0.9), ("cv", 0.3)]
    ]
    assert claims.jv_lowest_ecv(runs_frame(rows)).status == claims.SUPPORTED
    rows[-1]["ecv_sim"] = 0.05
    verdict = claims.jv_lowest_ecv(runs_frame(rows))
    assert verdict.status == claims.NOT_SUPPORTED
    assert verdict.numbers["reach: family JV"] == pytest.approx(0.15)
    assert claims.jv_lowest_ecv(runs_frame(rows[:2])).status == claims.INSUFFICIENT  # only one family


def test_jp_loses_sr_follows_the_data():
    rows = [
        {"task": t, "action_space": s, "sr_sim": 1.0, "sr_real": r}
        for t in ("reach", "push")
        for s, r in [("jp", 0.1), ("jv", 0.9), ("cp", 0.5)]
    ]
    assert claims.jp_loses_sr(runs_frame(rows)).status == claims.SUPPORTED
    rows[3]["sr_real"] = 0.6  # push JP keeps 60%
    verdict = claims.jp_loses_sr(runs_frame(rows))
    assert verdict.status == claims.NOT_SUPPORTED and "reach, push" in verdict.note


def test_single_space_extremes_follow_the_data():
    rows = [{"task": "reach", "action_space": s, "ote_rad": v} for s, v in [("jt", 0.5), ("jv", 0.03), ("cv", 0.3)]]
    assert claims.jt_highest_ote(runs_frame(rows)).status == claims.SUPPORTED
    rows[2]["ote_rad"] = 0.6
    verdict = claims.jt_highest_ote(runs_frame(rows))
    assert verdict.status == claims.NOT_SUPPORTED and verdict.numbers["reach: CV"] == 0.6
    assert claims.jt_highest_ote(runs_frame(rows[1:])).status == claims.INSUFFICIENT  # no JT


def test_sim_sr_ordering_claim_follows_the_data():
    spaces = ["jp", "jv", "cp", "cv", "jt"]
    same = [
        {"task": "reach", "action_space": s, "sr_sim": 0.5 + 0.1 * i, "sr_real": 0.1 * i} for i, s in enumerate(spaces)
    ]
    assert claims.sim_sr_does_not_predict_real(runs_frame(same)).status == claims.NOT_SUPPORTED
    reversed_ = [r | {"sr_real": 0.5 - r["sr_real"]} for r in same]
    assert claims.sim_sr_does_not_predict_real(runs_frame(reversed_)).status == claims.SUPPORTED
    assert claims.sim_sr_does_not_predict_real(runs_frame(same[:3])).status == claims.INSUFFICIENT


def test_majority_claims_count_families():
    def ote(values):
        return runs_frame([{"task": "reach", "action_space": s, "ote_rad": v} for s, v in values.items()])

    mostly = {
        "oi_delta_jp": 0.4,
        "mi_delta_jp": 0.1,
        "oi_delta_jv": 0.2,
        "mi_delta_jv": 0.1,
        "oi_delta_cp": 0.2,
        "mi_delta_cp": 0.3,
    }
    verdict = claims.mi_lower_ote_than_oi(ote(mostly))
    assert verdict.status == claims.SUPPORTED and verdict.note.startswith("holds in 2 of 3")
    mostly["mi_delta_jv"] = 0.5
    assert claims.mi_lower_ote_than_oi(ote(mostly)).status == claims.NOT_SUPPORTED
    assert claims.mi_lower_ote_than_oi(ote({"jv": 0.1})).status == claims.INSUFFICIENT


def test_cartesian_sample_efficiency_follows_the_curves():
    rows = [
        {"task": "push", "action_space": s, "er_auc": a, "er_max": m}
        for s, a, m in [("jp", 1.0, 2.0), ("jv", 2.0, 3.0), ("cp", 3.0, 4.0), ("cv", 4.0, 5.0)]
    ]
    assert claims.push_cartesian_sample_efficient(runs_frame(rows)).status == claims.SUPPORTED
    rows[2]["er_max"] = 0.0  # Cartesian learns faster but peaks lower
    assert claims.push_cartesian_sample_efficient(runs_frame(rows)).status == claims.NOT_SUPPORTED
    reach_only = [r | {"task": "reach"} for r in rows]
    assert claims.push_cartesian_sample_efficient(runs_frame(reach_only)).status == claims.INSUFFICIENT


def test_velocity_robustness_follows_the_sweep():
    rows = [
        {"task": "push", "action_space": s, "velocity_fraction": f, "sr_real": sr}
        for f, mi in [(0.5, 0.9), (1.0, 0.2)]
        for s, sr in [("oi_delta_jv", 0.8), ("mi_delta_jv", mi)]
    ]
    assert claims.oi_delta_jv_more_robust(runs_frame(rows)).status == claims.SUPPORTED
    steady_mi = [r | {"sr_real": 0.5} if r["action_space"] == "mi_delta_jv" else r for r in rows]
    assert claims.oi_delta_jv_more_robust(runs_frame(steady_mi)).status == claims.NOT_SUPPORTED
    assert claims.oi_delta_jv_more_robust(runs_frame(rows[:2])).status == claims.INSUFFICIENT  # one fraction


# --- partial data --------------------------------------------------------------------------------


def test_a_single_run_still_makes_a_report(tmp_path, monkeypatch):
    write_run(
        tmp_path / "runs",
        "reach",
        "jv",
        0,
        {
            "er_final": 5.0,
            "sr_sim": 1.0,
            "sr_real": 0.9,
            "acc_real_cm": 1.2,
            "ecv_sim": 0.0,
            "ote_rad": 0.03,
            "nte_sim": 0.1,
        },
        curve_for(5.0, 1e5),
    )
    monkeypatch.chdir(tmp_path)
    result = write_report(tmp_path / "runs", tmp_path / "out")
    assert result["n_runs"] == 1
    assert pd.read_csv(tmp_path / "out" / "runs.csv")["path"].tolist() == ["runs/reach/jv/seed0"]  # relative
    assert set(result["claims"].values()) <= {claims.INSUFFICIENT, claims.SUPPORTED, claims.NOT_SUPPORTED}
    assert result["claims"]["jv_lowest_ecv"] == claims.INSUFFICIENT
    assert result["claims"]["oi_delta_jv_more_robust"] == claims.INSUFFICIENT
    markdown = (tmp_path / "out" / "table.md").read_text()
    assert "| JV | 1/1 | **100** |" in markdown  # one policy: no std
    assert "task `push`: no runs" in markdown and "reach/jp: no runs" in markdown
    assert "## Pushing" not in markdown
    names = {Path(p).name for p in result["figures"]}
    assert {"er_curves_reach.png", "nte_sim_vs_sr_real.png"} <= names
    assert "robustness_velocity_limit.png: not drawn, no data for it" in result["missing"]


def test_no_runs_at_all(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.warns(IncompleteRunWarning):
        result = write_report([tmp_path / "nothing"], tmp_path / "out")
    assert result["n_runs"] == 0 and result["figures"] == []
    # A root inside the working directory is named relative to it: no machine's path in a committed report.
    assert "Runs read: 0 (0 evaluated policies) from nothing;" in (tmp_path / "out" / "claims.md").read_text()
    assert set(result["claims"].values()) == {claims.INSUFFICIENT}
    assert "No runs were found" in (tmp_path / "out" / "table.md").read_text()


# --- several twin draws and the gap budget -------------------------------------------------------


def _with_draws(run: Path, draws: dict) -> None:
    """Add `real_draws` (seed -> sr_real) to a run's metrics.json, sr_real their mean."""
    metrics = json.loads((run / "metrics.json").read_text())
    metrics["real_draws"] = {seed: {"sr_real": sr} for seed, sr in draws.items()}
    metrics["sr_real"] = float(np.mean(list(draws.values())))
    (run / "metrics.json").write_text(json.dumps(metrics))


def test_real_columns_show_seeds_and_draws(tmp_path):
    for seed, draws in enumerate([{"1": 0.2, "2": 0.4}, {"1": 0.6, "2": 0.8}]):
        _with_draws(write_run(tmp_path, "reach", "jv", seed, {"er_final": 1.0, "sr_sim": 1.0}), draws)
    found = collect.collect(tmp_path)
    assert len(found.draws) == 4 and set(found.draws["twin_seed"]) == {"1", "2"}
    cell = tables.build_table(found.runs, tables.load_paper_table(), draws=found.draws).set_index(
        ["task", "action_space", "column"]
    )
    sr_real = cell.loc[("reach", "jv", "sr_real")]
    assert sr_real["mean"] == pytest.approx(50.0)  # the mean over seeds of their means over draws
    assert sr_real["std"] == pytest.approx(np.std([20, 40, 60, 80], ddof=1))  # over every (seed, draw) pair
    assert sr_real["n"] == 2 and sr_real["n_values"] == 4
    without = tables.build_table(found.runs, tables.load_paper_table()).set_index(["task", "action_space", "column"])
    assert without.loc[("reach", "jv", "sr_real"), "std"] == pytest.approx(np.std([30, 70], ddof=1))  # seeds only


def _gap_json(run: Path, budget: dict, selected: bool = True) -> None:
    factors = {
        name: {"label": name.replace("_", " "), "sr_removed": removed, "sr_alone": alone}
        for name, (removed, alone) in budget.items()
    }
    (run / "gap.json").write_text(
        json.dumps(
            {"selected": selected, "factors": factors, "sr_twin_gap": 0.3, "sr_ideal_gap": 0.0}
            if selected
            else {"selected": False}
        )
    )


def test_gap_budget_table_and_figure(tmp_path):
    budget = {"low_pass": (0.1, 0.0), "rate_limit": (0.3, 0.2), "delay": (0.0, 0.0)}
    for seed in range(2):
        _gap_json(write_run(tmp_path / "runs", "reach", "jv", seed, {"er_final": 1.0 + seed}), budget)
    _gap_json(write_run(tmp_path / "runs", "reach", "mi_delta_jp", 0, {"er_final": 1.0}), {"low_pass": (0.5, 0.4)})
    _gap_json(write_run(tmp_path / "runs", "reach", "cp", 0, {"er_final": 1.0}), {}, selected=False)
    result = write_report(tmp_path / "runs", tmp_path / "out")
    gap = pd.read_csv(tmp_path / "out" / "gap.csv")
    jv = gap[gap["action_space"] == "jv"].set_index("factor")
    assert list(jv.index) == list(budget) and set(jv["n"]) == {2}
    assert jv.loc["rate_limit", "removed"] == pytest.approx(30.0) and jv.loc["rate_limit", "alone"] == pytest.approx(
        20.0
    )
    assert set(gap["action_space"]) == {"jv", "mi_delta_jp"}  # cp's seed was not chosen for the robot
    markdown = (tmp_path / "out" / "gap.md").read_text()
    assert "| JV | 2 | +0 | +30 | +10 / +0 | +30 / +20 | +0 / +0 |" in markdown
    assert "| MIΔJP | 1 | +0 | +30 | +50 / +40 | – | – |" in markdown
    assert "gap_budget_reach.png" in {Path(p).name for p in result["figures"]}
