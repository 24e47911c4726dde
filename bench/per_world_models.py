"""What per-world model parameters cost the physics: push randomises each box's friction and mass per
episode, so its N worlds carry per-world values of those model fields (mujoco.batch.Batch.expand, as
the env's backend does). This times the batch bound of bench/env_throughput.py with those fields
expanded and set to distinct values against the same batch with one shared model, in alternating
segments. Prints one JSON object per line:

    {"task", "n_envs", "per_world_steps_per_s", "shared_steps_per_s", "ratio"}

    python bench/per_world_models.py
"""

from __future__ import annotations

import argparse
import json

import mujoco
import numpy as np
from env_throughput import BatchBound, interleaved_rates

from pipeline.compose import load_config
from pipeline.envs.sim import PER_WORLD_FIELDS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", nargs="+", type=int, default=[64, 256, 1024])
    parser.add_argument("--seconds", type=float, default=6.0, help="measuring time per point (both batches together)")
    args = parser.parse_args()
    cfg = load_config(["task=push"])
    rng = np.random.default_rng(0)
    for n_envs in args.sizes:
        shared, per_world = BatchBound(cfg, n_envs), BatchBound(cfg, n_envs)
        body = mujoco.mj_name2id(per_world.batch.model, mujoco.mjtObj.mjOBJ_BODY, "object")
        geom = mujoco.mj_name2id(per_world.batch.model, mujoco.mjtObj.mjOBJ_GEOM, "object")
        fields = {name: per_world.batch.expand(name) for name in PER_WORLD_FIELDS}
        scale = rng.uniform(0.5, 2.0, n_envs)
        fields["body_mass"][:, body] *= scale
        fields["body_inertia"][:, body] *= scale[:, None]
        fields["geom_friction"][:, geom, 0] = rng.uniform(0.5, 1.0, n_envs)
        (rate, shared_rate), (ratio,) = interleaved_rates([per_world, shared], n_envs, args.seconds)
        shared.close(), per_world.close()
        print(
            json.dumps(
                {
                    "task": "push",
                    "n_envs": n_envs,
                    "per_world_steps_per_s": round(rate),
                    "shared_steps_per_s": round(shared_rate),
                    "ratio": round(ratio, 3),
                }
            ),
            flush=True,
        )


if __name__ == "__main__":
    main()
