"""eval.video=true: evaluation episodes rendered offscreen (software EGL) to mp4 in the run folder's
videos/ and logged to MLflow. Run from the command line with MUJOCO_GL unset, as a user would."""

from __future__ import annotations

import os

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
