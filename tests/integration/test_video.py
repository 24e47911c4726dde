"""eval.video=true: evaluation episodes rendered offscreen (software EGL) to mp4 in the run folder's
videos/ and logged to MLflow. Run from the command line with MUJOCO_GL unset, as a user would."""

from __future__ import annotations

import os
import subprocess
import sys

import imageio.v2 as imageio
import numpy as np
import pytest
from mlflow.tracking import MlflowClient
from pipeline_runs import TINY, cli, output

pytestmark = pytest.mark.integration


def test_video_written_and_logged(tmp_path):
    root, uri = tmp_path / "out", f"sqlite:///{tmp_path / 'mlflow.db'}"
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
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
        env=env,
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
from pipeline.video import render_episode
row = {"episode": 0, "step": 0, "obj_x": 0.5, "obj_y": 0.0, "obj_z": 0.03, "goal_x": 0.6, "goal_y": 0.0, "goal_z": 0.03}
row |= {f"q_{j}": q for j, q in enumerate([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])}
frames = {}
for name, quat in (("upright", None), ("turned", [np.cos(np.pi / 8), 0.0, 0.0, np.sin(np.pi / 8)])):
    episode = dict(row) | ({} if quat is None else dict(zip(("obj_qw", "obj_qx", "obj_qy", "obj_qz"), quat)))
    frames[name] = render_episode("push", pd.DataFrame([episode]), fps=60, policy_hz=60)
print(int(np.abs(frames["upright"].astype(int) - frames["turned"]).sum(axis=-1).astype(bool).sum()))
"""


def test_a_push_video_draws_the_box_turned_as_recorded():
    """The box's recorded orientation (obj_qw..obj_qz) is drawn: a box turned 45 degrees about the vertical
    renders differently from one without those columns (drawn upright and unturned)."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    result = subprocess.run([sys.executable, "-c", RENDER_A_TURNED_BOX], capture_output=True, text=True, env=env)
    assert result.returncode == 0, result.stderr
    assert int(result.stdout.strip().splitlines()[-1]) > 50  # pixels that differ, where the box's corners are
