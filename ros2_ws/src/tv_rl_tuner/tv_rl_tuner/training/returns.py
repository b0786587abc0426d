"""Deterministic evaluation returns on a fixed, seeded set of training-distribution episodes
(used by ``tv bench train`` for both our agent and Stable-Baselines3)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from tv_rl_tuner.env.environment import MU_RANGE, V0_KMH_RANGE, TorqueVectoringEnv
from tv_rl_tuner.rl.ddpg import DDPGAgent
from tv_rl_tuner.training.online import make_env

EVAL_SEED = 12_345
EVAL_EPISODES = 10


def evaluation_conditions(n: int = EVAL_EPISODES, seed: int = EVAL_SEED,
                          mu_range: tuple[float, float] = MU_RANGE,
                          v0_kmh_range: tuple[float, float] = V0_KMH_RANGE,
                          ) -> list[tuple[float, float]]:
    """``n`` fixed (μ, v0 km/h) pairs drawn by ``seed`` from a training distribution (default:
    the paper's, μ ~ U[0.4, 0.6], v0 ~ U[80, 130] km/h)."""
    rng = np.random.default_rng(seed)
    return [(float(rng.uniform(*mu_range)), float(rng.uniform(*v0_kmh_range)))
            for _ in range(n)]


def evaluate_returns(policy: Callable[[NDArray[np.float64]], NDArray[np.float64]],
                     conditions: list[tuple[float, float]] | None = None,
                     env: TorqueVectoringEnv | None = None) -> list[float]:
    """Episode returns (paper units) of a deterministic ``policy`` (SI obs → W_df) on each
    (μ, v0) condition (default: `evaluation_conditions`)."""
    env = env if env is not None else make_env()
    out = []
    for mu, v0 in conditions if conditions is not None else evaluation_conditions():
        obs, _ = env.reset(options={"mu": mu, "v0_kmh": v0})
        ret, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(policy(obs))
            ret += r
            done = term or trunc
        out.append(float(ret))
    return out


def greedy(agent: DDPGAgent) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    """The agent's deterministic policy as an SI obs → W_df function."""
    return lambda obs: agent.act(obs, explore=False)
