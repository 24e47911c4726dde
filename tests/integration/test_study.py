"""`+sweep=paper` end to end at a tiny scale: the multirun trains and evaluates in simulation, then
its finishing phase sends the best 3 of 5 seeds to the real robot, computes every run's metrics and
writes the report."""

from __future__ import annotations

import json

import pytest
from pipeline_runs import TINY, cli, output

pytestmark = pytest.mark.integration


def test_paper_sweep_selects_best_three_and_reports(tmp_path):
    result = cli(
        [
            "-m",
            "+sweep=paper",
            "hydra.sweeper.params.task=reach",
            "hydra.sweeper.params.action_space=jv",
            "tracking=none",
            f"paths.root={tmp_path / 'out'}",
            *TINY,
        ],
        cwd=tmp_path,
        timeout=600,
    )
    assert result.returncode == 0, output(result)
    runs = tmp_path / "out" / "runs" / "reach" / "jv"
    metrics = {seed: json.loads((runs / f"seed{seed}" / "metrics.json").read_text()) for seed in range(5)}
    selection = json.loads((runs / "seed0" / "selection.json").read_text())
    best = set(selection["best_seeds"])
    # The best 3 by final training reward, and only they, have real-robot metrics.
    rewards = {seed: m["er_final"] for seed, m in metrics.items()}
    assert best == set(sorted(rewards, key=lambda s: (-rewards[s], s))[:3])
    assert {seed for seed, m in metrics.items() if m["sr_real"] is not None} == best
    assert all(m["sr_sim"] is not None for m in metrics.values())
    report = tmp_path / "out" / "report"
    assert (report / "table.md").is_file() and (report / "claims.md").is_file()
    assert "3/5" in (report / "table.md").read_text()  # evaluated/trained policies of reach jv
