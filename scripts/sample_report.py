"""Build the report of a sample of the study into docs/sample/ (the README shows it).

python bench/sweep.py --root outputs/sample     # reach x 13 spaces x seed 0 (and a push run)
python scripts/sample_report.py outputs/sample
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from pipeline.report import write_report

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    sample = Path(sys.argv[1] if len(sys.argv) > 1 else "outputs/sample")
    out = ROOT / "docs" / "sample"
    if out.exists():
        shutil.rmtree(out)
    result = write_report([sample / "runs"], out)
    print(f"{result['n_runs']} runs -> {out}")


if __name__ == "__main__":
    main()
