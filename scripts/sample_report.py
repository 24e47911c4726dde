"""Build the report of a sample of the study into docs/ (the README shows it).

python bench/sweep.py --root outputs/sample     # reach x 13 spaces x seed 0 (and a push run)
python scripts/sample_report.py outputs/sample                       # -> docs/sample
python scripts/sample_report.py outputs/sample_safety sample_safety  # -> docs/sample_safety
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from pipeline.report import write_report

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    sample = Path(sys.argv[1] if len(sys.argv) > 1 else "outputs/sample")
    out = ROOT / "docs" / (sys.argv[2] if len(sys.argv) > 2 else "sample")
    if not (sample / "runs").is_dir():
        sys.exit(f"error: {sample}/runs is not a folder of runs (paths.root of the sample's runs)")
    if out.exists():
        shutil.rmtree(out)
    result = write_report([sample / "runs"], out)
    print(f"{result['n_runs']} runs -> {out}")


if __name__ == "__main__":
    main()
