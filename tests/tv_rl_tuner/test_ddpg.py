"""DDPG core: TD target, soft update, wiring, determinism and a learning test."""

import copy

import numpy as np
import pytest
import torch

from tv_rl_tuner.env.spaces import OBS_SCALE, W_MAX, W_MIN, weights_to_action
from tv_rl_tuner.rl.ddpg import (
    AdamKernel,
    DDPGAgent,
    DDPGConfig,
    Transition,
    bootstrapped_target,
    make_adam,
    mean_item,
    soft_update,
    td_target,
)
from tv_rl_tuner.rl.networks import (
    Actor,
    Critic,
    linear_layers,
    mlp_forward,
    mlp_input_grad,
    mlp_param_grads,
)
from tv_rl_tuner.rl.reference_update import reference_update
from tv_rl_tuner.rl.replay import Batch, ReplayBuffer


def synthetic_obs(rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    shape = (9,) if n is None else (n, 9)
    return rng.standard_normal(shape) * np.array(OBS_SCALE)


# --- TD target -------------------------------------------------------------------------------


def known_critic() -> Critic:
    """Q(s, a) = relu(s_0) + 0.5 for obs_dim 2, action_dim 1, hidden 3."""
    critic = Critic(obs_dim=2, action_dim=1, hidden=3)
    first, second, out = critic.net[0], critic.net[2], critic.net[4]
    with torch.no_grad():
        for layer in (first, second, out):
            layer.weight.zero_()
            layer.bias.zero_()
        first.weight[0, 0] = 1.0
        second.weight.copy_(torch.eye(3))
        out.weight[0, 0] = 1.0
        out.bias.fill_(0.5)
    return critic


def test_td_target_terminated_is_reward_truncated_bootstraps():
    col = lambda *v: torch.tensor(v, dtype=torch.float32).unsqueeze(1)  # noqa: E731
    batch = Batch(
        obs=torch.zeros(4, 2),
        action=torch.zeros(4, 1),
        reward=col(1.0, -2.0, 3.0, 4.0),
        next_obs=torch.tensor([[2.0, 9.0], [3.0, 9.0], [-1.0, 9.0], [5.0, 0.0]]),
        terminated=col(1.0, 0.0, 0.0, 1.0),
        truncated=col(0.0, 1.0, 0.0, 1.0),
    )
    y = bootstrapped_target(batch, Actor(2, 1, hidden=3), known_critic(), gamma=0.9)
    # Q'(s') = relu(s'_0) + 0.5 = 2.5, 3.5, 0.5, 5.5
    expected = col(1.0, -2.0 + 0.9 * 3.5, 3.0 + 0.9 * 0.5, 4.0)
    torch.testing.assert_close(y, expected)
    assert not y.requires_grad


def test_td_target_formula():
    r, term, q = torch.tensor([1.0, 1.0]), torch.tensor([0.0, 1.0]), torch.tensor([10.0, 10.0])
    torch.testing.assert_close(td_target(r, term, q, 0.99), torch.tensor([10.9, 1.0]))


def test_agent_critic_loss_uses_terminated_column():
    """The agent's critic loss equals 0.5·mean(Q − y)² with y built from the terminated flags."""
    cfg = DDPGConfig(seed=1, batch_size=32, learning_starts=10_000, buffer_size=1000)
    agent = DDPGAgent(cfg)
    rng = np.random.default_rng(0)
    for i in range(64):
        obs = synthetic_obs(rng)
        term, trunc = i % 2 == 0, i % 2 == 1
        agent.observe(Transition(obs, agent.act(obs, True), rng.normal(), 5 * obs, term, trunc))
    twin = copy.deepcopy(agent)
    batch = twin.buffer.sample(cfg.batch_size)  # the batch agent.update() will draw
    assert batch.terminated.sum() > 0 and batch.truncated.sum() > 0
    torch.testing.assert_close(batch.terminated + batch.truncated, torch.ones(32, 1))
    with torch.no_grad():
        next_q = twin.critic_target(batch.next_obs, twin.actor_target(batch.next_obs))
        y = batch.reward + cfg.gamma * (1 - batch.terminated) * next_q
        expected = 0.5 * (twin.critic(batch.obs, batch.action) - y).square().mean()
    assert agent.update().critic == pytest.approx(expected.item(), rel=1e-5)


# --- soft update -----------------------------------------------------------------------------


def test_soft_update_is_tau_mix():
    gen = torch.Generator().manual_seed(0)
    target = [torch.randn(5, 3, generator=gen), torch.randn(7, generator=gen)]
    online = [torch.randn(5, 3, generator=gen), torch.randn(7, generator=gen)]
    expected = [(1 - 0.01) * t + 0.01 * o for t, o in zip(target, online, strict=True)]
    soft_update(target, online, 0.01)
    for got, want in zip(target, expected, strict=True):
        torch.testing.assert_close(got, want, rtol=1e-6, atol=1e-7)


def test_agent_update_soft_updates_targets_after_the_steps():
    agent = filled_agent(seed=0, n=80)
    old = [p.clone() for p in agent.critic_target.parameters()]
    agent.update()
    tau = agent.config.tau
    for t, o, p in zip(
        agent.critic_target.parameters(), old, agent.critic.parameters(), strict=True
    ):
        torch.testing.assert_close(t, (1 - tau) * o + tau * p, rtol=1e-6, atol=1e-7)


# --- agent wiring ----------------------------------------------------------------------------


def filled_agent(seed: int, n: int, reward_sd: float = 1.0, **cfg) -> DDPGAgent:
    agent = DDPGAgent(DDPGConfig(seed=seed, buffer_size=10_000, learning_starts=10**9, **cfg))
    rng = np.random.default_rng(123)
    for _ in range(n):
        obs = synthetic_obs(rng)
        agent.observe(Transition(obs, agent.act(obs, True), reward_sd * rng.normal(), obs, False,
                                 False))
    return agent


def test_first_update_once_batch_size_transitions_exist():
    agent = DDPGAgent(DDPGConfig(buffer_size=1000))
    rng = np.random.default_rng(0)
    results = []
    for _ in range(75):
        obs = synthetic_obs(rng)
        results.append(agent.observe(Transition(obs, agent.act(obs, True), 0.0, obs, 0, 0)))
    assert all(r is None for r in results[:69]) and all(r is not None for r in results[69:])
    assert agent.updates == 6 and agent.agent_steps == 75


def test_vectorised_observe_does_one_update_per_transition():
    agent = DDPGAgent(DDPGConfig(buffer_size=1000, num_envs=8, learning_starts=16))
    rng = np.random.default_rng(0)
    for _ in range(3):
        obs = synthetic_obs(rng, 8)
        act = agent.act(obs, explore=True)
        assert act.shape == (8, 4)
        agent.observe(Transition(obs, act, np.zeros(8), obs, np.zeros(8), np.zeros(8)))
    assert len(agent.buffer) == 24 and agent.updates == 16


def test_explore_adds_clipped_noise_and_greedy_is_deterministic():
    agent = DDPGAgent(DDPGConfig(buffer_size=10, noise_sigma=5000.0))
    obs = synthetic_obs(np.random.default_rng(0))
    greedy = agent.act(obs, explore=False)
    assert greedy.shape == (4,)
    np.testing.assert_array_equal(greedy, agent.act(obs, explore=False))
    noisy = np.stack([agent.act(obs, explore=True) for _ in range(50)])
    assert noisy.min() == W_MIN and noisy.max() == W_MAX
    assert agent.noise.sigma == pytest.approx(5000.0 * (1 - 1e-3) ** 50)


def test_replay_ring_buffer_overwrites_oldest():
    buf = ReplayBuffer(capacity=5, obs_dim=1, action_dim=1, rng=0)
    for i in range(7):
        buf.add([i], [0.0], float(i), [i + 1], False, i == 6)
    assert len(buf) == 5
    batch = buf.sample(200)
    assert set(batch.reward.flatten().tolist()) == {2.0, 3.0, 4.0, 5.0, 6.0}
    torch.testing.assert_close(batch.next_obs, batch.obs + 1)
    torch.testing.assert_close(batch.truncated, (batch.reward == 6.0).float())


# --- determinism -----------------------------------------------------------------------------


def run_updates(seed: int, steps: int = 269) -> tuple[list, dict]:
    """``steps`` agent steps on synthetic transitions → 200 gradient steps' losses and weights."""
    agent = DDPGAgent(DDPGConfig(seed=seed, buffer_size=1000))
    rng = np.random.default_rng(99)  # the same data stream for every seed
    losses = []
    for k in range(steps):
        obs = synthetic_obs(rng)
        out = agent.observe(
            Transition(obs, agent.act(obs, True), rng.normal(), obs, False, k % 30 == 29)
        )
        if out is not None:
            losses.append(out)
    assert agent.updates == 200
    return losses, {**agent.actor.state_dict(), **agent.critic_target.state_dict()}


def test_same_seed_identical_and_different_seed_differs():
    losses_a, params_a = run_updates(seed=3)
    losses_b, params_b = run_updates(seed=3)
    losses_c, params_c = run_updates(seed=4)
    assert losses_a == losses_b
    assert all(torch.equal(params_a[k], params_b[k]) for k in params_a)
    assert losses_a != losses_c
    assert not all(torch.equal(params_a[k], params_c[k]) for k in params_a)


# --- hand-written update vs the autograd reference (tv_rl_tuner.rl.reference_update) -------


def test_hand_written_mlp_gradients_match_autograd():
    torch.manual_seed(0)
    critic = Critic(obs_dim=9, action_dim=4, hidden=100)
    x = torch.randn(70, 13, requires_grad=True)
    upstream = torch.randn(70, 1)
    (critic.net(x) * upstream).sum().backward()
    layers = linear_layers(critic.net)
    with torch.no_grad():
        activations = mlp_forward(layers, x.detach())
        grads = mlp_param_grads(layers, activations, upstream)
        grad_x = mlp_input_grad(layers, activations, upstream)
        assert torch.equal(activations[-1], critic.net(x))  # the forward is nn.Linear's
    for got, p in zip(grads, critic.parameters(), strict=True):
        torch.testing.assert_close(got, p.grad)
    torch.testing.assert_close(grad_x, x.grad)


def _twin_critics_and_adams(seed: int):
    """Two equal critics: one stepped by torch's fused Adam, one by `AdamKernel` on its own."""
    torch.manual_seed(seed)
    ref, fast = Critic(3, 2, hidden=8), Critic(3, 2, hidden=8)
    fast.load_state_dict(ref.state_dict())
    ref_optim, fast_optim = make_adam(ref, 1e-2, 0.1), make_adam(fast, 1e-2, 0.1)
    return ref, fast, ref_optim, fast_optim, AdamKernel(fast_optim, list(fast.parameters()))


def _step_both(ref, ref_optim, kernel) -> None:
    grads = [torch.randn_like(p) for p in ref.parameters()]
    for p, g in zip(ref.parameters(), grads, strict=True):
        p.grad = g.clone()
    ref_optim.step()
    kernel.step(grads)


def _assert_same(ref, fast, ref_optim, fast_optim) -> dict:
    for a, b in zip(ref.parameters(), fast.parameters(), strict=True):
        assert torch.equal(a, b)
    ref_state, fast_state = ref_optim.state_dict(), fast_optim.state_dict()
    assert ref_state["param_groups"] == fast_state["param_groups"]
    for i, state in ref_state["state"].items():
        assert all(torch.equal(v, fast_state["state"][i][k]) for k, v in state.items())
    return ref_state["state"]


def test_adam_kernel_equals_fused_adam_step():
    ref, fast, ref_optim, fast_optim, kernel = _twin_critics_and_adams(0)
    for _ in range(5):
        _step_both(ref, ref_optim, kernel)
    _assert_same(ref, fast, ref_optim, fast_optim)


def test_adam_kernel_steps_the_state_a_load_state_dict_brings():
    ref, fast, ref_optim, fast_optim, kernel = _twin_critics_and_adams(1)
    other = Critic(3, 2, hidden=8)
    other_optim = make_adam(other, 1e-2, 0.1)
    for p in other.parameters():
        p.grad = torch.randn_like(p)
    other_optim.step()
    for step in range(6):
        if step == 3:  # mid-run, both optimisers take another run's state (a resumed run)
            # (copies: load_state_dict keeps the given tensors, so the two would share them)
            ref_optim.load_state_dict(copy.deepcopy(other_optim.state_dict()))
            fast_optim.load_state_dict(copy.deepcopy(other_optim.state_dict()))
        _step_both(ref, ref_optim, kernel)
    state = _assert_same(ref, fast, ref_optim, fast_optim)
    assert state[0]["step"] == 4  # the loaded run's 1 + 3 since


def test_adam_kernel_refuses_unsupported_variants():
    critic = Critic(3, 2, hidden=8)
    optim = torch.optim.Adam(critic.parameters(), amsgrad=True, fused=True)
    kernel = AdamKernel(optim, list(critic.parameters()))
    with pytest.raises(ValueError, match="plain Adam"):
        kernel.step([torch.zeros_like(p) for p in critic.parameters()])


@pytest.mark.parametrize("loss", ["mse", "huber"])
def test_update_matches_autograd_reference(loss):
    """The hand-written step equals autograd + torch.optim; with ``critic_loss`` "huber" the
    reference is torch's ``huber_loss`` (rewards of scale 3 give TD errors on both sides of
    δ 0.5, so both branches are exercised)."""
    agent = filled_agent(seed=5, n=300, critic_loss=loss, huber_delta=0.5, reward_sd=3.0)
    reference, probe = copy.deepcopy(agent), copy.deepcopy(agent)
    batch = probe.buffer.sample(probe.config.batch_size)
    with torch.no_grad():
        error = probe.critic(batch.obs, batch.action) - bootstrapped_target(
            batch, probe.actor_target, probe.critic_target, probe.config.gamma)
    assert 0.1 < float((error.abs() > 0.5).float().mean()) < 0.9
    for _ in range(30):
        fast_losses = agent.update()
        ref_losses = reference_update(reference)
        assert fast_losses == pytest.approx(ref_losses, rel=1e-5)
    for key in ("actor", "critic", "actor_target", "critic_target"):
        got, want = getattr(agent, key).state_dict(), getattr(reference, key).state_dict()
        for name in want:
            torch.testing.assert_close(got[name], want[name], rtol=1e-5, atol=1e-7)
    assert reference.updates == agent.updates


def test_deep_copied_agent_updates_its_own_networks():
    agent = filled_agent(seed=6, n=100)
    twin = copy.deepcopy(agent)
    before = twin.critic.net[0].weight.detach().clone()
    for _ in range(5):
        assert twin.update() == agent.update()  # a shared tensor would be stepped twice
    assert not torch.equal(twin.critic.net[0].weight, before)
    for key in ("actor", "critic", "actor_target", "critic_target"):
        a, b = getattr(agent, key).state_dict(), getattr(twin, key).state_dict()
        assert all(torch.equal(a[k], b[k]) for k in a)


def test_mean_item_is_torch_mean():
    gen = torch.Generator().manual_seed(0)
    for n in (1, 7, 70, 1000):
        for _ in range(50):
            x = torch.randn(n, 1, generator=gen) * 1e3
            assert mean_item(x) == x.mean().item()


def test_policy_accepts_1d_and_batched_observations():
    agent = DDPGAgent(DDPGConfig(buffer_size=10))
    obs = synthetic_obs(np.random.default_rng(0), 5)
    with torch.no_grad():
        expected = agent.actor(torch.from_numpy(
            ((obs - np.array(agent.config.obs_offset)) / np.array(OBS_SCALE)).astype(np.float32)
        )).numpy()
    np.testing.assert_allclose(agent.policy.normalised(obs), expected, rtol=1e-6, atol=1e-7)
    assert agent.policy.normalised(obs[0]).shape == (4,)
    np.testing.assert_allclose(agent.policy.normalised(obs[0]), expected[0], rtol=1e-6, atol=1e-6)


# --- learning --------------------------------------------------------------------------------

BANDIT_M = np.array([[0.6, -0.3], [-0.4, 0.5], [0.3, 0.4]])


def bandit_target(obs: np.ndarray) -> np.ndarray:
    """Optimal normalised action of the one-step contextual bandit."""
    return np.clip(obs @ BANDIT_M, -0.8, 0.8)


def bandit_reward(obs: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """−‖a − target(s)‖² with a the normalised applied action."""
    return -np.sum((weights_to_action(weights) - bandit_target(obs)) ** 2, axis=-1)


def bandit_agent(seed: int) -> DDPGAgent:
    cfg = DDPGConfig(
        obs_dim=3,
        action_dim=2,
        obs_scale=(1.0, 1.0, 1.0),
        obs_offset=(0.0, 0.0, 0.0),
        actor_lr=1e-3,
        noise_sigma=150.0,
        noise_sigma_decay=0.0,
        num_envs=16,
        buffer_size=10_000,
        seed=seed,
    )
    return DDPGAgent(cfg)


def train_bandit(agent: DDPGAgent, steps: int) -> None:
    """Episodes of length 1 (terminated) for 16 parallel bandits; 16 updates per step."""
    rng = np.random.default_rng(agent.config.seed + 1000)
    for _ in range(steps):
        agent.reset_noise()
        obs = rng.uniform(-1, 1, size=(16, 3))
        act = agent.act(obs, explore=True)
        ones = np.ones(16)
        agent.observe(Transition(obs, act, bandit_reward(obs, act), obs, ones, 0 * ones))


def greedy_score(agent: DDPGAgent) -> float:
    obs = np.random.default_rng(5).uniform(-1, 1, size=(2000, 3))
    return float(bandit_reward(obs, agent.policy(obs)).mean())


def test_learns_one_step_contextual_bandit():
    threshold = -0.02  # trained: about -0.005; untrained about -0.35; flipped actor sign -2.4
    agent = bandit_agent(seed=0)
    obs = np.random.default_rng(6).uniform(-1, 1, size=(2000, 3))
    random_w = np.random.default_rng(7).uniform(W_MIN, W_MAX, size=(2000, 2))
    assert bandit_reward(obs, random_w).mean() < 10 * threshold
    assert greedy_score(agent) < 3 * threshold  # untrained actor
    train_bandit(agent, steps=60)  # 960 transitions, ~900 gradient steps
    assert greedy_score(agent) > threshold
