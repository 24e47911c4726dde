"""eval.video=true: evaluation episodes rendered offscreen (software EGL) to mp4 in the run folder's
videos/ and logged to MLflow. Run from the command line with MUJOCO_GL unset, as a user would."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest
from mlflow.tracking import MlflowClient
from pipeline_runs import TINY, cli, output

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.integration


def _without_gl() -> dict[str, str]:
    """This environment with MUJOCO_GL unset, as a user's shell has it (the code picks its GL backend)."""
    return {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}


def test_video_written_and_logged(tmp_path):
    root, uri = tmp_path / "out", f"sqlite:///{tmp_path / 'mlflow.db'}"
    result = cli(
        [
            "stages=[train,eval_sim]",
            "eval.video=true",
            "eval.video_episodes=1",
            "eval.video_fps=30",
            f"tracking.uri={uri}",
            f"paths.root={root}",
            *TINY,
        ],
        cwd=tmp_path,
        env=_without_gl(),
    )
    assert result.returncode == 0, output(result)

    videos = root / "runs" / "reach" / "jv" / "seed0" / "videos"
    files = sorted(videos.glob("*.mp4"))
    assert [f.name for f in files] == ["sim_episode0.mp4"], output(result)  # one episode, as asked
    assert files[0].stat().st_size > 1000
    frames = np.stack(imageio.mimread(files[0]))
    assert len(frames) == 10  # 20 policy steps at 60 Hz, rendered at 30 fps
    assert frames.std() > 1.0 and not np.array_equal(frames[0], frames[-1])  # a scene, and the robot moves

    client = MlflowClient(uri)
    experiment = client.get_experiment_by_name("action-space-study")
    (run,) = client.search_runs([experiment.experiment_id])
    logged = {a.path: a.file_size for a in client.list_artifacts(run.info.run_id, "videos")}
    assert logged == {"videos/sim_episode0.mp4": files[0].stat().st_size}


RENDER_A_TURNED_BOX = """
import numpy as np, pandas as pd
from pipeline.trajectories import OBJECT_QUAT
from pipeline.video import render_episode
row = {"episode": 0, "step": 0, "obj_x": 0.5, "obj_y": 0.0, "obj_z": 0.03, "goal_x": 0.6, "goal_y": 0.0, "goal_z": 0.03}
row |= {f"q_{j}": q for j, q in enumerate([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])}
frames = {}
for name, quat in (("upright", None), ("turned", [np.cos(np.pi / 8), 0.0, 0.0, np.sin(np.pi / 8)])):
    episode = dict(row) | ({} if quat is None else dict(zip(OBJECT_QUAT, quat)))
    frames[name] = render_episode("push", pd.DataFrame([episode]), fps=60, policy_hz=60)
print(int(np.abs(frames["upright"].astype(int) - frames["turned"]).sum(axis=-1).astype(bool).sum()))
"""


def test_a_push_video_draws_the_box_turned_as_recorded():
    """The box's recorded orientation (obj_qw..obj_qz) is drawn: a box turned 45 degrees about the vertical
    renders differently from one without those columns (drawn upright and unturned)."""
    result = subprocess.run(
        [sys.executable, "-c", RENDER_A_TURNED_BOX], capture_output=True, text=True, env=_without_gl()
    )
    assert result.returncode == 0, result.stderr
    assert int(result.stdout.strip().splitlines()[-1]) > 50  # pixels that differ, where the box's corners are


def test_push_episodes_draws_an_outcomes_episodes_as_one_png(tmp_path):
    """scripts/push_episodes.py --frames: a row of FRAME_STEPS close-up frames per episode of the outcome,
    and a one-line error naming the outcomes a run has when it has none of the one asked for."""
    import pandas as pd
    from omegaconf import OmegaConf

    from pipeline.compose import compose_config

    steps = 30
    box = np.linspace(0.5, 0.45, steps)  # pushed 5 cm toward its goal, 10 cm short of it: "closer, not in"
    rows = {"episode": 0, "step": np.arange(steps), "success": False, "obj_x": box, "obj_y": 0.0, "obj_z": 0.03}
    rows |= {"goal_x": 0.35, "goal_y": 0.0, "goal_z": 0.03, "ee_x": box + 0.05, "ee_y": 0.0, "ee_z": 0.07}
    rows |= {f"q_{j}": q for j, q in enumerate([0.0, 0.3, 0.0, -2.2, 0.0, 2.5, 0.8])} | {
        f"dq_{j}": 0.0 for j in range(7)
    }
    run = tmp_path / "run"
    run.mkdir()
    pd.DataFrame(rows).to_parquet(run / "eval_sim.parquet")
    OmegaConf.save(compose_config(["task=push"]), run / "config.yaml")
    script = [sys.executable, str(ROOT / "scripts" / "push_episodes.py"), str(run), "--frames", str(tmp_path / "f.png")]
    env = _without_gl()
    result = subprocess.run(script, capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stderr
    image = imageio.imread(tmp_path / "f.png")
    assert image.shape == (240, 6 * 320, 3) and image.std() > 1.0
    assert not np.array_equal(image[:, :320], image[:, -320:])  # the box moved between the first and last frame
    missing = subprocess.run([*script, "--outcome", "success"], capture_output=True, text=True, env=env)
    assert missing.returncode == 2
    assert "has no 'success' episode; it has ['closer, not in']" in missing.stderr.strip().splitlines()[-1]
