"""The batched numpy environment as one TorchRL `EnvBase` with batch_size [N].

One EnvBase over N worlds instead of a ParallelEnv of N processes: on 2 cores the per-call overhead
of TorchRL (about 1 ms) must be paid once per policy step, not once per world.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from pipeline.envs.vec_env import PandaVecEnv


class PandaTorchEnv(EnvBase):
    def __init__(self, vec_env: PandaVecEnv, device: str = "cpu"):
        n = vec_env.n_worlds
        super().__init__(batch_size=torch.Size([n]), device=device)
        self.vec_env = vec_env
        obs_dim, act_dim = vec_env.task.obs_dim, vec_env.action_space.dim
        self.observation_spec = Composite(
            observation=Unbounded(shape=(n, obs_dim), dtype=torch.float32, device=device),
            success=Categorical(2, shape=(n, 1), dtype=torch.bool, device=device),
            # Each reward term this step (task.reward_names' order): training logs their means.
            reward_terms=Unbounded(shape=(n, len(vec_env.task.reward_names)), dtype=torch.float32, device=device),
            shape=(n,),
        )
        self.action_spec = Bounded(low=-1.0, high=1.0, shape=(n, act_dim), dtype=torch.float32, device=device)
        self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32, device=device)
        flag = Categorical(2, shape=(n, 1), dtype=torch.bool, device=device)
        self.done_spec = Composite(done=flag.clone(), terminated=flag.clone(), truncated=flag.clone(), shape=(n,))

    def _output(
        self,
        obs: np.ndarray,
        success: np.ndarray,
        done: np.ndarray,
        reward: np.ndarray | None = None,
        reward_terms: dict | None = None,
    ) -> TensorDict:
        n = self.vec_env.n_worlds
        done_t = torch.from_numpy(done).view(n, 1)
        names = self.vec_env.task.reward_names
        terms = np.stack([reward_terms[k] for k in names], axis=1) if reward_terms else np.zeros((n, len(names)))
        out = {
            "observation": torch.from_numpy(obs.astype(np.float32)),
            "success": torch.from_numpy(success).view(n, 1),
            "reward_terms": torch.from_numpy(terms.astype(np.float32)),
            "done": done_t,
            # The time limit and an unstable world truncate an episode (the last state's value is
            # bootstrapped); _step marks a lost object as termination.
            "terminated": torch.zeros_like(done_t),
            "truncated": done_t.clone(),
        }
        if reward is not None:
            out["reward"] = torch.from_numpy(reward.astype(np.float32)).view(n, 1)
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _reset(self, tensordict: TensorDict | None = None, **kwargs) -> TensorDict:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").view(-1).cpu().numpy()
        obs = self.vec_env.reset(mask)
        n = self.vec_env.n_worlds
        return self._output(obs, np.zeros(n, bool), np.zeros(n, bool))

    def _step(self, tensordict: TensorDict) -> TensorDict:
        result = self.vec_env.step(tensordict.get("action").detach().cpu().numpy())
        return self._terminate(
            self._output(result.obs, result.success, result.done, result.reward, result.reward_terms),
            result.object_lost,
        )

    def _terminate(self, out: TensorDict, lost: np.ndarray) -> TensorDict:
        """Worlds whose object left the table end in a terminal state: terminated, not truncated."""
        terminated = torch.from_numpy(lost).view(-1, 1).to(self.device)
        out["terminated"], out["truncated"] = terminated, out["done"] & ~terminated
        return out

    def _set_seed(self, seed: int | None) -> None:
        self.vec_env.seed(0 if seed is None else seed)
