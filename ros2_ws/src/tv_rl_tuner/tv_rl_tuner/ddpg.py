"""DDPG (Lillicrap et al. 2016) with the paper's hyperparameters and MATLAB rlDDPGAgent semantics.

Units at the agent's boundary are physical: ``act`` takes observations in SI units and returns
W_df entries in [40, 1000]; ``observe`` takes the W_df action that was applied and the reward in
paper units. Inside, the networks see scaled observations, normalised actions in [-1, 1] and
rewards multiplied by ``DDPGConfig.reward_scale`` (1.0 = paper units).

One agent step (one ``observe`` of one transition per environment) is followed by one gradient
step per stored transition once the buffer holds ``learning_starts`` (= batch size) transitions.
A gradient step is: critic step on the TD loss, actor step on −Q(s, μ(s)), then the soft target
update θ' ← (1 − τ) θ' + τ θ, as in MATLAB.

Performance: these networks are tiny, so thread start-up costs more than it saves; call
``torch.set_num_threads(1)`` (see :func:`configure_torch`) before training. Weight decay drives
unused weights towards zero, into float32 subnormals, which made updates about 4× slower
after ~1500 of them in our measurements; the agent therefore enables flush-to-zero
(``torch.set_flush_denormal(True)``, a per-thread CPU flag that also affects numpy in that
thread) at construction unless ``DDPGConfig.flush_denormal`` is False. Same ``seed`` and same
thread count give bit-identical results.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from torch import nn

from .networks import Actor, Critic
from .noise import OUNoise
from .replay import Batch, ReplayBuffer
from .scaling import (
    ACTION_DIM,
    OBS_DIM,
    OBS_OFFSET,
    OBS_SCALE,
    W_MAX,
    W_MIN,
    action_to_weights,
    clip_weights,
    scale_observation,
    weights_to_action,
)


@dataclass(frozen=True)
class DDPGConfig:
    """All DDPG hyperparameters; the defaults are the paper's (Table II) and SPEC §5."""

    obs_dim: int = OBS_DIM
    action_dim: int = ACTION_DIM
    hidden: int = 100
    gamma: float = 0.99
    tau: float = 1e-3
    critic_lr: float = 1e-3
    actor_lr: float = 1e-4
    weight_decay: float = 1e-4  # L2 on weights only (MATLAB WeightL2Factor 1, BiasL2Factor 0)
    batch_size: int = 70
    buffer_size: int = 1_000_000
    learning_starts: int = 70  # first gradient step once this many transitions are stored
    reward_scale: float = 1.0  # learner sees reward * reward_scale; callers report paper units
    action_low: float = W_MIN
    action_high: float = W_MAX
    obs_scale: tuple[float, ...] = OBS_SCALE
    obs_offset: tuple[float, ...] = OBS_OFFSET
    noise_theta: float = 0.15  # 1/s
    noise_mu: float = 0.0  # action units
    noise_dt: float = 0.5  # s, agent period Ts
    noise_sigma: float = 30.0  # action units (W_df), initial standard deviation
    noise_sigma_decay: float = 1e-3  # per agent step
    noise_sigma_min: float = 0.0
    num_envs: int = 1  # rows of the noise state (parallel environments)
    seed: int = 0
    flush_denormal: bool = True  # set torch.set_flush_denormal(True) at agent construction

    def __post_init__(self) -> None:
        if len(self.obs_scale) != self.obs_dim or len(self.obs_offset) != self.obs_dim:
            raise ValueError("obs_scale and obs_offset must have obs_dim entries")
        if not self.action_low < self.action_high:
            raise ValueError("action_low must be < action_high")
        if self.batch_size < 1 or self.learning_starts < 1 or self.num_envs < 1:
            raise ValueError("batch_size, learning_starts and num_envs must be >= 1")


@dataclass(frozen=True)
class Transition:
    """One agent step of one (1-D fields) or N environments (leading dimension N).

    ``obs``/``next_obs`` in SI units, ``action`` the applied W_df entries, ``reward`` in paper
    units, ``terminated`` (episode ended, no bootstrap) and ``truncated`` (time limit, bootstrap).
    """

    obs: ArrayLike
    action: ArrayLike
    reward: ArrayLike
    next_obs: ArrayLike
    terminated: ArrayLike
    truncated: ArrayLike


class Losses(NamedTuple):
    """Losses of one gradient step (learner reward units)."""

    critic: float  # 0.5 · mean (Q(s, a) − y)²
    actor: float  # −mean Q(s, μ(s))


def configure_torch(num_threads: int = 1, flush_denormal: bool = True) -> None:
    """Recommended torch settings for these tiny networks: 1 intra-op thread, flush-to-zero."""
    torch.set_num_threads(num_threads)
    torch.set_flush_denormal(flush_denormal)


def td_target(
    reward: torch.Tensor, terminated: torch.Tensor, next_q: torch.Tensor, gamma: float
) -> torch.Tensor:
    """``y = r + γ (1 − terminated) Q'(s', μ'(s'))``: truncation bootstraps, termination not."""
    return reward + gamma * (1.0 - terminated) * next_q


def bootstrapped_target(
    batch: Batch, actor_target: nn.Module, critic_target: nn.Module, gamma: float
) -> torch.Tensor:
    """TD target (B, 1) of ``batch`` from the target networks, without gradient."""
    with torch.no_grad():
        next_q = critic_target(batch.next_obs, actor_target(batch.next_obs))
        return td_target(batch.reward, batch.terminated, next_q, gamma)


def soft_update(target: Iterable[torch.Tensor], online: Iterable[torch.Tensor], tau: float) -> None:
    """In place ``θ' ← θ' + τ (θ − θ') = (1 − τ) θ' + τ θ`` for matching parameter lists."""
    with torch.no_grad():
        torch._foreach_lerp_(list(target), list(online), tau)


def make_adam(module: nn.Module, lr: float, weight_decay: float) -> torch.optim.Adam:
    """Adam with L2 ``weight_decay`` on weight matrices and none on biases (as MATLAB)."""
    decay = [p for name, p in module.named_parameters() if not name.endswith("bias")]
    no_decay = [p for name, p in module.named_parameters() if name.endswith("bias")]
    groups = [
        {"params": decay, "weight_decay": weight_decay},
        {"params": no_decay, "weight_decay": 0.0},
    ]
    return torch.optim.Adam(groups, lr=lr, fused=True)  # fused: ~4x less overhead on CPU


class ActorPolicy:
    """Greedy deployment policy: SI observation(s) → W_df entries, from an actor and its config."""

    def __init__(self, actor: Actor, config: DDPGConfig) -> None:
        self.actor, self.config = actor, config

    def normalised(self, obs: ArrayLike) -> NDArray[np.float64]:
        """Actor output in [-1, 1] for SI observation(s) of shape (obs_dim,) or (N, obs_dim)."""
        c = self.config
        x = torch.from_numpy(scale_observation(obs, c.obs_scale, c.obs_offset))
        with torch.no_grad():
            return self.actor(x).numpy().astype(np.float64)

    def __call__(self, obs: ArrayLike) -> NDArray[np.float64]:
        """W_df entries in [action_low, action_high], same leading shape as ``obs``."""
        return action_to_weights(
            self.normalised(obs), self.config.action_low, self.config.action_high
        )


AGENT_STATE_KEYS = (
    "actor",
    "critic",
    "actor_target",
    "critic_target",
    "actor_optim",
    "critic_optim",
)


class DDPGAgent:
    """DDPG learner with OU exploration and a replay buffer; see the module docstring."""

    def __init__(self, config: DDPGConfig | None = None) -> None:
        self.config = c = config or DDPGConfig()
        if c.flush_denormal:
            torch.set_flush_denormal(True)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(c.seed)
            self.actor = Actor(c.obs_dim, c.action_dim, c.hidden)
            self.critic = Critic(c.obs_dim, c.action_dim, c.hidden)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_optim = make_adam(self.actor, c.actor_lr, c.weight_decay)
        self.critic_optim = make_adam(self.critic, c.critic_lr, c.weight_decay)
        self.policy = ActorPolicy(self.actor, c)
        noise_seed, replay_seed = np.random.SeedSequence(c.seed).spawn(2)
        self.noise = OUNoise(
            (c.num_envs, c.action_dim),
            theta=c.noise_theta,
            mu=c.noise_mu,
            dt=c.noise_dt,
            sigma=c.noise_sigma,
            sigma_decay=c.noise_sigma_decay,
            sigma_min=c.noise_sigma_min,
            rng=np.random.default_rng(noise_seed),
        )
        self.buffer = ReplayBuffer(
            c.buffer_size, c.obs_dim, c.action_dim, np.random.default_rng(replay_seed)
        )
        self.agent_steps = 0  # transitions observed
        self.updates = 0  # gradient steps taken
        self._target_params = [*self.actor_target.parameters(), *self.critic_target.parameters()]
        self._online_params = [*self.actor.parameters(), *self.critic.parameters()]
        self._actor_params = list(self.actor.parameters())

    def state_dict(self) -> dict[str, Any]:
        """Networks, targets and optimisers (torch state dicts) plus a ``progress`` dict."""
        state: dict[str, Any] = {key: getattr(self, key).state_dict() for key in AGENT_STATE_KEYS}
        state["progress"] = {
            "agent_steps": self.agent_steps,
            "updates": self.updates,
            "noise_sigma": float(self.noise.sigma),
        }
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Inverse of :meth:`state_dict` (the replay buffer and RNG states are not included)."""
        for key in AGENT_STATE_KEYS:
            getattr(self, key).load_state_dict(state[key])
        self.load_progress(state.get("progress", {}))

    def load_progress(self, progress: dict[str, Any]) -> None:
        """Restore the step counters and the current noise σ."""
        self.agent_steps = int(progress.get("agent_steps", 0))
        self.updates = int(progress.get("updates", 0))
        self.noise.sigma = float(progress.get("noise_sigma", self.config.noise_sigma))

    def act(self, obs: ArrayLike, explore: bool) -> NDArray[np.float64]:
        """W_df entries for SI observation(s) (obs_dim,) or (num_envs, obs_dim).

        With ``explore`` the OU noise (one agent step, σ then decays) is added in W_df units
        and the result clipped to the bounds; without it the action is the greedy μ(s).
        """
        c = self.config
        obs = np.asarray(obs, dtype=np.float64)
        weights = self.policy(np.atleast_2d(obs))
        if explore:
            if weights.shape != self.noise.shape:
                raise ValueError(f"act: expected {self.noise.shape[0]} observations for noise")
            weights = clip_weights(weights + self.noise.sample(), c.action_low, c.action_high)
        return weights[0] if obs.ndim == 1 else weights

    def reset_noise(self, mask: ArrayLike | None = None) -> None:
        """Reset the OU state at episode start (all environments or those in ``mask``)."""
        self.noise.reset(mask)

    def observe(self, transition: Transition) -> Losses | None:
        """Store the transition(s), then one gradient step per stored transition once the
        buffer holds ``learning_starts`` transitions. Returns the mean losses, or None."""
        n = self.store(transition)
        if len(self.buffer) < self.config.learning_starts:
            return None
        losses = [self.update() for _ in range(n)]
        return losses[0] if n == 1 else Losses(*np.mean(np.asarray(losses), axis=0).tolist())

    def store(self, t: Transition) -> int:
        """Convert a transition to network units, add it to the buffer; returns its row count."""
        c = self.config
        obs = scale_observation(t.obs, c.obs_scale, c.obs_offset)
        action = weights_to_action(
            clip_weights(t.action, c.action_low, c.action_high), c.action_low, c.action_high
        )
        reward = np.asarray(t.reward, dtype=np.float64) * c.reward_scale
        next_obs = scale_observation(t.next_obs, c.obs_scale, c.obs_offset)
        self.buffer.add(obs, action, reward, next_obs, t.terminated, t.truncated)
        n = np.atleast_2d(obs).shape[0]
        self.agent_steps += n
        return n

    def update(self) -> Losses:
        """One gradient step on a sampled mini-batch: critic, actor, then soft target update."""
        batch = self.buffer.sample(self.config.batch_size)
        critic_loss = self._critic_step(batch)
        actor_loss = self._actor_step(batch.obs)
        soft_update(self._target_params, self._online_params, self.config.tau)
        self.updates += 1
        return Losses(critic_loss, actor_loss)

    def _critic_step(self, batch: Batch) -> float:
        """Adam step on the critic loss ``0.5 · mean (Q(s, a) − y)²``."""
        y = bootstrapped_target(batch, self.actor_target, self.critic_target, self.config.gamma)
        loss = 0.5 * (self.critic(batch.obs, batch.action) - y).square().mean()
        self.critic_optim.zero_grad()
        loss.backward()
        self.critic_optim.step()
        return loss.item()

    def _actor_step(self, obs: torch.Tensor) -> float:
        """Adam step on ``−mean Q(s, μ(s))``; gradients flow to the actor parameters only."""
        loss = -self.critic(obs, self.actor(obs)).mean()
        self.actor_optim.zero_grad()
        loss.backward(inputs=self._actor_params)
        self.actor_optim.step()
        return loss.item()
