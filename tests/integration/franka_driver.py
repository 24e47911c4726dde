"""Runs real=franka's scenarios against franky-sim (not a test module; test_franka.py starts it).

Meant to run inside a network namespace of its own (test_franka.py wraps it in `unshare --net`):
franky-sim binds its UDP socket to 0.0.0.0, so only a namespace whose sole interface is loopback
keeps it off the machine's network. Usage: franka_driver.py ROOT CHECKPOINT_RUN OUT.json
Writes one entry per scenario: what eval_real said, and the robot's joints before and after.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import traceback
from pathlib import Path

import numpy as np

HOST = "127.0.0.1"
BASE = [
    "tracking=none",
    "real=franka",
    f"real.franka.host={HOST}",
    "real.franka.realtime=ignore",
    "real.franka.confirm=false",
    "real.franka.start_speed=0.5",
    "eval.episodes=2",
    "eval.n_envs=1",
    "real.franka.connection_timeout_s=10",  # a loaded machine can starve the simulator for a while; libfranka times out first
    "task.episode_steps=20",
    "train.progress=none",
    "train.torch_threads=1",
]


class Sim:
    """franky-sim's server (MuJoCo) in a child process, bound to 127.0.0.1."""

    def __init__(self):
        code = (
            "import sys; sys.argv = ['franky-sim', '--hostname', '127.0.0.1', '-s', 'mujoco']; "
            "from franky_sim.run_server import main; main()"
        )
        self.process = subprocess.Popen(
            [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        deadline = time.monotonic() + 60
        for line in self.process.stdout:
            if "Connect to the server" in line:
                break
            if time.monotonic() > deadline:
                raise RuntimeError("franky-sim did not start")
        else:
            raise RuntimeError(f"franky-sim exited with {self.process.wait()}")

    def kill(self):
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()


def joints() -> list[float]:
    import franky

    robot = franky.Robot(HOST, realtime_config=franky.RealtimeConfig.Ignore)
    q = np.array(robot.current_joint_positions).tolist()
    del robot
    return q


def scenario(
    name: str,
    root: Path,
    checkpoint: Path,
    extra: list[str],
    stages: list[str],
    policy_hook=None,
    after_abort: list[str] = (),
) -> dict:
    from omegaconf import open_dict  # noqa: F401  (hydra's compose is imported by pipeline.compose)

    from pipeline import evaluation
    from pipeline.cli import run_stages
    from pipeline.compose import compose_config
    from pipeline.errors import UserError
    from pipeline.stages import eval_real

    run_dir = root / name / "runs" / "reach" / "jv" / "seed0"
    run_dir.mkdir(parents=True)
    for file in ("checkpoint.pt", "train.csv"):
        shutil.copy(checkpoint / file, run_dir / file)
    overrides = [f"paths.root={root / name}", *BASE, *extra]
    entry = {"run_dir": str(run_dir), "error": None, "before": joints()}
    original = evaluation.load_policy
    if policy_hook is not None:
        eval_real.load_policy = lambda cfg, run: policy_hook(original(cfg, run))
    try:
        run_stages(compose_config(overrides), stages)
    except UserError as error:
        entry["error"] = str(error)
        if after_abort:
            run_stages(compose_config(overrides), list(after_abort))
    finally:
        eval_real.load_policy = original
    entry["after"] = joints() if policy_hook is None or name != "lost_connection" else None
    return entry


def main() -> None:
    root, checkpoint, out = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
    results, sim = {}, Sim()
    try:
        results["full"] = scenario("full", root, checkpoint, [], ["eval_real", "replay", "metrics"])
        results["dry_run"] = scenario("dry_run", root, checkpoint, ["real.franka.dry_run=true"], ["eval_real"])

        def interrupt_at(k):
            def hook(policy):
                calls = iter(range(10**6))

                def act(obs):
                    if next(calls) == k:
                        os.kill(os.getpid(), signal.SIGINT)  # the operator's Ctrl-C, delivered to the main thread
                    return policy(obs)

                return act

            return hook

        results["ctrl_c"] = scenario(
            "ctrl_c", root, checkpoint, [], ["eval_real"], interrupt_at(25), after_abort=["replay", "metrics"]
        )

        # A check that fails midway: joint 1 turns at full speed, which carries the tool out of a box
        # whose +y face is 3 cm from the start (task.init_noise=0: the start is q_def).
        from pipeline.control.action_spaces import default_tool_pose

        y0 = float(default_tool_pose()[1])

        def sweep(policy):
            def act(obs):
                action = np.zeros((len(obs), 7))
                action[:, 0] = 1.0
                return action

            return act

        results["workspace"] = scenario(
            "workspace",
            root,
            checkpoint,
            ["task.init_noise=0", f"real.franka.workspace_max=[0.85,{y0 + 0.03},0.9]"],
            ["eval_real"],
            sweep,
        )
        results["workspace"]["y0"] = y0

        def kill_at(k):
            def hook(policy):
                calls = iter(range(10**6))

                def act(obs):
                    if next(calls) == k:
                        sim.kill()  # the robot's side goes away: no more state from it
                    return policy(obs)

                return act

            return hook

        results["lost_connection"] = scenario("lost_connection", root, checkpoint, [], ["eval_real"], kill_at(5))
    except Exception:
        results["crash"] = traceback.format_exc()
    finally:
        sim.kill()
        out.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
