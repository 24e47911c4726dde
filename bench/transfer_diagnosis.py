"""Why a trained policy loses success on the twin: the numbers behind docs/real_robot.md.

For one run folder (a trained policy; eval_sim.parquet for the simulation's side) it prints JSON lines:

- `"what": "ecv_clock"`, per twin draw: ECV and its breakdown judged at the twin's 1 kHz ticks and at
  the training simulation's 120 Hz clock (the same rollout: the clock changes only the judging), and how
  many joint-acceleration flags of the 1 kHz judging survive on the 120 Hz clock (motion) or vanish
  (differencing artefacts); the same at 1 kHz without joint friction, to show where the artefacts come from.
- `"what": "episode_end"`, for the simulation and each draw: SR, the failed episodes' final distance
  to the goal (of the tool on reach, of the box on push; median, and how many end within 1 cm beyond
  the success radius), the tool's speed over the last 10 policy steps (is the policy still moving?)
  and how close to the goal the episode came.

    python bench/transfer_diagnosis.py /tmp/gap_runs/runs/reach/jv/seed0
"""
from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from pipeline import metrics
from pipeline.config import validate
from pipeline.evaluation import load_policy
from pipeline.real.twin import FACTORS, TwinParams, without
from pipeline.robot.limits import CONSTRAINTS
from pipeline.stages.eval_real import evaluate_twins


def episode_end(table: pd.DataFrame, epsilon: float, policy_hz: float) -> dict:
    """Where and how the episodes end."""
    table = table.sort_values(["episode", "step"])
    point = ["obj_x", "obj_y", "obj_z"] if "obj_x" in table else ["ee_x", "ee_y", "ee_z"]  # push: the box
    distance = np.linalg.norm(table[point].to_numpy() - table[["goal_x", "goal_y", "goal_z"]].to_numpy(), axis=1)
    table = table.assign(distance=distance)
    last = table.groupby("episode").tail(1).set_index("episode")
    failed = last[~last["success"].astype(bool)]
    ee = table[["ee_x", "ee_y", "ee_z"]].to_numpy()  # the tool's speed
    speed = np.linalg.norm(np.diff(ee, axis=0), axis=1) * policy_hz
    table = table.assign(speed=np.concatenate([[np.nan], speed]))
    tail = table.groupby("episode").tail(10)
    tail = tail[tail["step"] > tail.groupby("episode")["step"].transform("min")]  # differences within the episode
    final_speed = tail.groupby("episode")["speed"].mean()
    closest = table.groupby("episode")["distance"].min()
    return {
        "sr": float(last["success"].astype(bool).mean()),
        "failed": int(len(failed)),
        "failed_final_distance_cm_median": float(failed["distance"].median() * 100) if len(failed) else None,
        "failed_within_1cm_beyond": int(((failed["distance"] > epsilon) & (failed["distance"] <= epsilon + 0.01)).sum()),
        "failed_closest_cm_median": float(closest[failed.index].median() * 100) if len(failed) else None,
        "failed_reached_once": int((closest[failed.index] <= epsilon).sum()),
        "final_speed_cm_s_median": float(final_speed.median() * 100),
        "failed_final_speed_cm_s_median": float(final_speed[failed.index].median() * 100) if len(failed) else None,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path)
    args = parser.parse_args()
    cfg = validate(OmegaConf.load(args.run_dir / "config.yaml"))
    policy = load_policy(cfg, args.run_dir)
    draws = TwinParams.draws(dict(cfg.real.twin))
    friction = next(f for f in FACTORS if f.name == "friction")
    epsilon = cfg.task.success_epsilon
    run = {"task": cfg.task.name, "action_space": cfg.action_space.name, "seed": cfg.seed}
    sim = args.run_dir / "eval_sim.parquet"
    if sim.exists():
        print(json.dumps({"what": "episode_end", **run, "world": "sim", **episode_end(pd.read_parquet(sim), epsilon, cfg.sim.policy_hz)}), flush=True)
    for params in draws:
        tables = {clock: evaluate_twins(cfg, policy, [dataclasses.replace(params, constraint_hz=clock)])
                  for clock in (params.physics_hz, params.constraint_hz)}
        fine, coarse = tables[params.physics_hz], tables[params.constraint_hz]
        assert np.array_equal(fine["q_0"].to_numpy(), coarse["q_0"].to_numpy())  # one rollout, judged twice
        frictionless = evaluate_twins(cfg, policy, [dataclasses.replace(without(params, friction), constraint_hz=params.physics_hz)])
        accel_fine, accel_coarse = fine["viol_joint_acceleration"].astype(bool), coarse["viol_joint_acceleration"].astype(bool)
        print(json.dumps({
            "what": "ecv_clock", **run, "twin_seed": params.seed,
            "ecv_1khz": metrics.ecv(fine), "ecv_120hz": metrics.ecv(coarse),
            "breakdown_1khz": metrics.ecv_breakdown(fine), "breakdown_120hz": metrics.ecv_breakdown(coarse),
            "accel_flags_1khz": int(accel_fine.sum()), "accel_flags_both": int((accel_fine & accel_coarse).sum()),
            "accel_flags_1khz_only": int((accel_fine & ~accel_coarse).sum()), "accel_flags_120hz_only": int((~accel_fine & accel_coarse).sum()),
            "steps": len(fine), "ecv_1khz_without_friction": metrics.ecv(frictionless),
            "accel_1khz_without_friction": metrics.ecv_breakdown(frictionless)["joint_acceleration"],
        }), flush=True)
        print(json.dumps({"what": "episode_end", **run, "world": "twin", "twin_seed": params.seed,
                          **episode_end(coarse, epsilon, cfg.sim.policy_hz)}), flush=True)
    assert set(CONSTRAINTS) == set(metrics.ecv_breakdown(fine))


if __name__ == "__main__":
    main()
