"""Gymnasium environment of the W_df tuning MDP (SPEC §5)."""

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_rl_tuner.env.environment import (
    MU_RANGE,
    V0_KMH_RANGE,
    BatchTorqueVectoringEnv,
    TorqueVectoringEnv,
)
from tv_rl_tuner.env.reward import batch_reward_terms, period_cost, reward, reward_terms

MSQ = (100.0, 400.0, 4.0)  # cost 0.01 (10·100 + 5·400 + 5·4) = 30.2


# ----------------------------------------------------------------------------- reward
def test_period_cost_hand_computed():
    assert period_cost(MSQ) == pytest.approx(30.2)
    np.testing.assert_allclose(period_cost(np.array([MSQ, (1.0, 0.0, 0.0)])), [30.2, 0.1])


@pytest.mark.parametrize(
    ("max_abs", "terminated", "expected", "m", "n"),
    [
        ((199.9, 199.9, 1e6), False, -30.2 + 6 + 1, 1, 1),  # e_Mz does not enter N
        ((200.0, 10.0, 0.0), False, -30.2 + 6, 1, 0),  # exactly 200 N is not < 200
        ((10.0, 200.0, 0.0), False, -30.2 + 6, 1, 0),
        ((-1.0, 199.999, 0.0), False, -30.2 + 7, 1, 1),
        ((250.0, 250.0, 0.0), False, -30.2 + 6, 1, 0),
        ((199.9, 199.9, 0.0), True, -30.2 + 1, 0, 1),  # terminated: M = 0
        ((200.0, 200.0, 0.0), True, -30.2, 0, 0),
    ],
)
def test_reward_hand_computed(max_abs, terminated, expected, m, n):
    assert reward(MSQ, max_abs, terminated) == pytest.approx(expected, abs=1e-12)
    t = reward_terms(MSQ, max_abs, terminated)
    assert (t.M, t.N) == (m, n)
    assert t.cost == pytest.approx(30.2)


def test_batch_reward_equals_single():
    rng = np.random.default_rng(0)
    msq = rng.uniform(0, 1e5, (20, 3))
    mabs = rng.uniform(150, 250, (20, 3))
    term = rng.random(20) < 0.5
    active = rng.random(20) < 0.8
    out = batch_reward_terms(msq, mabs, term, active)
    for i in range(20):
        if active[i]:
            t = reward_terms(msq[i], mabs[i], term[i])
            assert out["reward"][i] == pytest.approx(t.reward, rel=1e-12)
            assert (out["M"][i], out["N"][i]) == (t.M, t.N)
        else:
            assert out["reward"][i] == 0.0


# ----------------------------------------------------------------------------- env
def test_check_env_passes():
    env = TorqueVectoringEnv()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # infinite obs bounds, W_df-unit actions
        check_env(env, skip_render_check=True)
    assert env.observation_space.dtype == np.float64 == env.action_space.dtype
    assert env.action_space.low.tolist() == [40.0] * 4
    assert env.action_space.high.tolist() == [1000.0] * 4


def _episode(env, seed, actions=None, options=None):
    obs, info = env.reset(seed=seed, options=options)
    out = [obs]
    rewards, infos = [], [info]
    rng = np.random.default_rng(123)
    while True:
        a = rng.uniform(40, 1000, 4) if actions is None else actions
        obs, r, term, trunc, info = env.step(a)
        out.append(obs)
        rewards.append(r)
        infos.append(info)
        if term or trunc:
            return np.array(out), np.array(rewards), infos, term, trunc


def test_same_seed_same_episode_different_seed_differs():
    a = _episode(TorqueVectoringEnv(), 7)
    b = _episode(TorqueVectoringEnv(), 7)
    c = _episode(TorqueVectoringEnv(), 8)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert a[2][0]["mu"] == b[2][0]["mu"] and a[2][0]["v0_kmh"] == b[2][0]["v0_kmh"]
    assert a[2][0]["mu"] != c[2][0]["mu"] and a[2][0]["v0_kmh"] != c[2][0]["v0_kmh"]
    assert not np.array_equal(a[0][0], c[0][0])  # initial speed differs


def test_conditions_drawn_inside_training_ranges():
    env = TorqueVectoringEnv()
    env.reset(seed=0)
    mus, v0s = [], []
    for _ in range(200):
        _, info = env.reset()
        mus.append(info["mu"])
        v0s.append(info["v0_kmh"])
        assert info["scenario"] == "paper"
    mus, v0s = np.array(mus), np.array(v0s)
    assert MU_RANGE[0] <= mus.min() and mus.max() <= MU_RANGE[1]
    assert V0_KMH_RANGE[0] <= v0s.min() and v0s.max() <= V0_KMH_RANGE[1]
    # spread over the whole range (a constant or a narrow draw fails)
    assert mus.min() < 0.42 and mus.max() > 0.58
    assert v0s.min() < 85 and v0s.max() > 125
    assert env.loop.v0 == pytest.approx(kmh_to_mps(v0s[-1]))


def test_low_mu_fraction_redraws_that_share_of_mu_from_the_low_end():
    """``low_mu_fraction`` p: 0 leaves the draws the paper's (the same generator calls), 1 puts
    every μ in [μ_lo, μ_lo + 0.05], and p = 0.25 puts 0.25 + 0.75 × 0.05 / 0.2 of them there
    (binomial, 4000 draws: ±0.03 is over four standard deviations); v0 is never touched."""
    from tv_rl_tuner.env.environment import LOW_MU_BAND

    n = 4000
    plain = TorqueVectoringEnv(prefetch_reference=False)
    ref = np.random.default_rng(5)
    mu, v0 = plain._draw(np.random.default_rng(5), n)
    np.testing.assert_array_equal(mu, ref.uniform(*MU_RANGE, size=n))
    np.testing.assert_array_equal(v0, ref.uniform(*V0_KMH_RANGE, size=n))
    lo = MU_RANGE[0]
    for p, share in ((1.0, 1.0), (0.25, 0.25 + 0.75 * LOW_MU_BAND / (MU_RANGE[1] - lo))):
        env = TorqueVectoringEnv(prefetch_reference=False, low_mu_fraction=p)
        mu_p, v0_p = env._draw(np.random.default_rng(5), n)
        np.testing.assert_array_equal(v0_p, v0)  # drawn before the μ redraw
        assert lo <= mu_p.min() and mu_p.max() <= MU_RANGE[1]
        assert np.mean(mu_p <= lo + LOW_MU_BAND) == pytest.approx(share, abs=0.03)
    single = TorqueVectoringEnv(prefetch_reference=False, low_mu_fraction=1.0)
    single.reset(seed=3)
    _, info = single.reset()
    assert isinstance(info["mu"], float) and lo <= info["mu"] <= lo + LOW_MU_BAND
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match="low_mu_fraction"):
            TorqueVectoringEnv(prefetch_reference=False, low_mu_fraction=bad)


def test_options_fix_the_condition():
    env = TorqueVectoringEnv()
    obs, info = env.reset(seed=1, options={"mu": 0.45, "v0_kmh": 90.0})
    assert (info["mu"], info["v0_kmh"], info["scenario"]) == (0.45, 90.0, "paper")
    assert env.loop.mu == 0.45 and obs[3] == pytest.approx(25.0)
    _, info = env.reset(options={"scenario": "ood", "mu": 0.3, "v0_kmh": 80.0})
    assert info["scenario"] == "ood" and env.loop.scenario.name == "ood"
    # only mu fixed: v0 still drawn; the draw does not depend on the options
    _, i1 = env.reset(seed=5, options={"mu": 0.5})
    _, i2 = env.reset(seed=5)
    assert i1["mu"] == 0.5 and i1["v0_kmh"] == i2["v0_kmh"]
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"friction": 0.5})


def test_truncation_after_30_steps_and_info():
    obs, rewards, infos, term, trunc = _episode(
        TorqueVectoringEnv(objective="paper"), 0, actions=np.full(4, 100.0),
        options={"mu": 0.6, "v0_kmh": 80.0}
    )
    assert len(rewards) == 30 and trunc and not term
    last = infos[-1]
    assert last["t"] == pytest.approx(15.0) and last["agent_step"] == 29
    for key in ("mean_sq_error", "max_abs_error", "reward", "cost", "M", "N", "mu", "v0_kmh"):
        assert key in last
    for r, info in zip(rewards, infos[1:], strict=True):
        assert r == reward(info["mean_sq_error"], info["max_abs_error"], False)


def test_termination_when_sideslip_exceeds_8_deg():
    env = TorqueVectoringEnv(objective="paper")
    obs, rewards, infos, term, trunc = _episode(
        env, 0, actions=np.full(4, 100.0), options={"scenario": "ood", "mu": 0.3, "v0_kmh": 80.0}
    )
    assert term and not trunc and len(rewards) < 30
    assert infos[-1]["M"] == 0 and all(i["M"] == 1 for i in infos[1:-1])
    assert abs(np.degrees(np.arctan2(obs[-1][4], obs[-1][3]))) > 8.0
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.full(4, 100.0))


def test_constant_wdf_episode_reproduces_closed_loop_run():
    w = np.array([300.0, 120.0, 800.0, 60.0])
    env = TorqueVectoringEnv()
    _episode(env, 0, actions=w, options={"mu": 0.42, "v0_kmh": 118.0})
    _, ref = ClosedLoop().run(0.42, kmh_to_mps(118.0), "paper", w_df=w)
    assert env.loop.metrics() == ref


def test_batch_env_equals_single_envs():
    mus = np.array([0.4, 0.55, 0.3])
    v0s = np.array([125.0, 85.0, 150.0])  # the last one terminates (|β| > 8°)
    batch = BatchTorqueVectoringEnv(3)
    obs_b, info_b = batch.reset(seed=0, options={"mu": mus, "v0_kmh": v0s})
    singles = [TorqueVectoringEnv() for _ in range(3)]
    obs_s = [
        e.reset(options={"mu": m, "v0_kmh": v})[0]
        for e, m, v in zip(singles, mus, v0s, strict=True)
    ]
    np.testing.assert_array_equal(obs_b, np.array(obs_s))
    rng = np.random.default_rng(1)
    alive = [True] * 3
    ended = np.zeros(3, dtype=bool)
    steps = 0
    while not batch.done:
        acts = rng.uniform(40, 1000, (3, 4))
        ob, rb, tb, trb, ib = batch.step(acts)
        steps += 1
        for i, env in enumerate(singles):
            if not alive[i]:
                assert rb[i] == 0.0 and not tb[i] and not trb[i] and not ib["active"][i]
                continue
            o, r, t, tr, _ = env.step(acts[i])
            np.testing.assert_array_equal(ob[i], o)
            assert (rb[i], tb[i], trb[i]) == (r, t, tr)
            alive[i] = not (t or tr)
            ended[i] |= t
    assert steps == 30 and ended.any() and not ended.all()  # both kinds of episode end
    with pytest.raises(RuntimeError):
        batch.step(np.full((3, 4), 100.0))


def test_batch_env_seeded_draws_in_ranges_and_reproducible():
    a, b = BatchTorqueVectoringEnv(16), BatchTorqueVectoringEnv(16)
    _, ia = a.reset(seed=3)
    _, ib = b.reset(seed=3)
    np.testing.assert_array_equal(ia["mu"], ib["mu"])
    assert np.all((ia["mu"] >= 0.4) & (ia["mu"] <= 0.6))
    assert np.all((ia["v0_kmh"] >= 80) & (ia["v0_kmh"] <= 130))
    _, ic = b.reset(seed=4)
    assert not np.array_equal(ia["mu"], ic["mu"])
    with pytest.raises(ValueError, match="shape"):
        a.step(np.full(4, 100.0))
