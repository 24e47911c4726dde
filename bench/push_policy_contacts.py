"""Where a trained push policy touches the box: its deterministic policy (as eval_sim runs it) for one
fresh episode in each of --n worlds of the training simulation, each policy step's contact between the
robot and the box classified by the contact normal: "top" (within 45 degrees of vertical: the hand
presses on the box's top face and drags it by friction) or "side" (it pushes a side face), and by the
robot geom that touches. Prints one JSON line per run and phase of the episode (steps, a range):

    {"run", "phase", "steps", "contact", "top", "side", "geoms", "box_travel_top", "box_travel_side",
     "box_travel_none", "box_to_goal"}

contact: the share of world-steps with a robot-box contact; top, side: shares of those contacts;
geoms: contacts per robot geom; box_travel_*: the share of the box's horizontal travel in the phase made
during top, side and no contact (contacts are sampled at the policy rate, after each step's two physics
substeps, so a box that slides on or is touched between samples counts as "none"); box_to_goal: the
median box-to-goal distance at the phase's end (m). With --per-world, one line per world instead
(by_world): its outcome, the box's friction on the table and its mass as randomised, when the box
stalled, the contacts before and after, and whether the hand stayed over the box.

    python bench/push_policy_contacts.py outputs/runs/push/cp/seed0
    python bench/push_policy_contacts.py outputs/runs/push/cp/seed0 --per-world   # one line per world
    python bench/push_policy_contacts.py outputs/runs/push/*/seed0 --n 16 --seed 1
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import mujoco
import numpy as np
from omegaconf import OmegaConf

from pipeline.config import validate
from pipeline.envs.factory import make_sim_env
from pipeline.evaluation import load_policy
from pipeline.robot.limits import N_JOINTS

PHASES = ((0, 50), (50, 100), (100, 150), (150, 300))  # policy steps (push's episodes have 300)
BOX_XY = slice(N_JOINTS, N_JOINTS + 2)  # the box's x, y in qpos
TOP = np.cos(np.radians(45))  # |normal_z| above this: the top (or bottom) face


def contact_kind(normal: np.ndarray) -> str:
    """ "top" where a contact's normal (its frame's first row, a unit vector) is within 45 degrees of
    vertical, else "side"."""
    return "top" if abs(float(normal[2])) > TOP else "side"


def robot_box_contact(model: mujoco.MjModel, data: mujoco.MjData, box: int, robot: set[int]) -> tuple[str, str] | None:
    """(kind, robot geom name) of the deepest contact between the box geom and a robot geom, or None."""
    deepest = None
    for contact in data.contact[: data.ncon]:
        pair = {int(contact.geom1), int(contact.geom2)}
        if box in pair and pair & robot and (deepest is None or contact.dist < deepest.dist):
            deepest = contact
    if deepest is None:
        return None
    other = ({int(deepest.geom1), int(deepest.geom2)} - {box}).pop()
    return contact_kind(deepest.frame[:3]), mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, other)


def replay(run: Path, n: int, seed: int) -> dict[str, np.ndarray]:
    """The run's deterministic policy for one fresh episode in each of n worlds: per policy step and
    world (arrays of shape (steps, n)) the contact kind ("top", "side", "none"), the robot geom that
    touches ("" for none), the box's horizontal travel in the step (m), its distance to the goal (m)
    and the tool centre point's horizontal distance to the box's centre (m); per world (n,) the
    friction coefficient of the box's contact with the table and the box's mass (kg), as randomised."""
    cfg = validate(OmegaConf.load(run / "config.yaml"))
    env = make_sim_env(cfg, n, seed)
    policy = load_policy(cfg, run)
    model, data = env.backend.model, mujoco.MjData(env.backend.model)
    box = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "object")
    robot = {g for g in range(model.ngeom) if model.body_rootid[model.geom_bodyid[g]] != model.body_rootid[0]}
    robot -= {g for g in range(model.ngeom) if model.geom_bodyid[g] == model.geom_bodyid[box]}
    steps = cfg.task.episode_steps
    kind, geom = np.full((steps, n), "none", dtype=object), np.full((steps, n), "", dtype=object)
    travel, to_goal, hand_over = np.zeros((steps, n)), np.zeros((steps, n)), np.zeros((steps, n))
    obs = env.reset()
    for t in range(steps):
        before = env.backend.qpos[:, BOX_XY].copy()
        result = env.step(policy(obs))
        obs = result.obs
        travel[t] = np.linalg.norm(env.backend.qpos[:, BOX_XY] - before, axis=1)
        to_goal[t] = result.distance
        hand_over[t] = np.linalg.norm(env.fb.ee.position[:, :2] - env.backend.qpos[:, BOX_XY], axis=1)
        for world in range(n):
            env.backend.batch.get_data(world, data)
            mujoco.mj_fwdPosition(model, data)
            touch = robot_box_contact(model, data, box, robot)
            if touch:
                kind[t, world], geom[t, world] = touch
    friction, mass = env.backend.batch.expanded("geom_friction"), env.backend.batch.expanded("body_mass")
    table = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "table")
    box_friction = model.geom_friction[box, 0] if friction is None else friction[:, box, 0]
    # MuJoCo's contact takes the larger of the two geoms' coefficients: what holds the box on the table
    table_friction = np.maximum(box_friction, model.geom_friction[table, 0]) * np.ones(n)
    body = model.geom_bodyid[box]
    box_mass = (model.body_mass[body] if mass is None else mass[:, body]) * np.ones(n)
    env.close()
    return {
        "kind": kind,
        "geom": geom,
        "travel": travel,
        "to_goal": to_goal,
        "hand_box_xy": hand_over,
        "table_friction": table_friction,
        "box_mass": box_mass,
    }


def by_phase(run: Path, steps: dict[str, np.ndarray]) -> list[dict]:
    """One row per phase of PHASES: the contacts and the box's travel of every world in it."""
    rows = []
    for first, last in PHASES:
        kinds, travel = steps["kind"][first:last].ravel(), steps["travel"][first:last].ravel()
        if not len(kinds):
            continue
        touched = kinds != "none"
        names, counts = np.unique(steps["geom"][first:last].ravel()[touched].astype(str), return_counts=True)
        rows.append(
            {
                "run": str(run),
                "phase": [first, first + len(steps["kind"][first:last])],
                "steps": len(kinds),
                "contact": round(float(touched.mean()), 3),
                "top": round(float((kinds == "top").sum() / max(touched.sum(), 1)), 3),
                "side": round(float((kinds == "side").sum() / max(touched.sum(), 1)), 3),
                "geoms": dict(zip(names.tolist(), counts.tolist())),
                **{
                    f"box_travel_{kind}": round(float(travel[kinds == kind].sum() / max(travel.sum(), 1e-12)), 3)
                    for kind in ("top", "side", "none")
                },
                "box_to_goal": round(float(np.median(steps["to_goal"][min(last, len(steps["to_goal"])) - 1])), 4),
            }
        )
    return rows


def by_world(run: Path, steps: dict[str, np.ndarray], success_epsilon: float, half_size: float) -> list[dict]:
    """One row per world: how its episode ended ("success", "stalled": the box moved at least 3 cm
    toward its goal and ended outside it, "no progress"), the step by which the box made 90% of its
    progress (stalled_step), the contacts before and from that step on, and the share of the steps from
    it on in which the tool centre point was over the box (horizontally within half_size, half the
    box's edge, of its centre)."""
    rows = []
    for world in range(steps["kind"].shape[1]):
        to_goal, kinds = steps["to_goal"][:, world], steps["kind"][:, world]
        progress = to_goal[0] - to_goal
        if to_goal[-1] < success_epsilon:
            outcome = "success"
        elif progress[-1] >= 0.03:
            outcome = "stalled"
        else:
            outcome = "no progress"
        stall = int(np.argmax(progress >= 0.9 * progress[-1])) if progress[-1] > 0 else len(kinds)
        before, after = kinds[:stall], kinds[stall:]
        rows.append(
            {
                "run": str(run),
                "world": world,
                "outcome": outcome,
                "box_to_goal": round(float(to_goal[-1]), 4),
                "table_friction": round(float(steps["table_friction"][world]), 3),
                "box_mass": round(float(steps["box_mass"][world]), 3),
                "stalled_step": stall,
                "before": {k: int((before == k).sum()) for k in ("top", "side", "none")},
                "after": {k: int((after == k).sum()) for k in ("top", "side", "none")},
                "hand_over_box_after": round(float((steps["hand_box_xy"][stall:, world] < half_size).mean()), 3)
                if len(after)
                else None,
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", type=Path, nargs="+", help="push run folders with checkpoint.pt and config.yaml")
    parser.add_argument("--n", type=int, default=16, help="worlds, one episode each (default 16)")
    parser.add_argument("--seed", type=int, default=0, help="the episodes' starts (default 0)")
    parser.add_argument("--per-world", action="store_true", help="one line per world instead of per phase")
    args = parser.parse_args()
    if args.n < 1:
        parser.error(f"--n={args.n} must be >= 1 world")
    for run in args.runs:
        for name in ("checkpoint.pt", "config.yaml"):
            if not (run / name).is_file():
                parser.error(f"{run / name} does not exist; give a push run folder that has trained")
        if OmegaConf.load(run / "config.yaml").task.name != "push":
            parser.error(f"{run} is not a push run; this benchmark replays push policies")
    for run in args.runs:
        steps = replay(run, args.n, args.seed)
        if args.per_world:
            task = OmegaConf.load(run / "config.yaml").task
            rows = by_world(run, steps, task.success_epsilon, task.object_half_size)
        else:
            rows = by_phase(run, steps)
        for row in rows:
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
