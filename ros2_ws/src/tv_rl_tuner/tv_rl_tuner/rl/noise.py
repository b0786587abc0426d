"""Ornstein–Uhlenbeck exploration noise with MATLAB ``rlOrnsteinUhlenbeckActionNoise`` semantics.

Per agent step (one call of :meth:`OUNoise.sample`), in action units (here W_df units):

1. ``x ← x + θ (μ − x) Ts + σ √Ts · N(0, 1)``  (uses the *current* σ)
2. ``σ ← max(σ (1 − decay), σ_min)``           (decay applied *after* the sample)

so the k-th sample (k = 0, 1, …) uses ``σ_k = σ_0 (1 − decay)^k`` (before the floor).
:meth:`OUNoise.reset` sets ``x ← x0`` at an episode start; σ is *not* reset and keeps decaying
across episodes. The state has shape ``(N, action_dim)`` for N parallel environments, which share
one σ: one ``sample()`` call is one agent step of all N environments.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


class OUNoise:
    """Batched OU process; all parameters in action units and seconds (see module docstring)."""

    def __init__(
        self,
        shape: tuple[int, ...],
        *,
        theta: float = 0.15,
        mu: float = 0.0,
        dt: float = 0.5,
        sigma: float = 30.0,
        sigma_decay: float = 1e-3,
        sigma_min: float = 0.0,
        x0: float = 0.0,
        rng: np.random.Generator | int | None = None,
    ) -> None:
        """``theta`` [1/s] mean attraction, ``mu`` mean, ``dt`` [s] sample time, ``sigma``
        initial standard deviation, ``sigma_decay`` per-step decay rate, ``sigma_min`` floor,
        ``x0`` reset value, ``rng`` a numpy Generator or a seed."""
        self.shape = tuple(shape)
        self.theta, self.mu, self.dt = float(theta), float(mu), float(dt)
        self.sigma = float(sigma)
        self.sigma_decay, self.sigma_min = float(sigma_decay), float(sigma_min)
        self.x0 = float(x0)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.x = np.full(self.shape, self.x0)

    def reset(self, mask: ArrayLike | None = None) -> None:
        """Reset the state to ``x0`` (all rows, or the rows where the boolean ``mask`` is set)."""
        if mask is None:
            self.x[...] = self.x0
        else:
            self.x[np.asarray(mask, dtype=bool)] = self.x0

    def sample(self) -> NDArray[np.float64]:
        """Advance one agent step and return a copy of the new state (action units)."""
        normal = self.rng.standard_normal(self.shape)
        self.x = ou_step(self.x, normal, theta=self.theta, mu=self.mu, dt=self.dt, sigma=self.sigma)
        self.sigma = max(self.sigma * (1.0 - self.sigma_decay), self.sigma_min)
        return self.x.copy()


def ou_step(
    x: NDArray[np.float64],
    normal: NDArray[np.float64],
    *,
    theta: float,
    mu: float,
    dt: float,
    sigma: float,
) -> NDArray[np.float64]:
    """One Euler–Maruyama OU step ``x + θ(μ − x)·dt + σ·√dt·normal`` (dt in s)."""
    return x + theta * (mu - x) * dt + sigma * np.sqrt(dt) * normal
