"""Build the report of a sample of the study into docs/ (the README shows it).

python bench/sweep.py --root outputs/sample     # reach x 13 spaces x seed 0 (and a push run)
python scripts/sample_report.py outputs/sample                       # -> docs/sample
python scripts/sample_report.py outputs/sample_safety sample_safety  # -> docs/sample_safety
python scripts/sample_report.py docs/sample outputs/more -- sample  # the kept sample plus new runs

The report keeps what it read of each run (metrics.json, config.yaml, gap.json and train.csv's curve
columns; no checkpoints or episode tables) in docs/NAME/runs, so a later session on a fresh machine
adds runs to it by naming docs/NAME as a root: a run of the same task, space and seed replaces the kept
one (the last root wins). Where the README has a block <!-- sample-table:NAME:begin --> ... <!-- sample-table:NAME:end --> for the
report's folder docs/NAME, its tables are written there too, so the README's numbers are the report's.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

import pandas as pd

from pipeline.report import write_report
from pipeline.report.collect import CURVE_COLUMNS, find_run_dirs
from pipeline.report.tables import replace_between

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"


def readme_tables(table_md: str) -> str:
    """The markdown tables of a report's table.md (reach, then push), one blank line apart."""
    tables, current = [], []
    for line in table_md.splitlines() + [""]:
        if line.startswith("|"):
            current.append(line)
        elif current:
            tables.append("\n".join(current))
            current = []
    return "\n\n".join(tables)


KEPT = ("metrics.json", "config.yaml", "gap.json")  # what the report reads of a run, besides train.csv


def keep_inputs(runs_root: Path, kept: Path) -> list[Path]:
    """Copy what the report reads of each evaluated run under runs_root (one with metrics.json) into
    kept/<task>/<space>/seed<k> (train.csv cut to its curve columns), replacing a run kept there
    before; returns the runs left out, those still training or not yet evaluated."""
    unfinished = []
    for run in find_run_dirs(runs_root):
        if not (run / "metrics.json").is_file():
            unfinished.append(run)
            continue
        dest = kept / run.relative_to(runs_root)
        if dest.exists():
            shutil.rmtree(dest)
        dest.mkdir(parents=True)
        for name in KEPT:
            if (run / name).is_file():
                shutil.copy2(run / name, dest / name)
        if (run / "train.csv").is_file():
            curve = pd.read_csv(run / "train.csv")
            curve[[c for c in CURVE_COLUMNS if c in curve.columns]].to_csv(dest / "train.csv", index=False)
    return unfinished


def marker(name: str) -> str:
    return f"sample-table:{name}"


def main() -> None:
    args = sys.argv[1:]
    if "--" in args:
        split = args.index("--")
        if split == 0 or split != len(args) - 2:
            sys.exit(f"error: {' '.join(args)}: give ROOT [ROOT ...] -- NAME (NAME: the report's folder under docs/)")
        roots, name = [Path(a) for a in args[:split]], args[split + 1]
    else:
        roots = [Path(args[0] if args else "outputs/sample")]
        name = args[1] if len(args) > 1 else "sample"
    for sample in roots:
        if not (sample / "runs").is_dir():
            sys.exit(f"error: {sample}/runs is not a folder of runs (paths.root of the sample's runs)")
    out = ROOT / "docs" / name
    with tempfile.TemporaryDirectory() as tmp:
        staged = Path(tmp) / "runs"
        staged.mkdir()
        for sample in roots:
            for run in keep_inputs(sample / "runs", staged):
                print(f"left out {run}: no metrics.json (training, or its evaluation stages not run)")
        if out.exists():
            shutil.rmtree(out)
        out.mkdir(parents=True)
        shutil.copytree(staged, out / "runs")
    result = write_report([out / "runs"], out)
    print(f"{result['n_runs']} runs -> {out} (their inputs kept in {out / 'runs'})")
    readme = README.read_text()
    if f"<!-- {marker(name)}:begin -->" in readme:
        README.write_text(replace_between(readme, marker(name), readme_tables((out / "table.md").read_text())))
        print(f"tables -> README.md ({marker(name)})")


if __name__ == "__main__":
    main()
