"""The DDPG gradient step written plainly with autograd and ``torch.optim`` (the reference).

`DDPGAgent.update` computes the same step by hand (explicit backward products in
:mod:`tv_rl_tuner.rl.networks`, the fused Adam kernel applied through
:class:`tv_rl_tuner.rl.ddpg.AdamKernel`) because, at batch 70 and 100 hidden units, autograd's
and ``Optimizer.step``'s bookkeeping cost more than the arithmetic. This module keeps the
textbook formulation next to it as the documented semantics the fast update must reproduce
(``tests/tv_rl_tuner/test_ddpg.py`` compares the two step by step). It is not used in training.

One step on a mini-batch ``(s, a, r, s', terminated)`` sampled from the agent's buffer:

1. critic: ``L_Q = 0.5 · mean (Q(s, a) − y)²`` (``critic_loss`` "huber": torch's
   ``huber_loss`` with ``huber_delta``) with ``y = r + γ (1 − terminated) Q'(s', μ'(s'))``
   from the target networks (`bootstrapped_target`, no gradient); one Adam step of
   ``critic_optim`` (L2 on the weights, none on the biases: `make_adam`);
2. actor: ``L_μ = −mean Q(s, μ(s))`` through the *updated* critic, gradients to the actor's
   parameters only; one Adam step of ``actor_optim``;
3. soft target update ``θ' ← (1 − τ) θ' + τ θ`` of both target networks (`soft_update`).
"""

from __future__ import annotations

import torch

from tv_rl_tuner.rl.ddpg import DDPGAgent, Losses, bootstrapped_target, soft_update


def reference_update(agent: DDPGAgent) -> Losses:
    """One gradient step of ``agent`` (critic, actor, soft targets) with autograd and
    ``Optimizer.step``; it draws its mini-batch from ``agent.buffer`` as `DDPGAgent.update`
    does, so an agent and its deep copy take the same step. Returns the losses (learner reward
    units)."""
    c = agent.config
    batch = agent.buffer.sample(c.batch_size)
    y = bootstrapped_target(batch, agent.actor_target, agent.critic_target, c.gamma)
    q = agent.critic(batch.obs, batch.action)
    if c.critic_loss == "huber":
        critic_loss = torch.nn.functional.huber_loss(q, y, delta=c.huber_delta)
    else:
        critic_loss = 0.5 * (q - y).square().mean()
    agent.critic_optim.zero_grad()
    critic_loss.backward()
    agent.critic_optim.step()
    actor_loss = -agent.critic(batch.obs, agent.actor(batch.obs)).mean()
    agent.actor_optim.zero_grad()
    actor_loss.backward(inputs=list(agent.actor.parameters()))
    agent.actor_optim.step()
    soft_update(
        [*agent.actor_target.parameters(), *agent.critic_target.parameters()],
        [*agent.actor.parameters(), *agent.critic.parameters()],
        c.tau,
    )
    agent.updates += 1
    return Losses(critic_loss.item(), actor_loss.item())
