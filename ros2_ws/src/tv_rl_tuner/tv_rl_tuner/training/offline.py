"""Pure off-policy DDPG training on a fixed dataset of transitions, without the simulator.

`train_offline` — gradient steps on a dataset (``obs, action`` in W_df units, ``reward`` in paper
units, ``next_obs, terminated, truncated``; the format written by ``tv bag dataset``, read by
`load_dataset`), optionally from a checkpoint (`load_agent`); reports the critic TD loss
(`td_loss`) over the whole dataset before and after.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray

from tv_controller.observation import OBSERVATION_LAYOUTS
from tv_rl_tuner.rl.checkpoint import load_checkpoint
from tv_rl_tuner.rl.ddpg import DDPGAgent, DDPGConfig, Losses, Transition, bootstrapped_target
from tv_rl_tuner.rl.replay import ReplayBuffer
from tv_rl_tuner.training.online import default_config

#: The keys a transition dataset (.npz) must hold.
DATASET_KEYS = ("obs", "action", "reward", "next_obs", "terminated", "truncated")


@dataclass(frozen=True)
class OfflineResult:
    """Critic TD loss (0.5 · mean (Q − y)², learner reward units) over the whole dataset."""

    agent: DDPGAgent
    transitions: int
    updates: int
    td_loss_before: float
    td_loss_after: float
    wall_s: float
    interrupted: bool = False


def load_dataset(path: str | os.PathLike[str]) -> dict[str, NDArray]:
    """Arrays of a transition dataset (.npz) with `DATASET_KEYS` and its ``observation_layout``
    (0-d; ``pose`` for files without one); raises ValueError if not."""
    with np.load(path, allow_pickle=False) as data:
        missing = [k for k in DATASET_KEYS if k not in data]
        if missing:
            raise ValueError(f"{path}: dataset lacks {missing} (needs {list(DATASET_KEYS)})")
        out = {k: np.asarray(data[k]) for k in DATASET_KEYS}
        # the layout of s and s' (`tv bag dataset --observation-layout`; older files: pose)
        layout = str(data["observation_layout"]) if "observation_layout" in data else "pose"
    if layout not in OBSERVATION_LAYOUTS:
        raise ValueError(f"{path}: unknown observation_layout {layout!r}")
    n = out["obs"].shape[0]
    if n == 0:
        raise ValueError(f"{path}: dataset is empty")
    for k, v in out.items():
        if v.shape[0] != n:
            raise ValueError(f"{path}: {k} has {v.shape[0]} rows, obs has {n}")
    out["observation_layout"] = np.array(layout)
    return out


def fill_buffer(agent: DDPGAgent, data: Mapping[str, NDArray]) -> int:
    """Store every transition of ``data`` in the agent's replay buffer; returns the count."""
    return agent.store(Transition(
        obs=np.asarray(data["obs"], dtype=np.float64).reshape(-1, agent.config.obs_dim),
        action=np.asarray(data["action"], dtype=np.float64).reshape(-1, agent.config.action_dim),
        reward=np.asarray(data["reward"], dtype=np.float64).reshape(-1),
        next_obs=np.asarray(data["next_obs"], dtype=np.float64).reshape(-1, agent.config.obs_dim),
        terminated=np.asarray(data["terminated"], dtype=np.float64).reshape(-1),
        truncated=np.asarray(data["truncated"], dtype=np.float64).reshape(-1)))


def td_loss(agent: DDPGAgent, buffer: ReplayBuffer | None = None) -> float:
    """Critic TD loss ``0.5 · mean (Q(s, a) − r − γ (1 − term) Q'(s', μ'(s')))²`` over every
    transition stored in ``buffer`` (default: the agent's), without gradient."""
    buffer = buffer or agent.buffer
    rows = torch.from_numpy(buffer._data[: len(buffer)])
    batch = buffer._split(rows)
    y = bootstrapped_target(batch, agent.actor_target, agent.critic_target, agent.config.gamma)
    with torch.no_grad():
        return float(0.5 * (agent.critic(batch.obs, batch.action) - y).square().mean())


def train_offline(
    data: Mapping[str, NDArray],
    updates: int,
    config: DDPGConfig | None = None,
    seed: int = 0,
    *,
    agent: DDPGAgent | None = None,
    on_update: Callable[[int, Losses], None] | None = None,
) -> OfflineResult:
    """``updates`` gradient steps of DDPG (critic, actor, soft targets) on the dataset only.

    ``agent`` (e.g. from `load_checkpoint`) is used as is, its buffer refilled from ``data``;
    otherwise a fresh agent of ``config`` (default: `default_config`) with ``seed``. A
    KeyboardInterrupt stops early.
    """
    if agent is None:
        agent = DDPGAgent(dataclasses.replace(config or default_config(), seed=seed))
    n = fill_buffer(agent, data)
    before = td_loss(agent)
    t0 = time.perf_counter()
    done, interrupted = 0, False
    try:
        for i in range(updates):
            losses = agent.update()
            done = i + 1
            if on_update is not None:
                on_update(done, losses)
    except KeyboardInterrupt:
        interrupted = True
    wall = time.perf_counter() - t0
    return OfflineResult(agent, n, done, before, td_loss(agent), wall, interrupted)


def load_agent(path: str | os.PathLike[str]) -> DDPGAgent:
    """A full agent from a ``checkpoint.pt`` (raises `CheckpointError`)."""
    return load_checkpoint(path).agent
