"""Preallocated numpy ring buffer of transitions in network units.

Each row stores ``[s (obs_dim), a (action_dim, normalised), r, s' (obs_dim), terminated,
truncated]`` as float32 in one contiguous array, so a mini-batch is one numpy fancy index and one
``torch.from_numpy``; the fields are views into that tensor. Indices are drawn uniformly *with*
replacement from the stored rows by the buffer's own seeded Generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import ArrayLike


@dataclass(frozen=True)
class Batch:
    """A mini-batch; every field is a float32 tensor of shape (B, ·); flags are 0.0 / 1.0."""

    obs: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor


class ReplayBuffer:
    """FIFO experience buffer of fixed ``capacity`` (oldest rows are overwritten)."""

    def __init__(
        self,
        capacity: int,
        obs_dim: int,
        action_dim: int,
        rng: np.random.Generator | int | None = None,
    ) -> None:
        self.capacity, self.obs_dim, self.action_dim = int(capacity), obs_dim, action_dim
        self.width = 2 * obs_dim + action_dim + 3
        # np.zeros is backed by lazily committed pages: only the rows written cost memory.
        self._data = np.zeros((self.capacity, self.width), dtype=np.float32)
        self._next = 0
        self._size = 0
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)

    def __len__(self) -> int:
        return self._size

    def add(
        self,
        obs: ArrayLike,
        action: ArrayLike,
        reward: ArrayLike,
        next_obs: ArrayLike,
        terminated: ArrayLike,
        truncated: ArrayLike,
    ) -> None:
        """Append one transition (1-D obs/action) or N transitions (leading dimension N)."""
        obs2 = np.atleast_2d(np.asarray(obs, dtype=np.float32))
        n = obs2.shape[0]
        rows = np.concatenate(
            (
                obs2,
                np.reshape(action, (n, self.action_dim)),
                np.reshape(reward, (n, 1)),
                np.reshape(next_obs, (n, self.obs_dim)),
                np.reshape(terminated, (n, 1)),
                np.reshape(truncated, (n, 1)),
            ),
            axis=1,
            dtype=np.float32,
        )
        idx = (self._next + np.arange(n)) % self.capacity
        self._data[idx] = rows
        self._next = int((self._next + n) % self.capacity)
        self._size = min(self._size + n, self.capacity)

    def sample(self, batch_size: int) -> Batch:
        """Uniformly sample ``batch_size`` stored transitions (with replacement)."""
        if self._size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = self.rng.integers(0, self._size, size=batch_size)
        return self._split(torch.from_numpy(self._data[idx]))

    def _split(self, rows: torch.Tensor) -> Batch:
        """Column views of a (B, width) tensor as a :class:`Batch`."""
        o, a = self.obs_dim, self.action_dim
        return Batch(
            obs=rows[:, :o],
            action=rows[:, o : o + a],
            reward=rows[:, o + a : o + a + 1],
            next_obs=rows[:, o + a + 1 : 2 * o + a + 1],
            terminated=rows[:, 2 * o + a + 1 : 2 * o + a + 2],
            truncated=rows[:, 2 * o + a + 2 :],
        )
