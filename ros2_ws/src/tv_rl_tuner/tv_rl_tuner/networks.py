"""Actor and critic networks of the paper (Table II): 2 hidden layers × 100 ReLU.

Both work in *network units*: scaled observations (see :mod:`tv_rl_tuner.scaling`) and
normalised actions in [-1, 1]. The critic's action input is that normalised action, not W_df.
"""

from __future__ import annotations

import torch
from torch import nn


def mlp(n_in: int, hidden: int, n_out: int) -> nn.Sequential:
    """``n_in → hidden → ReLU → hidden → ReLU → n_out`` (linear output)."""
    return nn.Sequential(
        nn.Linear(n_in, hidden),
        nn.ReLU(),
        nn.Linear(hidden, hidden),
        nn.ReLU(),
        nn.Linear(hidden, n_out),
    )


class Actor(nn.Module):
    """Deterministic policy μ(s): scaled obs (B, obs_dim) → normalised action (B, action_dim)."""

    def __init__(self, obs_dim: int, action_dim: int, hidden: int = 100) -> None:
        super().__init__()
        self.net = mlp(obs_dim, hidden, action_dim)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(obs))


class Critic(nn.Module):
    """Action value Q(s, a): concat(scaled obs, normalised action) → (B, 1), linear output."""

    def __init__(self, obs_dim: int, action_dim: int, hidden: int = 100) -> None:
        super().__init__()
        self.net = mlp(obs_dim + action_dim, hidden, 1)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat((obs, action), dim=-1))
