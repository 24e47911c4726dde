"""Videos of evaluation episodes (eval.video=true): the recorded trajectory rendered offscreen.

The recorded joint positions (and the object's pose) are replayed kinematically into the scene and rendered
with MuJoCo's offscreen renderer (MUJOCO_GL=egl, or osmesa, both software GL here), then written as
mp4 and logged to MLflow.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.robot.limits import N_JOINTS
from pipeline.trajectories import OBJECT_QUAT

#: The fixed view of evaluation videos: (lookat, distance, azimuth, elevation), MuJoCo's free camera.
OVERVIEW = ((0.45, 0.0, 0.25), 1.6, 150.0, -25.0)


def render_episode(
    task: str, episode: pd.DataFrame, fps: int, policy_hz: float, width: int = 480, height: int = 360
) -> np.ndarray:
    """Frames (T, H, W, 3) of one episode of a trajectory table, at fps from the policy's rate."""
    every = max(1, round(policy_hz / fps))
    return render_rows(task, episode.sort_values("step").iloc[::every], width, height)


def render_rows(
    task: str,
    rows: pd.DataFrame,
    width: int = 480,
    height: int = 360,
    camera: Callable[[pd.Series], tuple] | None = None,
    collision_geoms: bool = False,
) -> np.ndarray:
    """One frame (H, W, 3) per row of a trajectory table, stacked. camera(row) gives each frame's view as
    OVERVIEW does (default: OVERVIEW); collision_geoms also draws the geoms that collide (the hand's and
    fingers' boxes), which the visual meshes hide."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco

    from pipeline.robot.model import load_scene

    model = load_scene(task, 1.0 / 120)
    data = mujoco.MjData(model)
    goal_body = model.body("goal").mocapid[0]
    camera = camera or (lambda _: OVERVIEW)
    view = mujoco.MjvCamera()
    options = mujoco.MjvOption()
    if collision_geoms:
        options.geomgroup[:] = 1
    frames = []
    with mujoco.Renderer(model, height, width) as renderer:
        for _, row in rows.iterrows():
            data.qpos[:N_JOINTS] = [row[f"q_{j}"] for j in range(N_JOINTS)]
            if "obj_x" in row:
                data.qpos[N_JOINTS : N_JOINTS + 3] = [row["obj_x"], row["obj_y"], row["obj_z"]]
            if OBJECT_QUAT[0] in row:
                data.qpos[N_JOINTS + 3 : N_JOINTS + 7] = [row[column] for column in OBJECT_QUAT]
            data.mocap_pos[goal_body] = [row["goal_x"], row["goal_y"], row["goal_z"]]
            mujoco.mj_forward(model, data)
            lookat, view.distance, view.azimuth, view.elevation = camera(row)
            view.lookat[:] = lookat
            renderer.update_scene(data, view, options)
            frames.append(renderer.render().copy())
    return np.stack(frames)


def write_video(frames: np.ndarray, path: Path, fps: int) -> Path:
    import imageio.v2 as imageio

    with imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=8) as writer:
        for frame in frames:
            writer.append_data(frame)
    return path


def maybe_record_video(cfg, table: pd.DataFrame, run_dir: Path, label: str, tracker) -> list[Path]:
    if not cfg.eval.video:
        return []
    folder = Path(run_dir) / "videos"
    folder.mkdir(exist_ok=True)
    paths = []
    for episode_id in sorted(table["episode"].unique())[: cfg.eval.video_episodes]:
        frames = render_episode(
            cfg.task.name, table[table["episode"] == episode_id], cfg.eval.video_fps, cfg.sim.policy_hz
        )
        paths.append(write_video(frames, folder / f"{label}_episode{int(episode_id)}.mp4", cfg.eval.video_fps))
    for path in paths:
        tracker.log_artifacts(path, "videos")
    return paths
