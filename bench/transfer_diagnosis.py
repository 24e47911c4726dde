"""Why a trained policy loses success on the twin: the numbers behind docs/real_robot.md.

For one run folder (a trained policy; eval_sim.parquet for the simulation's side) it prints JSON lines:

- `"what": "episode_end"`, for the simulation and each draw: SR, the failed episodes' final distance
  to the goal (of the tool on reach, of the box on push; median, and how many end within 1 cm beyond
  the success radius), the tool's speed over the last 10 policy steps (is the policy still moving?)
  and how close to the goal the episode came.
- `"what": "commands"`, for the simulation and each draw (joint spaces): how often the policy's joint
  target changes its velocity faster than Franka's acceleration limits, and for the position spaces how
  far the target runs ahead of the arm (the largest |q_d - q| of an episode, overall and on joint 2).
- `"what": "ecv_clock"`, first draw: joint-acceleration flags judged at the twin's 1 kHz ticks and at
  the training simulation's 120 Hz clock (the same rollout: the clock changes only the judging), on the
  twin and on the twin without each of friction, delay, sensor noise and rate limiter; flags of both
  judgings are motion, flags of the 1 kHz judging only are peaks shorter than a 120 Hz window.
- `"what": "accel_joints"`, first draw: per joint, the share of 120 Hz windows whose acceleration
  breaks the limit, the largest measured acceleration over the limit, and in how many flagged windows
  the safety layer's own output (the target the controller tracked) was at >= 0.9 of the limit.

    python bench/transfer_diagnosis.py /tmp/gap_runs/runs/reach/jv/seed0
    python bench/transfer_diagnosis.py RUN_DIR --label "task.ppo.epochs=3" >> docs/bench/transfer_defaults.jsonl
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
from pipeline.envs.factory import make_twin_env
from pipeline.evaluation import evaluate, load_policy
from pipeline.real.twin import FACTORS, TwinParams, clock_windows, without
from pipeline.robot.limits import JOINT, N_JOINTS
from pipeline.stages.eval_real import evaluate_twins

JOINT_2 = 1  # Franka's lowest acceleration limit (7.5 rad/s^2)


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
        "failed_within_1cm_beyond": int(
            ((failed["distance"] > epsilon) & (failed["distance"] <= epsilon + 0.01)).sum()
        ),
        "failed_closest_cm_median": float(closest[failed.index].median() * 100) if len(failed) else None,
        "failed_reached_once": int((closest[failed.index] <= epsilon).sum()),
        "final_speed_cm_s_median": float(final_speed.median() * 100),
        "failed_final_speed_cm_s_median": float(final_speed[failed.index].median() * 100) if len(failed) else None,
    }


def commands(table: pd.DataFrame, base: str, policy_hz: float) -> dict:
    """How the policy's joint targets move (jp and jv families; other spaces: {})."""
    if base not in ("jp", "jv"):
        return {}
    table = table.sort_values(["episode", "step"])
    target = table[[f"target_{j}" for j in range(N_JOINTS)]].to_numpy()
    same = table["episode"].to_numpy()[1:] == table["episode"].to_numpy()[:-1]  # step i+1 continues step i
    last_30 = (table.groupby("episode").cumcount(ascending=False).to_numpy() < 30)[1:]
    if base == "jv":  # the target is the velocity
        acceleration, tail = (np.diff(target, axis=0) * policy_hz)[same], last_30[same]
    else:  # the target is the position: two differences within one episode
        both = same[1:] & same[:-1]
        acceleration, tail = (np.diff(target, n=2, axis=0) * policy_hz**2)[both], last_30[1:][both]
    beyond = np.abs(acceleration) > JOINT.ddq_max
    out = {
        "steps_beyond_ddq_max": float(beyond.any(axis=1).mean()),
        "steps_beyond_ddq_max_last_30": float(beyond[tail].any(axis=1).mean()),
        "steps_beyond_ddq_max_per_joint": beyond.mean(axis=0).round(4).tolist(),
    }
    if base == "jp":
        lag = np.abs(target - table[[f"next_feedback_{j}" for j in range(N_JOINTS)]].to_numpy())
        per_episode = (
            table.assign(lag=lag.max(axis=1), lag_2=lag[:, JOINT_2])
            .groupby("episode")
            .agg(lag=("lag", "max"), lag_2=("lag_2", "max"), ok=("success", "last"))
        )
        ok = per_episode["ok"].astype(bool)
        median = lambda s: float(s.median()) if len(s) else None  # noqa: E731
        out |= {
            "max_lag_rad_median": median(per_episode["lag"]),
            "max_lag_joint2_rad_median": median(per_episode["lag_2"]),
            "max_lag_joint2_rad_median_failed": median(per_episode.loc[~ok, "lag_2"]),
            "max_lag_joint2_rad_median_succeeded": median(per_episode.loc[ok, "lag_2"]),
        }
    return out


def acceleration_on_both_clocks(cfg, policy, params: TwinParams) -> list[dict]:
    """Joint-acceleration flags at 1 kHz and at 120 Hz, on the twin and without single factors."""
    by_name = {f.name: f for f in FACTORS}
    rows = []
    for name in ("none", "friction", "delay", "sensor_noise", "rate_limit"):
        twin = params if name == "none" else without(params, by_name[name])
        fine, coarse = (
            evaluate_twins(cfg, policy, [dataclasses.replace(twin, constraint_hz=clock)])
            for clock in (twin.physics_hz, twin.constraint_hz)
        )
        assert np.array_equal(fine["q_0"].to_numpy(), coarse["q_0"].to_numpy())  # one rollout, judged twice
        a, b = (t["viol_joint_acceleration"].astype(bool).to_numpy() for t in (fine, coarse))
        rows.append(
            {
                "without": name,
                "steps": len(a),
                "flags_1khz": int(a.sum()),
                "flags_120hz": int(b.sum()),
                "flags_both": int((a & b).sum()),
                "flags_1khz_only": int((a & ~b).sum()),
                "flags_120hz_only": int((~a & b).sum()),
                "ecv_1khz": metrics.ecv(fine),
                "ecv_120hz": metrics.ecv(coarse),
            }
        )
    return rows


def acceleration_per_joint(cfg, policy, params: TwinParams) -> dict:
    """On the 120 Hz clock: which joints break the acceleration limit, and whether the safety layer's
    output was at the limit there."""
    env = make_twin_env(cfg, min(cfg.eval.n_envs, cfg.eval.episodes), seed=cfg.seed + 3, params=params)
    step, recorded = env.backend.step, []

    def recording(command):
        ticks, unstable = step(command)
        recorded.append(ticks)
        return ticks, unstable

    env.backend.step = recording
    evaluate(cfg, env, policy)
    env.close()
    measured, commanded, previous = [], [], None
    for k, ticks in enumerate(recorded):  # the k-th step since the twin started
        windows = clock_windows(k, params.physics_hz, cfg.sim.policy_hz, params.constraint_hz)
        start = ticks.q_d[:, :1] if previous is None else previous
        dq_d = np.diff(np.concatenate([start, ticks.q_d], axis=1), axis=1) / ticks.dt
        measured.append(ticks.judged.dq)
        commanded.append(metrics.window_means(ticks.q_d, dq_d, ticks.q_d, windows)[1])
        previous = ticks.q_d[:, -1:]
    period = recorded[0].judged.dt
    # Differences across the evaluation's episode boundaries are few (one per episode); kept for simplicity.
    ratio = np.abs(np.diff(np.concatenate(measured, axis=1), axis=1)) / period / JOINT.ddq_max
    ratio_commanded = np.abs(np.diff(np.concatenate(commanded, axis=1), axis=1)) / period / JOINT.ddq_max
    flagged = ratio > 1
    return {
        "windows_flagged": float(flagged.any(axis=2).mean()),
        "windows_flagged_per_joint": flagged.mean(axis=(0, 1)).round(4).tolist(),
        "max_over_limit_per_joint": ratio.max(axis=(0, 1)).round(3).tolist(),
        "flagged_with_command_at_limit": float((flagged & (ratio_commanded >= 0.9)).sum() / max(flagged.sum(), 1)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--label", default=None, help="added to every row as 'label' (say how the run was trained)")
    args = parser.parse_args()
    cfg = validate(OmegaConf.load(args.run_dir / "config.yaml"))
    policy = load_policy(cfg, args.run_dir)
    draws = TwinParams.draws(dict(cfg.real.twin))
    epsilon, hz, base = cfg.task.success_epsilon, cfg.sim.policy_hz, cfg.action_space.base
    run = {"task": cfg.task.name, "action_space": cfg.action_space.name, "seed": cfg.seed}
    if args.label is not None:
        run["label"] = args.label
    emit = lambda what, **values: print(json.dumps({"what": what, **run, **values}), flush=True)  # noqa: E731
    sim = args.run_dir / "eval_sim.parquet"
    if sim.exists():
        table = pd.read_parquet(sim)
        emit("episode_end", world="sim", **episode_end(table, epsilon, hz))
        emit("commands", world="sim", **commands(table, base, hz))
    for params in draws:
        table = evaluate_twins(cfg, policy, [params])
        emit("episode_end", world="twin", twin_seed=params.seed, **episode_end(table, epsilon, hz))
        emit("commands", world="twin", twin_seed=params.seed, **commands(table, base, hz))
    for row in acceleration_on_both_clocks(cfg, policy, draws[0]):
        emit("ecv_clock", twin_seed=draws[0].seed, **row)
    emit("accel_joints", twin_seed=draws[0].seed, **acceleration_per_joint(cfg, policy, draws[0]))


if __name__ == "__main__":
    main()
