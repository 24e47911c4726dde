"""The docs hold: every file a docstring, comment or doc names exists, and the generated docs are current."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SOURCES = [
    ROOT / p
    for p in subprocess.run(
        ["git", "ls-files", "*.py", "*.yaml", "*.md", ".ci/run"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
]
# A repository path as the docs write it: a top-level folder, then a file with an extension.
PATH = re.compile(
    r"(?<![\w/.-])((?:pipeline|conf|docs|bench|scripts|tests)/[\w./-]*\.(?:py|yaml|md|jsonl|csv|json|xml))"
)


def _named_paths(path: Path) -> set[str]:
    text = path.read_text(errors="replace")
    return {m.group(1) for m in PATH.finditer(text) if "*" not in m.group(1) and "<" not in m.group(1)}


@pytest.mark.parametrize("source", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_named_file_exists(source):
    # A relative link in a doc is relative to its folder.
    missing = sorted(p for p in _named_paths(source) if not (ROOT / p).exists() and not (source.parent / p).exists())
    assert not missing, f"{source.relative_to(ROOT)} names files the repository does not hold: {missing}"


def test_the_trajectory_doc_is_current():
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import trajectory_doc
    finally:
        sys.path.pop(0)
    assert (ROOT / "docs" / "trajectories.md").read_text() == trajectory_doc.render(), (
        "docs/trajectories.md is stale: python scripts/trajectory_doc.py"
    )


@pytest.mark.parametrize(
    ("sample", "section"), [("sample", "Reaching"), ("sample", "Pushing"), ("sample_safety", "Reaching")]
)
def test_the_readmes_sample_tables_are_their_reports(sample, section):
    """The README shows the sample's tables as scripts/sample_report.py wrote them (docs/<sample>/)."""
    report = (ROOT / "docs" / sample / "table.md").read_text()
    start = report.index("| Action space", report.index(f"## {section}"))
    end = report.find("\n\n", start)
    table = report[start : end if end >= 0 else None].rstrip("\n")
    assert table in (ROOT / "README.md").read_text(), (
        f"README's {section} table of docs/{sample}/ differs from its table.md"
    )
