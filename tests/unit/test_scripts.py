"""scripts/: the README's learning table is what render_benchmarks.py makes of docs/bench/learning.jsonl; reward_terms.py."""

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
    assert render.replace_between(readme, "learning-table", table) == readme, (
        "README's learning table is stale: run python scripts/render_benchmarks.py"
    )


def test_a_run_whose_overrides_the_defaults_adopted_counts_as_a_default_run():
    import pandas as pd

    render = _renderer()
    current = render.current_setup("reach", "jv")
    rows = pd.DataFrame(
        {
            "task": ["reach"] * 3,
            "action_space": ["jv"] * 3,
            "overrides": [[], ["task.ppo.lr=1e-3"], ["x=1"]],
            "setup": ["0123456789ab", "0123456789ab", current],
        }
    )
    # no overrides: a default run of its day; other overrides: an experiment; adopted since: a default run
    assert list(render.at_defaults(rows)) == [True, False, True]


def test_replace_between_keeps_what_is_outside_the_markers():
    render = _renderer()
    text = "a\n<!-- t:begin -->\nold\n<!-- t:end -->\nb"
    assert render.replace_between(text, "t", "new") == "a\n<!-- t:begin -->\nnew\n<!-- t:end -->\nb"


def test_reward_terms_averages_each_term_per_window_of_frames():
    import pandas as pd

    spec = importlib.util.spec_from_file_location("reward_terms", ROOT / "scripts" / "reward_terms.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    log = pd.DataFrame(
        {
            "frames": [100, 200, 300, 400],
            "er_mean": [1.0, 3.0, 5.0, 7.0],
            "success": [0, 0, 1, 1],
            "object_lost": [0, 1, 1, 3],
            "reward_push": [0.1, 0.3, 0.5, 0.7],
            "loss_critic": [9, 9, 9, 9],
        }
    )
    table = module.windows(log, 200)
    assert table["frames_to"].tolist() == [200, 400]
    assert table["er_mean"].tolist() == [2.0, 6.0] and table["reward_push"].round(6).tolist() == [0.2, 0.6]
    assert table["object_lost"].tolist() == [1, 2]  # train.csv's totals become the episodes lost per window
    assert "loss_critic" not in table
