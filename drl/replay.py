"""The replay buffer of the lean DDPG: one float32 row per transition, written an episode at a time.

A row is ``[s | a | r | done | s']`` (``obs_dim + act_dim + 2 + obs_dim`` values), so a minibatch is
one ``index_select`` and its parts are column views. The storage is a NumPy array shared with a
torch tensor (no copies between them); when full, the oldest transitions are overwritten, as in
Stable-Baselines3's ``ReplayBuffer``.
"""

from __future__ import annotations

import numpy as np
import torch


class ReplayBuffer:
    """Transitions ``(s, a, r, done, s')`` of up to ``capacity`` steps.

    Parameters
    ----------
    capacity : int   transitions kept (the oldest are overwritten first)
    obs_dim, act_dim : int
    """

    def __init__(self, capacity: int, obs_dim: int, act_dim: int) -> None:
        self.capacity, self.obs_dim, self.act_dim = capacity, obs_dim, act_dim
        self.rows = np.zeros((capacity, 2 * obs_dim + act_dim + 2), dtype=np.float32)
        self.table = torch.from_numpy(self.rows)
        self.size = self.pos = 0

    def add_episode(
        self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, terminated: bool
    ) -> None:
        """Store the ``n`` transitions of one episode: ``obs (n+1, obs_dim)``, ``actions (n, act_dim)``, ``rewards (n,)``.

        Transition ``k`` goes from ``obs[k]`` to ``obs[k+1]``; only the last one can be terminal.
        """
        n, o, a = len(actions), self.obs_dim, self.act_dim
        rows = (self.pos + np.arange(n)) % self.capacity
        block = np.empty((n, self.rows.shape[1]), dtype=np.float32)
        block[:, :o] = obs[:-1]
        block[:, o : o + a] = actions
        block[:, o + a] = rewards
        block[:, o + a + 1] = 0.0
        block[-1, o + a + 1] = float(terminated)
        block[:, o + a + 2 :] = obs[1:]
        self.rows[rows] = block
        self.pos = int((self.pos + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def gather(self, index: torch.Tensor) -> torch.Tensor:
        """A copy of the rows ``index`` (one ``index_select``; the lean agent gathers an episode's minibatches at once)."""
        return self.table.index_select(0, index)

    def sample(self, index: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """The minibatch of rows ``index`` as views ``(s, a, r, done, s', s_a)``; ``s_a = [s | a]`` is the critic's input."""
        return self.split(self.gather(index))

    def split(self, batch: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Gathered rows as column views ``(s, a, r, done, s', s_a)``."""
        o, a = self.obs_dim, self.act_dim
        return (
            batch[:, :o],
            batch[:, o : o + a],
            batch[:, o + a : o + a + 1],
            batch[:, o + a + 1 : o + a + 2],
            batch[:, o + a + 2 :],
            batch[:, : o + a],
        )
