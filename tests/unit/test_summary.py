"""The summary table at the end of a run and a multirun (pipeline.summary), from metrics alone."""

from __future__ import annotations

from pipeline.report.tables import load_paper_table
from pipeline.summary import METRICS, Result, label, mlflow_hint, run_table, sweep_table

PAPER = load_paper_table()
METRICS_JSON = {
    "sr_sim": 1.0,
    "sr_real": 0.5185,
    "acc_real_cm": 1.512,
    "ecv_sim": 0.09,
    "nte_sim": 0.0123,
    "nte_real": 0.0456,
    "ote_rad": 0.031,
}


def _row(lines: list[str], name: str) -> str:
    return next(line for line in lines if line.strip().startswith(name))


def test_the_metrics_are_the_papers_columns_and_nte():
    assert [label(c) for c in METRICS] == [
        "SR (sim) [%]",
        "SR (real) [%]",
        "ACC (real) [cm]",
        "ECV (sim) [%]",
        "NTE (sim)",
        "NTE (real)",
        "OTE [rad]",
    ]


def test_run_table_puts_ours_beside_the_papers():
    lines = run_table(Result("reach/jv/seed0", "reach", "jv", METRICS_JSON), PAPER)
    assert lines[0].startswith("reach/jv/seed0")
    assert _row(lines, "SR (sim)").split()[-4:] == ["100", "100", "±", "0"]
    assert _row(lines, "SR (real)").split()[-4:] == ["52", "100", "±", "0"]
    assert _row(lines, "ACC (real)").split()[-4:] == ["1.51", "1.17", "±", "0.11"]
    assert _row(lines, "ECV (sim)").split()[-4:] == ["9", "0", "±", "0"]
    assert _row(lines, "NTE (sim)").split()[-2:] == ["0.012", "–"]  # not in the paper's table
    assert _row(lines, "OTE [rad]").split()[-4:] == ["0.03", "0.03", "±", "0.00"]


def test_run_table_without_metrics_or_paper_numbers():
    lines = run_table(Result("push/jt/seed1", "push", "jt", None), PAPER)
    assert _row(lines, "SR (sim)").split()[-4:] == ["–", "40", "±", "49"]
    assert _row(lines, "SR (real)").split()[-2:] == ["–", "–"]  # the paper never ran JT on push on the robot
    assert _row(lines, "OTE [rad]").split()[-2:] == ["–", "–"]  # and reports OTE for reach only
    assert "metrics stage has not run" in lines[-1]
    space = run_table(Result("reach/jv2/seed0", "reach", "jv2", METRICS_JSON), PAPER)  # a 14th space
    assert _row(space, "SR (sim)").split()[-2:] == ["100", "–"]


def test_sweep_table_has_every_run_and_why_the_failed_ones_failed():
    results = [
        Result("reach/jv/seed0", "reach", "jv", METRICS_JSON),
        Result("reach/cv/seed0", "reach", "cv", None, "error: trajectory file /x/cv.parquet does not exist"),
        Result("action_space=jp seed=0", error="config error: train.frames=0 must be >= 1"),
    ]
    lines = sweep_table(results, PAPER)
    assert lines[0].startswith("3 runs, 2 failed")
    assert _row(lines, "run").split()[:3] == ["run", "status", "SR"]
    jv = _row(lines, "reach/jv/seed0").split()
    assert jv[:4] == ["reach/jv/seed0", "ok", "100", "(100)"] and "52" in jv and "(1.17)" in jv
    assert _row(lines, "reach/cv/seed0").split()[:4] == ["reach/cv/seed0", "FAILED", "–", "(100)"]
    failed = lines[lines.index("failed:") + 1 :]
    assert failed == [
        "  reach/cv/seed0: error: trajectory file /x/cv.parquet does not exist",
        "  action_space=jp seed=0: config error: train.frames=0 must be >= 1",
    ]


def test_mlflow_hint_names_the_store_in_use():
    assert (
        mlflow_hint(True, "sqlite:///mlflow.db", "action-space-study", ".venv/bin/mlflow")
        == "MLflow: .venv/bin/mlflow ui --backend-store-uri sqlite:///mlflow.db   (experiment action-space-study)"
    )
    assert mlflow_hint(True, "http://127.0.0.1:5000", "e") == "MLflow: open http://127.0.0.1:5000 (experiment e)"
    assert mlflow_hint(False, "sqlite:///mlflow.db", "e") == "MLflow: off (tracking=none)"
