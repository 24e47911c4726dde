"""What per-world models cost the physics: push randomises each box's friction and mass per episode,
so its N worlds step N distinct MjModels. This times the physics bound of bench/env_throughput.py with
N copies of the model against the same rollout with one shared model, in alternating segments.
Prints one JSON object per line:

    {"task", "n_envs", "per_world_steps_per_s", "shared_steps_per_s", "ratio"}

    python bench/per_world_models.py
"""
from __future__ import annotations

import argparse
import copy
import json

from env_throughput import PhysicsBound, interleaved_rates

from pipeline.compose import load_config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", nargs="+", type=int, default=[64, 256, 1024])
    parser.add_argument("--seconds", type=float, default=6.0, help="measuring time per point (both rollouts together)")
    args = parser.parse_args()
    cfg = load_config(["task=push"])
    for n_envs in args.sizes:
        shared, per_world = PhysicsBound(cfg, n_envs), PhysicsBound(cfg, n_envs)
        per_world.models = [copy.deepcopy(per_world.model) for _ in range(n_envs)]
        rate, shared_rate, ratio = interleaved_rates(per_world, shared, n_envs, args.seconds)
        shared.close(), per_world.close()
        print(json.dumps({"task": "push", "n_envs": n_envs, "per_world_steps_per_s": round(rate),
                          "shared_steps_per_s": round(shared_rate), "ratio": round(ratio, 3)}), flush=True)


if __name__ == "__main__":
    main()
