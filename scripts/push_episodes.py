"""How a push run's evaluation episodes end, from its eval_sim.parquet: each episode in one outcome,
and for each outcome how far the box started and ended from its goal, whether the hand held at the box
at the end and where (behind the box, pushing toward the goal, or beside or in front of it; above its top
face or below it), how far the hand was tilted from pointing straight down, when the box stopped moving,
and where it missed: short of its goal along the line it started on, or beside that line. Look at these
before changing the recipe.

    python scripts/push_episodes.py outputs/runs/push/jv/seed0
    python scripts/push_episodes.py outputs/runs/push/*/seed0 --label "10 epochs"
    python scripts/push_episodes.py outputs/runs/push/jv/seed0 --by-distance
    python scripts/push_episodes.py outputs/runs/push/jv/seed0 --frames stalls.png --outcome "closer, not in"

--by-distance groups the episodes by how far the box started from its goal (DISTANCE_BINS) instead of
by outcome: episodes, success share, and the median distance the box moved and ended from its goal.
--frames draws the first --count episodes of --outcome as one PNG: a row per episode, a frame at each of
FRAME_STEPS of it, close up at the box and seen across the line from its start to its goal, with the
hand's and fingers' collision boxes drawn (the visual meshes hide where they touch the box).

Outcomes, in this order (the first that applies): success; never reached (the hand never came within
task.rewards.exact_epsilon of the box, where r_exact pays); box still (it moved less than 3 cm);
closer, not in (it ended nearer its goal, not within task.success_epsilon); moved away. "At the box" is
within that radius of the point r_dist and r_exact aim at (task.rewards.push_approach_offset behind the
box, rewards.approach_point).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from pipeline.envs.rewards import approach_point

OUTCOMES = ("success", "never reached", "box still", "closer, not in", "moved away")
STILL = 0.03  # m: a box that moved less than this in its episode was not pushed
DISTANCE_BINS = (0.0, 0.15, 0.2, 0.25, 0.3, 0.4, 1.0)  # m, box start to goal (goals are >= 0.1 m away)
TAIL = 50  # steps: "at the end" is the mean over an episode's last TAIL steps
STALLED = 0.9  # an episode's box stalled at the step by which it made this share of its progress to the goal
FRAME_STEPS = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)  # --frames: where in an episode each frame is, as a share of its steps
CLOSE_UP = (0.35, -5.0)  # --frames: the camera's distance (m) from the box and its elevation (degrees)


def hand_tilt(evaluation: pd.DataFrame) -> np.ndarray:
    """Per row of an eval_sim table (columns q_0..q_6): the angle in degrees between the tool's approach
    axis (the tcp site's z, straight down at q_def) and straight down, by forward kinematics."""
    from pipeline.control.rotations import tilt
    from pipeline.robot.kinematics import PandaKinematics
    from pipeline.robot.model import load_scene

    q = evaluation[[f"q_{j}" for j in range(7)]].to_numpy()
    return np.degrees(tilt(PandaKinematics(load_scene("push", 1.0 / 120))(q).rotation))


def episodes(
    evaluation: pd.DataFrame,
    reach_radius: float,
    object_high_x: float,
    approach_offset: float = 0.0,
    box_half_size: float = 0.03,
) -> pd.DataFrame:
    """One row per episode of an eval_sim table (columns episode, step, success, ee_*, obj_*, goal_*, dq_*,
    and hand_tilt if it has one, from hand_tilt()): its outcome (OUTCOMES), distances in m, and
    `stalled_step`, the step by which the box had made STALLED of its progress toward the goal (NaN where
    it made none). The hand is at the box within reach_radius of the point approach_offset behind it
    (r_exact's radius and point)."""
    rows = []
    for episode, steps in evaluation.sort_values(["episode", "step"]).groupby("episode", sort=True):
        obj = steps[["obj_x", "obj_y", "obj_z"]].to_numpy()
        goal3 = steps[["goal_x", "goal_y", "goal_z"]].to_numpy()
        goal = goal3[0, :2]
        ee = steps[["ee_x", "ee_y", "ee_z"]].to_numpy()
        dq = steps[[c for c in steps.columns if c.startswith("dq_")]].to_numpy()
        tilt = steps["hand_tilt"].to_numpy() if "hand_tilt" in steps else np.full(len(steps), np.nan)
        to_goal = np.linalg.norm(obj[:, :2] - goal, axis=1)
        hand_box = np.linalg.norm(ee - approach_point(obj, goal3, approach_offset), axis=1)
        height = ee[-TAIL:, 2] - obj[-TAIL:, 2] - box_half_size  # the tool centre point over the box's top face
        hand_to_box, box_to_goal = obj[-TAIL:, :2] - ee[-TAIL:, :2], goal - obj[-TAIL:, :2]
        behind = np.sum(hand_to_box * box_to_goal, axis=1) / np.maximum(
            np.linalg.norm(hand_to_box, axis=1) * np.linalg.norm(box_to_goal, axis=1), 1e-12
        )
        progress = to_goal[0] - to_goal
        line = (goal - obj[0, :2]) / max(float(np.linalg.norm(goal - obj[0, :2])), 1e-12)  # start to goal, unit
        miss = obj[-1, :2] - goal
        success, moved = bool(steps["success"].iloc[-1]), float(np.linalg.norm(obj[-1, :2] - obj[0, :2]))
        if success:
            outcome = "success"
        elif hand_box.min() >= reach_radius:
            outcome = "never reached"
        elif moved < STILL:
            outcome = "box still"
        elif to_goal[-1] < to_goal[0]:
            outcome = "closer, not in"
        else:
            outcome = "moved away"
        rows.append(
            {
                "episode": int(episode),
                "outcome": outcome,
                "start_to_goal": float(to_goal[0]),
                "end_to_goal": float(to_goal[-1]),
                "moved": moved,
                # where the box ended against the line from its start to its goal: along it (< 0 short of the
                # goal, > 0 beyond it) and beside it (unsigned)
                "end_along": float(miss @ line),
                "end_beside": float(abs(miss[0] * line[1] - miss[1] * line[0])),
                "starts_beyond": bool(obj[0, 0] > object_high_x),  # farther from the robot than training starts boxes
                "goal_toward_robot": bool(goal[0] < obj[0, 0]),
                "hand_at_box_end": float((hand_box[-TAIL:] < reach_radius).mean()),
                "hand_box_end": float(hand_box[-TAIL:].mean()),
                "joint_speed_end": float(np.abs(dq[-TAIL:]).mean()),
                "hand_behind_end": float(np.median(behind)),  # cosine of hand-to-box against box-to-goal: 1 behind
                "hand_above_top_end": float((height > 0).mean()),
                "hand_height_end": float(np.median(height)),
                "hand_tilt_end": float(np.median(tilt[-TAIL:])),  # degrees from pointing straight down
                "stalled_step": float(np.argmax(progress >= STALLED * progress[-1])) if progress[-1] > 0 else np.nan,
            }
        )
    return pd.DataFrame(rows)


def outcomes(table: pd.DataFrame) -> pd.DataFrame:
    """Per outcome (OUTCOMES' order, those that occur): episodes, their share, and medians of the rest."""
    groups = table.groupby("outcome")
    summary = pd.DataFrame(
        {
            "episodes": groups.size(),
            "share": groups.size() / len(table),
            "starts_beyond": groups["starts_beyond"].sum(),
            "goal_toward_robot": groups["goal_toward_robot"].sum(),
            "start_to_goal": groups["start_to_goal"].median(),
            "end_to_goal": groups["end_to_goal"].median(),
            "end_along": groups["end_along"].median(),
            "end_beside": groups["end_beside"].median(),
            "hand_at_box_end": groups["hand_at_box_end"].median(),
            "joint_speed_end": groups["joint_speed_end"].median(),
            "hand_behind_end": groups["hand_behind_end"].median(),
            "hand_above_top_end": groups["hand_above_top_end"].median(),
            "hand_height_end": groups["hand_height_end"].median(),
            "hand_tilt_end": groups["hand_tilt_end"].median(),
            "stalled_step": groups["stalled_step"].median(),
        }
    )
    return summary.reindex([o for o in OUTCOMES if o in summary.index])


def by_distance(table: pd.DataFrame) -> pd.DataFrame:
    """Per DISTANCE_BINS bin of start_to_goal (those that occur, "low-high" in m): episodes, success share,
    and the medians of moved and end_to_goal."""
    bins = pd.cut(table["start_to_goal"], DISTANCE_BINS, right=False)
    groups = table.groupby(bins, observed=True)
    summary = pd.DataFrame(
        {
            "episodes": groups.size(),
            "success": groups["outcome"].apply(lambda o: float((o == "success").mean())),
            "moved": groups["moved"].median(),
            "end_to_goal": groups["end_to_goal"].median(),
        }
    )
    summary.index = [f"{b.left:g}-{b.right:g}" for b in summary.index]
    return summary


def frame_grid(evaluation: pd.DataFrame, episode_ids, width: int = 320, height: int = 240) -> np.ndarray:
    """One image (rows x FRAME_STEPS frames, RGB) of the given episodes of an eval_sim table, each frame
    looking at the box across the line from its start to its goal, from the side away from the robot."""
    from pipeline.video import render_rows

    rows = []
    for episode in episode_ids:
        steps = evaluation[evaluation["episode"] == episode].sort_values("step")
        first = steps.iloc[0]
        line = np.degrees(np.arctan2(first["goal_y"] - first["obj_y"], first["goal_x"] - first["obj_x"]))
        azimuth = min(line + 90.0, line - 90.0, key=lambda a: np.cos(np.radians(a)))  # the camera beyond the box
        picked = steps.iloc[[round(share * (len(steps) - 1)) for share in FRAME_STEPS]]
        frames = render_rows(
            "push",
            picked,
            width,
            height,
            camera=lambda row: ((row["obj_x"], row["obj_y"], 0.05), CLOSE_UP[0], azimuth, CLOSE_UP[1]),
            collision_geoms=True,
        )
        rows.append(np.concatenate(list(frames), axis=1))
    return np.concatenate(rows, axis=0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dirs", type=Path, nargs="+", help="push run folders with eval_sim.parquet and config.yaml")
    parser.add_argument("--label", default="", help="a name for the runs, copied into every line")
    parser.add_argument("--by-distance", action="store_true", help="group by the box's start-to-goal distance")
    parser.add_argument("--frames", type=Path, help="draw --count episodes of --outcome into this PNG (one run)")
    parser.add_argument("--outcome", default="closer, not in", help=f"--frames' episodes: one of {', '.join(OUTCOMES)}")
    parser.add_argument("--count", type=int, default=3, help="--frames: how many episodes (the first of the outcome)")
    args = parser.parse_args()
    if args.frames is not None:
        if len(args.run_dirs) != 1:
            parser.error(f"--frames draws one run's episodes; got {len(args.run_dirs)} run folders")
        if args.outcome not in OUTCOMES:
            parser.error(f"--outcome {args.outcome!r} is unknown; valid: {', '.join(OUTCOMES)}")
        if args.count < 1:
            parser.error(f"--count {args.count} must be at least 1")
    for run in args.run_dirs:
        for name in ("eval_sim.parquet", "config.yaml"):
            if not (run / name).is_file():
                parser.error(f"{run / name} does not exist; give a push run folder that has run eval_sim")
    for run in args.run_dirs:
        task = OmegaConf.load(run / "config.yaml").task
        if task.name != "push":
            parser.error(f"{run} is a {task.name} run; this script reads push runs")
        evaluation = pd.read_parquet(run / "eval_sim.parquet")
        evaluation["hand_tilt"] = hand_tilt(evaluation)
        table = episodes(
            evaluation,
            task.rewards.exact_epsilon,
            task.object_high[0],
            task.rewards.get("push_approach_offset", 0.0),
            task.object_half_size,
        )
        if args.frames is not None:
            chosen = table.loc[table["outcome"] == args.outcome, "episode"].head(args.count).tolist()
            if not chosen:
                parser.error(f"{run} has no {args.outcome!r} episode; it has {sorted(set(table['outcome']))}")
            import imageio.v2 as imageio

            imageio.imwrite(args.frames, frame_grid(evaluation, chosen))
            print(
                json.dumps({"run": str(run), "frames": str(args.frames), "outcome": args.outcome, "episodes": chosen})
            )
            continue
        if args.by_distance:
            for distance, row in by_distance(table).iterrows():
                values = {k: round(float(v), 4) for k, v in row.items()} | {"episodes": int(row["episodes"])}
                print(json.dumps({"run": str(run), "label": args.label, "start_to_goal": distance} | values))
            continue
        for outcome, row in outcomes(table).iterrows():
            values = {k: None if pd.isna(v) else round(float(v), 4) for k, v in row.items()}
            values |= {k: int(row[k]) for k in ("episodes", "starts_beyond", "goal_toward_robot")}
            print(json.dumps({"run": str(run), "label": args.label, "outcome": outcome} | values))


if __name__ == "__main__":
    main()
