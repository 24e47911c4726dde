"""Build the report of a sample of the study into docs/ (the README shows it).

python bench/sweep.py --root outputs/sample     # reach x 13 spaces x seed 0 (and a push run)
python scripts/sample_report.py outputs/sample                       # -> docs/sample
python scripts/sample_report.py outputs/sample_safety sample_safety  # -> docs/sample_safety
python scripts/sample_report.py outputs/sample outputs/more -- sample  # several roots, one report

Where the README has a block <!-- sample-table:NAME:begin --> ... <!-- sample-table:NAME:end --> for the
report's folder docs/NAME, its tables are written there too, so the README's numbers are the report's.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from pipeline.report import write_report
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


def marker(name: str) -> str:
    return f"sample-table:{name}"


def main() -> None:
    args = sys.argv[1:]
    if "--" in args:
        roots, name = [Path(a) for a in args[: args.index("--")]], args[args.index("--") + 1]
    else:
        roots = [Path(args[0] if args else "outputs/sample")]
        name = args[1] if len(args) > 1 else "sample"
    for sample in roots:
        if not (sample / "runs").is_dir():
            sys.exit(f"error: {sample}/runs is not a folder of runs (paths.root of the sample's runs)")
    out = ROOT / "docs" / name
    if out.exists():
        shutil.rmtree(out)
    result = write_report([sample / "runs" for sample in roots], out)
    print(f"{result['n_runs']} runs -> {out}")
    readme = README.read_text()
    if f"<!-- {marker(name)}:begin -->" in readme:
        README.write_text(replace_between(readme, marker(name), readme_tables((out / "table.md").read_text())))
        print(f"tables -> README.md ({marker(name)})")


if __name__ == "__main__":
    main()
