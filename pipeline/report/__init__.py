"""The study report: the paper's table, figures and claims, from run folders.

    from pipeline.report import write_report
    write_report(["outputs/runs"], "outputs/report", robustness_roots=["outputs/robustness"])

writes `table.md`, `table.tex`, `table.csv`, `claims.md`, `runs.csv`, `gap.md`, `gap.csv` (the gap
budget per twin factor) and `figures/*.png` into the output folder. Modules: `collect` (run folders -> tables), `tables`, `figures`,
`claims`. Partial studies work: whatever is missing is listed in the outputs, never fatal.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from pipeline.report import claims, collect, figures, tables

__all__ = ["write_report", "claims", "collect", "figures", "tables"]


def _shown(root: Path) -> str:
    """A root as the report names it: relative to the working directory where it lies inside it, so a
    committed report does not carry the path of the machine that made it."""
    resolved = root.resolve()
    return str(resolved.relative_to(Path.cwd())) if resolved.is_relative_to(Path.cwd()) else str(root)


def write_report(runs_roots, out_dir, robustness_roots: Iterable = ()) -> dict:
    """Build the whole report from `runs_roots` (and the velocity-limit sweep in `robustness_roots`).

    Returns the paths written, each claim's verdict, and the problems and gaps met on the way.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    study = collect.collect(runs_roots)
    robustness_roots = [robustness_roots] if isinstance(robustness_roots, (str, Path)) else list(robustness_roots)
    # The sweep varies the velocity limit, so each (space, limit) pair is its own group of seeds.
    sweep = (
        collect.collect(robustness_roots, by=("task", "action_space", "velocity_fraction"))
        if robustness_roots
        else None
    )

    paper = tables.load_paper_table()
    table = tables.build_table(study.runs, paper, draws=study.draws)
    missing = tables.missing_pieces(table, study.runs)
    paths = tables.write_tables(table, out_dir, missing + study.problems)
    gap = tables.gap_table(study.gap, study.runs)
    paths |= tables.write_gap(gap, out_dir)

    figure_paths, figure_notes = figures.write_figures(
        study.runs, study.curves, sweep.runs if sweep else None, out_dir, gap=gap
    )

    ours = claims.evaluate_claims(study.runs, sweep.runs if sweep else None)
    on_paper = claims.evaluate_claims(claims.paper_as_runs(paper))
    problems = study.problems + (sweep.problems if sweep else [])
    header = [
        f"Runs read: {len(study.runs)} ({int(study.runs['evaluated'].sum())} evaluated policies) "
        f"from {', '.join(map(_shown, collect.as_roots(runs_roots))) or 'no roots'}; "
        f"velocity-limit sweep runs: {len(sweep.runs) if sweep else 0}.",
        "The last column applies the same rules to the paper's Table `tab:sim2real` "
        "(rules that need learning curves or NTE have no data there).",
        *([""] + ["Problems while reading:", ""] + [f"- {p}" for p in problems] if problems else []),
        *([""] + ["Not in the table:", ""] + [f"- {m}" for m in missing] if missing else []),
    ]
    paths["claims_md"] = claims.write_claims(ours, on_paper, out_dir, header)
    paths["runs_csv"] = out_dir / "runs.csv"
    study.runs.assign(path=[_shown(Path(run)) for run in study.runs["path"]]).to_csv(paths["runs_csv"], index=False)
    return {
        **paths,
        "figures": figure_paths,
        "claims": dict(zip(ours["id"], ours["status"])),
        "paper_claims": dict(zip(on_paper["id"], on_paper["status"])),
        "n_runs": len(study.runs),
        "n_robustness_runs": len(sweep.runs) if sweep else 0,
        "problems": problems,
        "missing": missing + figure_notes,
    }
