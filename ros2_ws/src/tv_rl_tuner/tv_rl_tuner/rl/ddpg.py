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

The gradient step does not use autograd or ``Optimizer.step``: at batch 70 and 100 hidden units
their Python/bookkeeping overhead (~170 µs per ``Adam.step``, ~10 µs per autograd op) dominated
the arithmetic. It computes the same losses' gradients by hand (:mod:`tv_rl_tuner.rl.networks`) and
applies the same fused Adam kernel to the optimisers' own state (:class:`AdamKernel`), so
``actor_optim``/``critic_optim`` state dicts and checkpoints are unchanged. The autograd
formulation stays in the source as the documented reference
(:mod:`tv_rl_tuner.rl.reference_update`; the tests compare the two step by step). The results
may differ from it by float32 rounding (order of the backward products); on our machine they
were bit-identical (2000 updates; the 650-episode paper training).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from torch import nn

from tv_rl_tuner.env.spaces import (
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
from tv_rl_tuner.rl.networks import (
    Actor,
    Critic,
    linear_layers,
    mlp_forward,
    mlp_input_grad,
    mlp_param_grads,
)
from tv_rl_tuner.rl.noise import OUNoise
from tv_rl_tuner.rl.replay import Batch, ReplayBuffer

#: `DDPGConfig.critic_loss` values (``tv train --critic-loss``)
CRITIC_LOSSES = ("mse", "huber")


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
    # beyond the paper: start the actor at this W_df (all four entries; e.g. 100 = the manual
    # tuning): output layer U(±3e-3) and bias atanh of the action (Lillicrap et al. 2016's
    # final-layer init); None = torch's default init (the paper's behaviour)
    initial_action: float | None = None
    # beyond the paper: the critic's loss, "mse" (0.5 e², the paper's) or "huber" (0.5 e² for
    # |e| ≤ huber_delta, huber_delta (|e| − 0.5 huber_delta) beyond; e the TD error in the
    # learner's reward units)
    critic_loss: str = "mse"
    huber_delta: float = 1.0
    seed: int = 0
    flush_denormal: bool = True  # set torch.set_flush_denormal(True) at agent construction

    def __post_init__(self) -> None:
        if len(self.obs_scale) != self.obs_dim or len(self.obs_offset) != self.obs_dim:
            raise ValueError("obs_scale and obs_offset must have obs_dim entries")
        if not self.action_low < self.action_high:
            raise ValueError("action_low must be < action_high")
        if self.batch_size < 1 or self.learning_starts < 1 or self.num_envs < 1:
            raise ValueError("batch_size, learning_starts and num_envs must be >= 1")
        if self.critic_loss not in CRITIC_LOSSES:
            raise ValueError(f"critic_loss must be one of {', '.join(CRITIC_LOSSES)}, got "
                             f"{self.critic_loss!r}")
        if not (math.isfinite(self.huber_delta) and self.huber_delta > 0.0):
            raise ValueError(f"huber_delta must be a finite number > 0, got {self.huber_delta}")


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


def start_actor_at(actor: Actor, w_df: float, low: float, high: float) -> None:
    """Make ``actor`` start near the constant action ``w_df`` (W_df units, in (low, high)):
    output-layer weights U(±3e-3), bias atanh of the normalised action."""
    a = (float(w_df) - 0.5 * (low + high)) / (0.5 * (high - low))
    if not -1.0 < a < 1.0:
        raise ValueError(f"initial_action must lie inside ({low}, {high}), got {w_df}")
    last = actor.net[-1]
    with torch.no_grad():
        last.weight.uniform_(-3e-3, 3e-3)
        last.bias.fill_(float(np.arctanh(a)))


def configure_torch(num_threads: int = 1, flush_denormal: bool = True) -> None:
    """Recommended torch settings for these tiny networks: 1 intra-op thread, flush-to-zero."""
    torch.set_num_threads(num_threads)
    torch.set_flush_denormal(flush_denormal)


def mean_item(x: torch.Tensor) -> float:
    """``x.mean().item()`` of a float32 tensor, bit for bit, one torch op cheaper.

    ATen's CPU mean is ``sum().div_(n)`` in float32; the float64 quotient of the float32 sum,
    rounded to float32, is that same correctly rounded float32 quotient.
    """
    return float(np.float32(x.sum().item() / x.numel()))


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


class AdamKernel:
    """``optim.step()`` of a fused ``torch.optim.Adam`` for explicit gradients, minus its overhead.

    :meth:`step` runs what ``Adam(fused=True).step()`` runs for every param group (step counters
    += 1, then ``torch._fused_adam_`` with the group's lr, betas, eps and weight_decay, read from
    ``optim.param_groups`` at each call) on the optimiser's own ``optim.state`` tensors, created
    lazily as Adam creates them. ``optim.state_dict()``/``load_state_dict()`` therefore work as
    before. Gradients are passed in ``params`` order instead of being read from ``p.grad``.
    """

    def __init__(self, optim: torch.optim.Adam, params: Sequence[torch.Tensor]) -> None:
        self.optim = optim
        self._one = torch.ones((), dtype=torch.float32)  # step += 1 (a tensor: ~4x faster on CPU)
        position = {id(p): i for i, p in enumerate(params)}
        # Param groups are replaced by load_state_dict, their params lists (and order) are not.
        self._index = [[position[id(p)] for p in g["params"]] for g in optim.param_groups]
        self._lists: tuple[Any, ...] | None = None  # the state tensors' lists, see _state_lists

    def step(self, grads: Sequence[torch.Tensor]) -> None:
        """One Adam step with ``grads[i]`` the gradient of ``params[i]``."""
        groups = self.optim.param_groups
        all_steps, ones, per_group = self._state_lists()
        torch._foreach_add_(all_steps, ones)
        for group, index, (steps, exp_avgs, exp_avg_sqs) in zip(
            groups, self._index, per_group, strict=True
        ):
            _check_plain_fused_adam(group)
            beta1, beta2 = group["betas"]
            torch._fused_adam_(
                group["params"],
                [grads[i] for i in index],
                exp_avgs,
                exp_avg_sqs,
                [],
                steps,
                amsgrad=False,
                lr=group["lr"],
                beta1=beta1,
                beta2=beta2,
                weight_decay=group["weight_decay"],
                eps=group["eps"],
                maximize=False,
            )

    def _state_lists(self) -> tuple[Any, ...]:
        """(every step counter, as many ones, per group (steps, exp_avgs, exp_avg_sqs)): the
        lists of ``optim.state``'s tensors, built once per state object (``load_state_dict``
        replaces it; the fused kernel updates the tensors in place)."""
        state = self.optim.state
        if self._lists is None or self._lists[0] is not state:
            per_group = []
            for group in self.optim.param_groups:
                states = [self._state(p) for p in group["params"]]
                per_group.append(tuple([s[k] for s in states]
                                       for k in ("step", "exp_avg", "exp_avg_sq")))
            all_steps = [step for steps, _, _ in per_group for step in steps]
            self._lists = (state, all_steps, [self._one] * len(all_steps), per_group)
        return self._lists[1:]

    def _state(self, p: torch.Tensor) -> dict[str, torch.Tensor]:
        """Adam's state of ``p``, initialised as ``Adam._init_group`` does for fused Adam."""
        state = self.optim.state[p]
        if not state:
            state["step"] = torch.zeros((), dtype=torch.float32, device=p.device)
            state["exp_avg"] = torch.zeros_like(p, memory_format=torch.preserve_format)
            state["exp_avg_sq"] = torch.zeros_like(p, memory_format=torch.preserve_format)
        return state


def _check_plain_fused_adam(group: dict[str, Any]) -> None:
    """Refuse Adam variants :class:`AdamKernel` does not implement (as :func:`make_adam` builds)."""
    unsupported = ("amsgrad", "maximize", "capturable", "differentiable", "decoupled_weight_decay")
    if not group["fused"] or any(group.get(flag, False) for flag in unsupported):
        raise ValueError("AdamKernel supports only plain Adam(fused=True) param groups")


class ActorPolicy:
    """Greedy deployment policy: SI observation(s) → W_df entries, from an actor and its config."""

    def __init__(self, actor: Actor, config: DDPGConfig) -> None:
        self.actor, self.config = actor, config
        self._layers = linear_layers(actor.net)  # = actor(x) without nn.Module call overhead
        self._obs_scale = np.asarray(config.obs_scale, dtype=np.float64)
        self._obs_offset = np.asarray(config.obs_offset, dtype=np.float64)

    def normalised(self, obs: ArrayLike) -> NDArray[np.float64]:
        """Actor output in [-1, 1] for SI observation(s) of shape (obs_dim,) or (N, obs_dim)."""
        x = torch.from_numpy(scale_observation(obs, self._obs_scale, self._obs_offset))
        with torch.no_grad():  # = Actor.forward on the rows of x
            action = mlp_forward(self._layers, x.reshape(-1, x.shape[-1]))[-1].tanh_()
        return action.reshape(*x.shape[:-1], -1).numpy().astype(np.float64)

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
            if c.initial_action is not None:
                start_actor_at(self.actor, c.initial_action, c.action_low, c.action_high)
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
        # Live (weight, bias) lists for the hand-written passes; load_state_dict copies in place.
        self._actor_layers = linear_layers(self.actor.net)
        self._critic_layers = linear_layers(self.critic.net)
        self._actor_target_layers = linear_layers(self.actor_target.net)
        self._critic_target_layers = linear_layers(self.critic_target.net)
        self._actor_adam = AdamKernel(self.actor_optim, list(self.actor.parameters()))
        self._critic_adam = AdamKernel(self.critic_optim, list(self.critic.parameters()))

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
            # = clip_weights (np.clip), without its Python overhead
            weights = np.minimum(np.maximum(weights + self.noise.sample(), c.action_low),
                                 c.action_high)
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
        with torch.no_grad():
            critic_loss = self._critic_step(batch)
            actor_loss = self._actor_step(batch.obs)
            soft_update(self._target_params, self._online_params, self.config.tau)
        self.updates += 1
        return Losses(critic_loss, actor_loss)

    def _target(self, batch: Batch) -> torch.Tensor:
        """TD target (B, 1) from the target networks (= :func:`bootstrapped_target`)."""
        next_action = mlp_forward(self._actor_target_layers, batch.next_obs)[-1].tanh_()
        next_x = torch.cat((batch.next_obs, next_action), dim=1)
        next_q = mlp_forward(self._critic_target_layers, next_x)[-1]
        return td_target(batch.reward, batch.terminated, next_q, self.config.gamma)

    def _critic_step(self, batch: Batch) -> float:
        """Adam step on the critic loss ``0.5 · mean (Q(s, a) − y)²`` (``critic_loss`` "mse"), or
        on the mean Huber loss of Q − y with ``huber_delta`` ("huber")."""
        y = self._target(batch)
        activations = mlp_forward(self._critic_layers, torch.cat((batch.obs, batch.action), 1))
        error = activations[-1] - y
        if self.config.critic_loss == "huber":
            d = self.config.huber_delta
            clipped = error.clamp(-d, d)
            # d loss / d Q = clip(Q − y, ±δ) / B; loss = mean(δ·|e| − 0.5 δ²) beyond δ
            self._critic_adam.step(
                mlp_param_grads(self._critic_layers, activations, clipped * (1.0 / len(error))))
            return mean_item(clipped * (error - 0.5 * clipped))
        # d loss / d Q = (Q − y) / B
        self._critic_adam.step(
            mlp_param_grads(self._critic_layers, activations, error * (1.0 / len(error)))
        )
        return 0.5 * mean_item(error.square())

    def _actor_step(self, obs: torch.Tensor) -> float:
        """Adam step on ``−mean Q(s, μ(s))`` (the updated critic); only the actor is changed."""
        actor_activations = mlp_forward(self._actor_layers, obs)
        action = actor_activations[-1].tanh()
        critic_activations = mlp_forward(self._critic_layers, torch.cat((obs, action), 1))
        q = critic_activations[-1]
        grad_q = torch.full_like(q, -1.0 / len(q))  # d loss / d Q
        grad_action = mlp_input_grad(self._critic_layers, critic_activations, grad_q)
        grad_action = grad_action[:, obs.shape[1] :]
        grad_pre_tanh = torch.ops.aten.tanh_backward(grad_action, action)  # · (1 − μ²)
        self._actor_adam.step(mlp_param_grads(self._actor_layers, actor_activations, grad_pre_tanh))
        return -mean_item(q)
