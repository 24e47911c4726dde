"""How hard the push scene's contacts are pushed and what the box does: the training simulation (120 Hz
physics and controller, 60 Hz policy, randomised box) under scripted and random actions. Prints one JSON
object per line and (scenario, action space):

    {"scenario", "action_space", "n_envs", "seed", "stale_constants", "launched", "off_table",
     "object_lost", "unstable", "max_rise_mm", "max_sink_mm", "max_box_speed", "penetration_mm"}

launched: boxes whose centre rose more than 0.1 m above its rest height; off_table: boxes that left the
table top's extent or fell below it; max_rise/max_sink: the centre's extremes against its rest height;
max_box_speed (m/s) and the lowest corner's depth in the table top ("object|table" in penetration_mm)
while the box is over the table; penetration_mm: the deepest contact of each geom pair. Sampled at the
policy rate.

Scenarios: press_drag is tests/integration/test_push_contact.py's (the tool driven at jv's velocity
limit 5 cm below the table top onto the box, then 25 cm sideways); chase drives the tool onto the box's
current position at the table top for the whole episode; random and bang are uniform and bang-bang
(sign, held 10 steps) actions. --stale-constants reproduces issue 10's launches: the randomised box
mass is written without recomputing MuJoCo's derived constants, as before the fix.

    python bench/push_contact.py                       # every scenario, jv (+ jp, cp, jt for random/bang)
    python bench/push_contact.py --stale-constants     # the same before the fix
    python bench/push_contact.py --scenarios press_drag --seeds 0 1 2 3
"""

from __future__ import annotations

import argparse
import json

import mujoco
import numpy as np

from pipeline.compose import load_config
from pipeline.control.ik import joint_velocity_for_twist
from pipeline.envs.factory import make_sim_env
from pipeline.envs.sim import SimBackend
from pipeline.envs.tasks import EpisodeStart
from pipeline.robot.limits import N_JOINTS, Q_DEFAULT

BOX = slice(N_JOINTS, N_JOINTS + 3)
SCENARIOS = {
    "press_drag": ["jv"],
    "chase": ["jv"],
    "random": ["jv", "jp", "cp", "jt"],
    "bang": ["jv", "jp", "cp", "jt"],
}


def towards(env, target: np.ndarray) -> np.ndarray:
    """jv's action moving the tool straight at target, the fastest joint at its velocity limit."""
    fb = env.fb
    twist = np.concatenate([10.0 * (target - fb.ee.position), np.zeros((env.n_worlds, 3))], axis=1)
    dq = joint_velocity_for_twist(fb.ee.jacobian, twist, fb.q, Q_DEFAULT, 1.0, 0.05)
    a = dq / env.action_space.limits()[1]
    return a / np.maximum(np.abs(a).max(axis=1, keepdims=True), 1e-9)


def lowest_corner(qpos: np.ndarray, half: float) -> np.ndarray:
    """Height of the box's lowest corner (N,), from its centre height and orientation."""
    w, x, y, z = qpos[:, N_JOINTS + 3 : N_JOINTS + 7].T
    row = np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1)  # R's third row
    return qpos[:, N_JOINTS + 2] - half * np.abs(row).sum(axis=1)


class Recorder:
    def __init__(self, env, rest: np.ndarray):
        self.env, self.rest, n = env, rest, env.n_worlds
        model = env.backend.model
        self.names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) for i in range(model.ngeom)]
        self.data = mujoco.MjData(model)
        self.rise, self.sink, self.speed, self.off = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n, bool)
        self.penetration: dict[str, float] = {}
        self.lost = self.unstable = 0

    def after(self, result) -> None:
        env, b = self.env, self.env.backend
        self.lost += int(result.object_lost.sum())
        self.unstable += int(result.unstable.sum())
        box = b.qpos[:, BOX]
        table = env.table
        over = (
            np.all((box[:, :2] >= table.low) & (box[:, :2] <= table.high), axis=1)
            & (box[:, 2] > table.top)
            & ~result.unstable
        )
        self.off |= ~over & ~result.unstable
        z = box[:, 2] - self.rest
        self.rise = np.where(over, np.maximum(self.rise, z), self.rise)
        self.sink = np.where(over, np.maximum(self.sink, -z), self.sink)
        self.speed = np.where(over, np.maximum(self.speed, np.linalg.norm(b.qvel[:, BOX], axis=1)), self.speed)
        depth = table.top - lowest_corner(b.qpos, table.object_size / 2)
        if over.any():
            self.penetration["object|table"] = max(self.penetration.get("object|table", 0.0), float(depth[over].max()))
        for i in np.flatnonzero(over):  # contact depths of every geom pair (collision needs positions only)
            b.batch.get_data(int(i), self.data)
            mujoco.mj_fwdPosition(b.model, self.data)
            for c in self.data.contact[: self.data.ncon] if self.data.ncon else []:
                pair = "|".join(sorted((self.names[c.geom1], self.names[c.geom2])))
                self.penetration[pair] = max(self.penetration.get(pair, 0.0), float(-c.dist))

    def summary(self) -> dict:
        return {
            "launched": int((self.rise > 0.1).sum()),
            "off_table": int(self.off.sum()),
            "object_lost": self.lost,
            "unstable": self.unstable,
            "max_rise_mm": round(1000 * float(self.rise.max()), 1),
            "max_sink_mm": round(1000 * float(self.sink.max()), 1),
            "max_box_speed": round(float(self.speed.max()), 2),
            "penetration_mm": {k: round(1000 * v, 1) for k, v in sorted(self.penetration.items())},
        }


def run(scenario: str, space: str, n: int, seed: int) -> dict:
    cfg = load_config(["task=push", f"action_space={space}", "task.init_noise=0"])
    env = make_sim_env(cfg, n, seed)
    rng = np.random.default_rng(seed)
    boxes = np.column_stack([rng.uniform(0.4, 0.6, n), rng.uniform(-0.15, 0.15, n), np.full(n, 0.03)])
    env.reset(start=EpisodeStart(np.tile(Q_DEFAULT, (n, 1)), boxes.copy(), boxes.copy()))
    space_ = env.action_space
    hold = space_.base.unscale(space_.feedback(env.fb)) if space in ("jp", "cp") else np.zeros((n, space_.dim))
    for _ in range(30):  # settle
        env.step(hold)
    recorder = Recorder(env, env.backend.qpos[:, N_JOINTS + 2].copy())
    if scenario == "press_drag":
        for seconds, z, dx in ((0.5, 0.15, 0.0), (1.0, -0.05, 0.0), (1.0, -0.05, 0.25)):
            target = boxes + [dx, 0.0, 0.0]
            target[:, 2] = z
            for _ in range(int(60 * seconds)):
                recorder.after(env.step(towards(env, target)))
    else:
        a = np.zeros((n, env.action_space.dim))
        for t in range(300):
            if scenario == "chase":
                target = env.backend.qpos[:, BOX].copy()
                target[:, 2] = 0.15 if t < 30 else 0.0
                a = towards(env, target)
            elif scenario == "random":
                a = rng.uniform(-1, 1, a.shape)
            elif t % 10 == 0:
                a = np.sign(rng.uniform(-1, 1, a.shape))
            recorder.after(env.step(a))
    env.close()
    return recorder.summary()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenarios", nargs="+", choices=list(SCENARIOS), default=list(SCENARIOS))
    parser.add_argument("--spaces", nargs="+", help="only these action spaces (default: each scenario's)")
    parser.add_argument("--n", type=int, default=16, help="worlds per run")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument(
        "--stale-constants", action="store_true", help="skip mj_setConst after randomising the box (before the fix)"
    )
    args = parser.parse_args()
    if args.stale_constants:
        SimBackend.refresh_constants = lambda self, worlds=None: None
    for scenario in args.scenarios:
        for space in args.spaces or SCENARIOS[scenario]:
            for seed in args.seeds:
                row = {
                    "scenario": scenario,
                    "action_space": space,
                    "n_envs": args.n,
                    "seed": seed,
                    "stale_constants": args.stale_constants,
                }
                print(json.dumps(row | run(scenario, space, args.n, seed)), flush=True)


if __name__ == "__main__":
    main()
