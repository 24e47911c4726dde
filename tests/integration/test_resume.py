"""A training run killed with SIGTERM and run again continues from its last checkpoint as if it had
never stopped: the same learning curve and the same final weights as an uninterrupted run."""

from __future__ import annotations

import signal
import time

import numpy as np
import pandas as pd
import pytest
import torch
from pipeline_runs import cli, output, popen

from pipeline import checkpoint

pytestmark = pytest.mark.integration

ITERATIONS, BATCH = 12, 16 * 16
ARGS = [
    "stages=[train]",
    "tracking=none",
    f"train.frames={ITERATIONS * BATCH}",
    "task.ppo.n_envs=16",
    "task.ppo.steps_per_env=16",
    "task.ppo.minibatches=2",
    "task.ppo.epochs=1",
    "task.episode_steps=20",
    "train.eval_every=1",
    "train.checkpoint_every=1",
    "train.progress=none",
    "train.torch_threads=1",
]
RUN = ("runs", "reach", "jv", "seed0")
STARTUP_TIMEOUT = 240


def _rows(csv) -> int:
    try:
        return len(pd.read_csv(csv))
    except (FileNotFoundError, pd.errors.EmptyDataError):
        return 0


@pytest.mark.parametrize(
    "options",
    [
        [],
        [
            "task.ppo.normalize_reward=true",
            "task.ppo.clip_grad_per_network=true",
            "task.ppo.anneal_lr=false",
            "task.ppo.desired_kl=0.01",
        ],
        ["sim.safety=true"],
    ],
    ids=["defaults", "normalized-rewards-adaptive-lr", "safety-layer"],
)
def test_killed_training_resumes_exactly(tmp_path, options):
    args = ARGS + options
    killed_root, whole_root = tmp_path / "killed", tmp_path / "whole"
    killed_dir, whole_dir = killed_root.joinpath(*RUN), whole_root.joinpath(*RUN)
    # The uninterrupted reference runs alongside the run that gets killed.
    whole = popen([f"paths.root={whole_root}", *args], cwd=tmp_path, log=tmp_path / "whole.log")
    killed = popen([f"paths.root={killed_root}", *args], cwd=tmp_path, log=tmp_path / "killed.log")
    try:
        deadline = time.time() + STARTUP_TIMEOUT
        while not ((killed_dir / "checkpoint.pt").exists() and _rows(killed_dir / "train.csv") >= 3):
            assert killed.poll() is None, (
                f"the run ended before it could be killed:\n{(tmp_path / 'killed.log').read_text()[-4000:]}"
            )
            assert time.time() < deadline, "no checkpoint and 3 iterations in time"
            time.sleep(0.02)
        killed.send_signal(signal.SIGTERM)
        assert killed.wait(60) == -signal.SIGTERM, "the run finished before SIGTERM reached it"
    finally:
        if killed.poll() is None:
            killed.kill()
    stopped_at = checkpoint.load(killed_dir / "checkpoint.pt")["iteration"]
    assert 1 <= stopped_at < ITERATIONS
    before = pd.read_csv(killed_dir / "train.csv")

    resumed = cli([f"paths.root={killed_root}", *args], cwd=tmp_path)
    assert resumed.returncode == 0, output(resumed)
    assert whole.wait(STARTUP_TIMEOUT) == 0, (tmp_path / "whole.log").read_text()[-4000:]

    a, b = pd.read_csv(killed_dir / "train.csv"), pd.read_csv(whole_dir / "train.csv")
    assert list(a["iteration"]) == list(range(1, ITERATIONS + 1))
    # It resumed, not restarted: the rows up to the checkpoint are the first run's, wall times included.
    pd.testing.assert_frame_equal(a.iloc[:stopped_at], before.iloc[:stopped_at])
    np.testing.assert_array_equal(a["frames"].to_numpy(), b["frames"].to_numpy())
    np.testing.assert_allclose(a["er_mean"].to_numpy(), b["er_mean"].to_numpy(), rtol=0, atol=1e-6, equal_nan=True)
    np.testing.assert_allclose(a["loss_critic"].to_numpy(), b["loss_critic"].to_numpy(), rtol=0, atol=1e-6)

    ca, cb = checkpoint.load(killed_dir / "checkpoint.pt"), checkpoint.load(whole_dir / "checkpoint.pt")
    assert ca["iteration"] == cb["iteration"] == ITERATIONS
    for part in ("actor", "critic"):
        assert ca[part].keys() == cb[part].keys()
        different = [k for k in ca[part] if not torch.equal(ca[part][k], cb[part][k])]
        assert not different, f"{part} weights differ after the resume: {different}"
    # The raw file loads without pickled objects (numpy arrays stored as tensors).
    torch.load(killed_dir / "checkpoint.pt", weights_only=True)


def test_a_checkpoint_of_another_state_layout_is_not_resumed(monkeypatch):
    # The fingerprint a resume checks covers the simulation's state layout: a run folder written by
    # another backend (its world states would not fit) is refused up front, not deep in loading.
    from pipeline.compose import load_config
    from pipeline.rl import ppo

    cfg = load_config([])
    before = ppo.fingerprint(cfg)
    monkeypatch.setattr(ppo, "STATE_LAYOUT", "mujoco.rollout mjSTATE_FULLPHYSICS")
    assert ppo.fingerprint(cfg) != before


#: Task defaults changed since d327619, set back to its values: the goldens are that commit's configs.
D327619_VALUES = {
    "reach": ["task.ppo.normalize_reward=false"],
    "push": [
        "task.ppo.normalize_reward=false",
        "task.ppo.minibatches=4",
        "task.network=[1024,1024,512,256,128]",
        "task.ppo.epochs=5",
        "task.max_eval_distance=0.1",  # ea6f3e4: the paper's reset rule; training reads it only when chained
        "task.rewards.push_approach_offset=0.0",  # push item 21: r_dist and r_exact aim 5 cm behind the box
        "task.chain_episodes=false",  # push items 24, 31: training chains its boxes, now from 6M frames on
        "task.ppo.n_envs=128",  # push item 29: 256 worlds at 5 epochs of 4 minibatches
    ],
}
#: The same for the spaces' own values changed since.
D327619_SPACE_VALUES = {
    "oi_delta_jv": ["action_space.c=0.5", "action_space.max_tilt=null"],  # push item 46
    "mi_delta_jv": ["action_space.c=0.5", "action_space.max_tilt=null"],
    **{name: ["action_space.max_tilt=null"] for name in ("cp", "oi_delta_cp", "mi_delta_cp")},  # push item 34
    "jp": ["action_space.max_tilt=null"],  # push item 44
}


@pytest.mark.parametrize(
    "space,task,expected",
    [
        ("jv", "reach", "5f846c6c98ffe285"),
        ("jp", "push", "374e2f672e4e1b91"),
        ("jt", "reach", "79991f5fe2b8dda8"),
        ("cp", "push", "5668f4d724aa5076"),
        ("oi_delta_cp", "reach", "2a4ef5bd1f639a46"),
        ("mi_delta_jv", "push", "290f9c551671a4d0"),
    ],
)
def test_checkpoints_from_before_the_registry_keep_their_fingerprint(space, task, expected):
    """Fingerprints computed by the code before each action space held only its own keys (commit
    d327619, the last before the registry, with its configs): its run folders still resume and evaluate."""
    from pipeline.compose import load_config
    from pipeline.rl import ppo

    overrides = [*D327619_VALUES[task], *D327619_SPACE_VALUES.get(space, [])]
    cfg = load_config([f"action_space={space}", f"task={task}", "train.precision=fp32", *overrides])
    assert ppo.fingerprint(cfg) == expected
