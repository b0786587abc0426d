"""Objectives: the relative objective's terms against a hand computation and an independent
manual run; the environment, the GA and `tv eval` agree on it; the paper's reward unchanged."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_rl_tuner.baselines.ga import Condition, EpisodeCost
from tv_rl_tuner.env.environment import TorqueVectoringEnv
from tv_rl_tuner.env.objective import (
    EY_WEIGHT,
    HINGE_WEIGHT,
    TERMINATION_COST,
    LearnerTerms,
    PeriodStats,
    Reference,
    make_objective,
    parse_objective_terms,
    reference_run,
)
from tv_rl_tuner.env.reward import reward_terms


def _stats(ex, ey2, beta, term=False):
    return PeriodStats(np.array([1.0, ey2, 1.0]), np.array([ex, 10.0, 1.0]), beta, term)


def test_relative_cost_terms_by_hand():
    ref = Reference([_stats(100.0, 4.0e6, 0.02), _stats(200.0, 1.0e6, 0.03)],
                    max_abs_ex=200.0, max_abs_beta=0.03, mean_sq_ey=2.5e6)
    obj = make_objective("relative")
    # β below the manual's max, ē_y² 0.5e6 below period 1's: the e_x term (150/200)² and the
    # signed e_y term 10 · (−0.5e6 / 2.5e6)
    want = 0.5625 + EY_WEIGHT * (-0.5e6) / 2.5e6
    assert obj.period_cost(_stats(150.0, 0.5e6, 0.029), 1, ref) == pytest.approx(want)
    # β above the manual's max by 0.003 rad and ē_y² above period 0's by 1e6
    c = obj.period_cost(_stats(100.0, 5.0e6, 0.033), 0, ref)
    want = 0.25 + HINGE_WEIGHT * 0.003 / 0.03 + EY_WEIGHT * 1.0e6 / 2.5e6
    assert c == pytest.approx(want, rel=1e-12)
    assert obj.period_cost(_stats(0.0, 1.0e6, 0.0, term=True), 1, ref) == TERMINATION_COST
    assert obj.period_reward(_stats(150.0, 1.0e6, 0.029), 1, ref) == pytest.approx(-0.5625)
    with pytest.raises(ValueError, match="reference"):
        obj.period_cost(_stats(1.0, 1.0, 0.0), 0, None)


def test_objective_terms_by_hand():
    """``--objective-terms λ_β,λ_y,m``: the hinge starts m·B below the manual's max |β|."""
    ref = Reference([_stats(200.0, 2.5e6, 0.03)], max_abs_ex=200.0, max_abs_beta=0.03,
                    mean_sq_ey=2.5e6)
    obj = make_objective("relative", terms=(300.0, 30.0, 0.1))
    # β 0.028 rad: below B = 0.03, above (1 − 0.1) B = 0.027 → hinge 300 · 0.001 / 0.03
    want = 0.25 + 300.0 * 0.001 / 0.03 + 30.0 * (3.0e6 - 2.5e6) / 2.5e6
    assert obj.period_cost(_stats(100.0, 3.0e6, 0.028), 0, ref) == pytest.approx(want, rel=1e-12)
    assert obj.period_cost(_stats(100.0, 2.5e6, 0.026), 0, ref) == pytest.approx(0.25)
    # the default terms are the documented λ_β, λ_y and no margin
    assert make_objective("relative").terms == (HINGE_WEIGHT, EY_WEIGHT, 0.0)
    for bad in ((1.0, 2.0), (-1.0, 10.0, 0.0), (100.0, 10.0, 1.0), (np.nan, 1.0, 0.0)):
        with pytest.raises(ValueError, match="objective terms"):
            make_objective("relative", terms=bad)
    with pytest.raises(ValueError, match="relative objective only"):
        make_objective("paper", terms=(1.0, 1.0, 0.0))
    assert parse_objective_terms(" 300, 30 ,0.1") == (300.0, 30.0, 0.1)
    for bad in ("1,2", "1,x,0", "1,,0", "1,2,3,4"):
        with pytest.raises(ValueError, match="three comma-separated numbers BETA,EY,MARGIN"):
            parse_objective_terms(bad)
    with pytest.raises(ValueError, match="objective terms"):
        parse_objective_terms("100,10,1")


SO_FAR = LearnerTerms("so_far")


def test_so_far_beta_hinge_by_hand():
    """``beta_hinge="so_far"``: period j's threshold is the manual run's peak over periods 0 … j
    (here 0.02, then 0.03, then 0.03 again after a lower period), still divided by B = 0.03; the
    episode hinge is the objective's own and charges only above B."""
    ref = Reference([_stats(100.0, 1.0e6, 0.02), _stats(200.0, 1.0e6, 0.03),
                     _stats(150.0, 1.0e6, 0.01)],
                    max_abs_ex=200.0, max_abs_beta=0.03, mean_sq_ey=1.0e6)
    assert [ref.beta_peak_so_far(j) for j in (0, 1, 2, 7)] == [0.02, 0.03, 0.03, 0.03]
    obj = make_objective("relative", terms=(100.0, 10.0, 0.1))
    p = _stats(100.0, 1.0e6, 0.025)  # above 0.9 · 0.02 = 0.018, below 0.9 · 0.03 = 0.027
    assert obj.period_cost(p, 0, ref, SO_FAR) == pytest.approx(
        0.25 + 100.0 * (0.025 - 0.018) / 0.03, rel=1e-12)
    assert obj.period_cost(p, 0, ref) == obj.period_cost(p, 0, ref, LearnerTerms()) == 0.25
    for j in (1, 2):  # from the manual peak's period on, both hinges are the same
        assert obj.period_cost(p, j, ref, SO_FAR) == obj.period_cost(p, j, ref) == 0.25
    q = _stats(100.0, 1.0e6, 0.033)
    assert obj.period_cost(q, 2, ref, SO_FAR) == pytest.approx(
        0.25 + 100.0 * (0.033 - 0.027) / 0.03, rel=1e-12)
    assert obj.period_reward(p, 0, ref, SO_FAR) == -obj.period_cost(p, 0, ref, SO_FAR)
    with pytest.raises(ValueError, match="unknown beta hinge"):
        LearnerTerms("peak")
    # beta_step C: + C in every period above the hinge's threshold, nothing at or below it
    assert obj.period_cost(p, 0, ref, LearnerTerms("so_far", 3.0)) == pytest.approx(
        obj.period_cost(p, 0, ref, SO_FAR) + 3.0, rel=1e-12)
    assert obj.period_cost(p, 0, ref, LearnerTerms("episode", 3.0)) == 0.25  # below 0.9 B
    assert obj.period_cost(q, 2, ref, LearnerTerms("episode", 3.0)) == pytest.approx(
        obj.period_cost(q, 2, ref) + 3.0, rel=1e-12)
    at = _stats(100.0, 1.0e6, 0.9 * 0.03)  # exactly at the threshold: neither hinge nor step
    assert obj.period_cost(at, 2, ref, LearnerTerms("episode", 3.0)) == pytest.approx(
        0.25, rel=1e-12)
    # ex_hinge λ_x: + λ_x (max_j |e_x| − M_x) / M_x above manual's max |e_x| (200 N), none below
    big = _stats(260.0, 1.0e6, 0.01)
    assert obj.period_cost(big, 1, ref, LearnerTerms(ex_hinge=100.0)) == pytest.approx(
        (260.0 / 200.0) ** 2 + 100.0 * 60.0 / 200.0, rel=1e-12)
    assert obj.period_cost(p, 1, ref, LearnerTerms(ex_hinge=100.0)) == 0.25
    for bad in ({"beta_step": -1.0}, {"ex_hinge": float("inf")}):
        with pytest.raises(ValueError, match="finite number >= 0"):
            LearnerTerms(**bad)


def test_so_far_hinge_shapes_the_learner_reward_only():
    """The environment's ``beta_hinge`` and ``beta_step`` change the reward it returns, never
    the trajectory; an independent manual run gives the thresholds; the paper's objective
    refuses both."""
    cond = {"mu": 0.42, "v0_kmh": 118.0}
    w = np.array([40.0, 40.0, 160.0, 40.0])
    envs = [TorqueVectoringEnv(objective="relative", beta_hinge=h) for h in ("episode", "so_far")]
    for env in envs:
        env.reset(options=cond)
    ref = reference_run(ClosedLoop(), 0.42, kmh_to_mps(118.0), "paper", envs[0].duration)
    obj, differ, done, j = make_objective("relative"), 0, False, 0
    while not done:
        (o1, r1, t1, u1, i1), (o2, r2, t2, u2, _) = (env.step(w) for env in envs)
        assert np.array_equal(o1, o2) and (t1, u1) == (t2, u2)
        stats = PeriodStats(i1["mean_sq_error"], i1["max_abs_error"], i1["max_abs_beta"], t1)
        assert r1 == pytest.approx(-obj.period_cost(stats, j, ref), rel=1e-12, abs=1e-12)
        assert r2 == pytest.approx(-obj.period_cost(stats, j, ref, SO_FAR), rel=1e-12,
                                   abs=1e-12)
        assert r2 <= r1
        differ += r2 < r1
        done, j = t1 or u1, j + 1
    assert differ > 0  # this schedule's sideslip rises above manual's before manual peaks
    stepped = TorqueVectoringEnv(objective="relative", beta_hinge="so_far", beta_step=2.0)
    stepped.reset(options=cond)
    envs[1].reset(options=cond)
    done, over = False, 0
    while not done:
        (_, r1, t1, u1, i1), (_, r2, *_) = envs[1].step(w), stepped.step(w)
        if r2 != r1:
            assert r2 == pytest.approx(r1 - 2.0, rel=1e-12)
            over += 1
        done = t1 or u1
    assert over > 0
    with pytest.raises(ValueError, match="beyond the paper"):
        TorqueVectoringEnv(objective="paper", beta_hinge="so_far")
    with pytest.raises(ValueError, match="beyond the paper"):
        TorqueVectoringEnv(objective="paper", beta_step=1.0)
    with pytest.raises(ValueError, match="beyond the paper"):
        TorqueVectoringEnv(objective="paper", ex_hinge=1.0)
    with pytest.raises(ValueError, match="beta_step"):
        TorqueVectoringEnv(objective="relative", beta_step=float("nan"))
    with pytest.raises(ValueError, match="unknown beta hinge"):
        TorqueVectoringEnv(objective="relative", beta_hinge="nope")


def test_unknown_objective_is_refused():
    with pytest.raises(ValueError, match="unknown objective"):
        make_objective("nope")
    with pytest.raises(ValueError, match="paper objective"):
        TorqueVectoringEnv(objective="relative", reward_weights=(1, 0, 0))


def test_manual_weights_earn_the_e_x_term_alone():
    """With the manual W_df the episode is its own reference: every hinge is 0 and
    r_j = −(max_j |e_x| / max |e_x|)², with max |e_x| from an independent manual run."""
    env = TorqueVectoringEnv(objective="relative")
    cond = {"mu": 0.47, "v0_kmh": 112.0}
    env.reset(options=cond)
    trace, metrics = ClosedLoop().run(0.47, kmh_to_mps(112.0), "paper")
    rewards, done = [], False
    while not done:
        _, r, term, trunc, info = env.step(np.full(4, 100.0))
        rewards.append((r, info["max_abs_error"][0]))
        done = term or trunc
    assert len(rewards) == 30
    for r, mx in rewards:
        assert r == pytest.approx(-((mx / metrics.max_abs_ex) ** 2), rel=1e-12)
    assert min(r for r, _ in rewards) == pytest.approx(-1.0, rel=1e-12)  # the peak's period


def test_ga_relative_cost_equals_the_env_return():
    w = np.array([40.0, 300.0, 1000.0, 100.0])
    cond = Condition(0.52, 97.0)
    cost = EpisodeCost([cond], objective="relative").costs(w[None, :])[0, 0]
    env = TorqueVectoringEnv(objective="relative")
    env.reset(options={"mu": 0.52, "v0_kmh": 97.0})
    ret, done = 0.0, False
    while not done:
        _, r, term, trunc, _ = env.step(w)
        ret += r
        done = term or trunc
    assert cost == pytest.approx(-ret, rel=1e-12)


def test_action_cost_is_the_log_distance_to_manual_and_leaves_the_objective_alone():
    """``action_cost`` λ_a: each period's reward loses λ_a · mean ln(W/100)² (W clipped to the
    bounds), computed here by hand; the trajectory and the objective's part stay as without."""
    w = np.array([40.0, 300.0, 2000.0, 100.0])  # 2000 is clipped to 1000
    shaping = 0.25 * 0.1 * (np.log(0.4) ** 2 + np.log(3.0) ** 2 + np.log(10.0) ** 2)
    plain = TorqueVectoringEnv(objective="relative", duration=2.0)
    shaped = TorqueVectoringEnv(objective="relative", duration=2.0, action_cost=0.1)
    for env in (plain, shaped):
        env.reset(options={"mu": 0.5, "v0_kmh": 100.0})
    for _ in range(4):
        o1, r1, *_ = plain.step(w)
        o2, r2, *_ = shaped.step(w)
        assert np.array_equal(o1, o2)
        assert r2 == pytest.approx(r1 - shaping, rel=1e-12, abs=1e-12)
    # at the manual W_df the regularisation costs nothing
    envs = [TorqueVectoringEnv(objective="relative", duration=3.0, action_cost=lam)
            for lam in (0.0, 5.0)]
    for env in envs:
        env.reset(options={"mu": 0.5, "v0_kmh": 100.0})
    for _ in range(6):
        assert envs[0].step(np.full(4, 100.0))[1] == envs[1].step(np.full(4, 100.0))[1]
    with pytest.raises(ValueError, match="beyond the paper"):
        TorqueVectoringEnv(objective="paper", action_cost=0.1)
    with pytest.raises(ValueError, match="action_cost"):
        TorqueVectoringEnv(objective="relative", action_cost=-1.0)


def test_paper_objective_is_the_paper_reward():
    env = TorqueVectoringEnv(objective="paper", duration=3.0)
    env.reset(options={"mu": 0.45, "v0_kmh": 110.0})
    for _ in range(6):
        _, r, _, _, info = env.step(np.full(4, 250.0))
        want = reward_terms(info["mean_sq_error"], info["max_abs_error"], False).reward
        assert r == want


def _episode(env: TorqueVectoringEnv, actions: np.ndarray, **reset) -> list:
    """Observations, rewards and the reference of one episode on a fixed W_df schedule."""
    obs, info = env.reset(**reset)
    out = [obs, info["mu"], info["v0_kmh"], env.ref.max_abs_ex, env.ref.mean_sq_ey]
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        out += [obs, r]
        if term or trunc:
            break
    return out


def test_prefetched_reference_runs_give_the_same_episodes():
    """The next episode's manual run computed in the worker thread during this one: the same
    observations and rewards as at reset, also when a seeded or option reset breaks the
    prediction, and the prefetched reference equals the independent `reference_run`."""
    actions = np.random.default_rng(5).uniform(40.0, 1000.0, size=(30, 4))
    resets = [{"seed": 11}, {}, {}, {"options": {"mu": 0.45}}, {}, {"seed": 12}, {}]
    runs = {}
    for prefetch in (True, False):
        env = TorqueVectoringEnv(prefetch_reference=prefetch, duration=3.0)
        runs[prefetch] = [_episode(env, actions, **r) for r in resets]
        if prefetch:
            assert env._executor is not None  # the worker thread did run
            pending = env._pending[0]
            ref = reference_run(ClosedLoop(), pending[0], kmh_to_mps(pending[1]), "paper", 3.0)
            env.reset()
            assert (env.mu, env.v0_kmh) == pending
            assert env.ref.max_abs_ex == ref.max_abs_ex and env.ref.mean_sq_ey == ref.mean_sq_ey
            assert [p.max_abs_beta for p in env.ref.periods] == \
                [p.max_abs_beta for p in ref.periods]
        env.close()
    for a, b in zip(runs[True], runs[False], strict=True):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(x, y)


def test_a_failed_prefetch_surfaces_at_the_next_reset_and_is_not_kept():
    env = TorqueVectoringEnv(duration=1.0)
    env.reset(seed=3)
    assert env._pending is not None
    env.close()  # the worker and its pending run are gone; the env stays usable
    assert env._pending is None and env._executor is None

    def failing_in_the_worker():
        if threading.current_thread() is not threading.main_thread():
            raise RuntimeError("kernel failed")
        return ClosedLoop.run_rest(env.ref_loop)

    env.ref_loop.run_rest = failing_in_the_worker
    env.reset(seed=4)  # prefetches the next episode with the failing run
    with pytest.raises(RuntimeError, match="kernel failed"):
        env.reset()
    assert env._pending is None
    obs, _ = env.reset(seed=5)  # computed as usual
    assert np.all(np.isfinite(obs)) and env.ref.max_abs_ex > 0
    env.close()
