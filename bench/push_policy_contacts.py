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
substeps, so a box that slides on or is touched between samples counts as "none"); box_to_goal: the median box-to-goal distance at the phase's end (m).

    python bench/push_policy_contacts.py outputs/runs/push/cp/seed0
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


def measure(run: Path, n: int, seed: int) -> list[dict]:
    cfg = validate(OmegaConf.load(run / "config.yaml"))
    env = make_sim_env(cfg, n, seed)
    policy = load_policy(cfg, run)
    model, data = env.backend.model, mujoco.MjData(env.backend.model)
    box = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "object")
    robot = {g for g in range(model.ngeom) if model.body_rootid[model.geom_bodyid[g]] != model.body_rootid[0]}
    robot -= {g for g in range(model.ngeom) if model.geom_bodyid[g] == model.geom_bodyid[box]}
    obs = env.reset()
    steps = []  # per policy step: (kinds, geoms, box travel per world, box-to-goal per world)
    for _ in range(cfg.task.episode_steps):
        before = env.backend.qpos[:, N_JOINTS : N_JOINTS + 2].copy()
        result = env.step(policy(obs))
        obs = result.obs
        travel = np.linalg.norm(env.backend.qpos[:, N_JOINTS : N_JOINTS + 2] - before, axis=1)
        touches = []
        for world in range(n):
            env.backend.batch.get_data(world, data)
            mujoco.mj_fwdPosition(model, data)
            touches.append(robot_box_contact(model, data, box, robot))
        steps.append((touches, travel, result.distance.copy()))
    env.close()
    rows = []
    for first, last in PHASES:
        phase = steps[first:last]
        if not phase:
            continue
        touches = [t for touched, _, _ in phase for t in touched]
        kinds = np.array([t[0] if t else "none" for t in touches])
        travel = np.concatenate([moved for _, moved, _ in phase])
        geoms: dict[str, int] = {}
        for t in touches:
            if t:
                geoms[t[1]] = geoms.get(t[1], 0) + 1
        touched = kinds != "none"
        rows.append(
            {
                "run": str(run),
                "phase": [first, first + len(phase)],
                "steps": len(kinds),
                "contact": round(float(touched.mean()), 3),
                "top": round(float((kinds == "top").sum() / max(touched.sum(), 1)), 3),
                "side": round(float((kinds == "side").sum() / max(touched.sum(), 1)), 3),
                "geoms": dict(sorted(geoms.items())),
                **{
                    f"box_travel_{kind}": round(float(travel[kinds == kind].sum() / max(travel.sum(), 1e-12)), 3)
                    for kind in ("top", "side", "none")
                },
                "box_to_goal": round(float(np.median(phase[-1][2])), 4),
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", type=Path, nargs="+", help="push run folders with checkpoint.pt and config.yaml")
    parser.add_argument("--n", type=int, default=16, help="worlds, one episode each (default 16)")
    parser.add_argument("--seed", type=int, default=0, help="the episodes' starts (default 0)")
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
        for row in measure(run, args.n, args.seed):
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
