"""The README's learning table is what scripts/render_benchmarks.py makes of docs/bench/learning.jsonl."""
from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _renderer():
    spec = importlib.util.spec_from_file_location("render_benchmarks", ROOT / "scripts" / "render_benchmarks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_readme_learning_table_is_the_rendered_one():
    render = _renderer()
    table = render.readme_learning_table(render.load("learning"))
    readme = (ROOT / "README.md").read_text()
    assert render.replace_between(readme, "learning-table", table) == readme, \
        "README's learning table is stale: run python scripts/render_benchmarks.py"


def test_replace_between_keeps_what_is_outside_the_markers():
    render = _renderer()
    text = "a\n<!-- t:begin -->\nold\n<!-- t:end -->\nb"
    assert render.replace_between(text, "t", "new") == "a\n<!-- t:begin -->\nnew\n<!-- t:end -->\nb"
