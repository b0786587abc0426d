"""In-process closed loop: SPEC §4 behaviour, batch = single, ROS-path equivalence, periods."""

from __future__ import annotations

import numpy as np
import pytest

from tv_controller.closed_loop import N_OBS, BatchClosedLoop, ClosedLoop
from tv_controller.controller import TorqueVectoringController
from tv_controller.scenario import sample_driver_inputs
from tv_controller.trace import T_ERR
from tv_sim.integrate import advance_nb
from tv_sim.vehicle import initial_state, tyre_forces_nb

KMH = 1 / 3.6

# SPEC §4 prototype table: max |e_x| (RMS e_x) in N, paper manoeuvre, constant W_df.
SPEC_TABLE = {
    (0.4, 100.0): {40: (145, 32), 100: (200, 51), 1000: (337, 150)},
    (0.4, 130.0): {40: (179, 35), 100: (237, 60), 1000: (422, 188)},
    (0.7, 100.0): {40: (139, 26), 100: (150, 38), 1000: (167, 52)},
}


@pytest.fixture(scope="module")
def cl():
    return ClosedLoop()


@pytest.fixture(scope="module")
def table(cl):
    out = {}
    for (mu, v), row in SPEC_TABLE.items():
        for w in row:
            out[(mu, v, w)] = cl.run(mu, v * KMH, "paper", w_df=np.full(4, float(w)))[1]
    return out


def test_error_grows_monotonically_with_w_df(table):
    ms = [table[(0.4, 100.0, w)] for w in (40, 100, 1000)]
    assert all(not m.terminated for m in ms)
    assert ms[0].max_abs_ex < ms[1].max_abs_ex < ms[2].max_abs_ex
    assert ms[0].rms_ex < ms[1].rms_ex < ms[2].rms_ex


@pytest.mark.parametrize("cond", list(SPEC_TABLE))
def test_matches_spec_prototype_table(table, cond):
    for w, (max_ex, rms_ex) in SPEC_TABLE[cond].items():
        m = table[(*cond, w)]
        assert not m.terminated and m.t_end == pytest.approx(15.0)
        assert m.max_abs_ex == pytest.approx(max_ex, rel=0.1), (cond, w)
        assert m.rms_ex == pytest.approx(rms_ex, rel=0.1, abs=3.0), (cond, w)


def test_tv_reduces_yaw_rate_error_at_high_friction():
    on = ClosedLoop(tv_enabled=True).run(1.0, 100 * KMH, "paper")[1]
    off = ClosedLoop(tv_enabled=False).run(1.0, 100 * KMH, "paper")[1]
    assert not on.terminated and not off.terminated
    assert on.rms_yaw_rate_error < 0.75 * off.rms_yaw_rate_error
    assert on.rms_emz < off.rms_emz


def test_ood_spins_with_tv_completes_without():
    # SPEC §4: every constant W_df spins the car ~0.7 s after the step; without TV it completes.
    for w in (40.0, 1000.0):
        m = ClosedLoop().run(None, None, "ood", w_df=np.full(4, w))[1]
        assert m.terminated and 1.3 < m.t_end < 2.2 and m.max_abs_beta_deg > 8.0
    off = ClosedLoop(tv_enabled=False).run(None, None, "ood")[1]
    assert not off.terminated and off.max_abs_beta_deg < 8.0


def test_batch_equals_single():
    mu = np.array([0.3, 0.45, 0.6, 1.0])
    v0 = np.array([80.0, 95.0, 120.0, 70.0]) * KMH
    rng = np.random.default_rng(3)
    sched = rng.uniform(40.0, 1000.0, (30, 4, 4))  # (n_agent, N, 4)
    bl = BatchClosedLoop()
    traces, metrics = bl.run(mu, v0, "ood", w_df=sched)
    assert any(m.terminated for m in metrics) and not all(m.terminated for m in metrics)
    single = ClosedLoop()
    for i in range(4):
        tr, m = single.run(mu[i], v0[i], "ood", w_df=sched[:, i, :])
        assert tr.terminated == traces[i].terminated and tr.t_end == traces[i].t_end
        np.testing.assert_allclose(traces[i].data, tr.data, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(traces[i].x_final, tr.x_final, rtol=1e-12, atol=1e-12)
        assert m == metrics[i]
    # the threaded batch kernel gives the same numbers
    traces_p, _ = BatchClosedLoop(parallel=True).run(mu, v0, "ood", w_df=sched)
    for a, b in zip(traces, traces_p, strict=True):
        np.testing.assert_array_equal(a.data, b.data)


def test_periods_equal_fast_path_and_observation_is_next_row(cl):
    w = np.array([60.0, 300.0, 500.0, 900.0])
    tr_fast, m_fast = cl.run(0.5, 110 * KMH, "paper", w_df=w)
    obs = cl.reset(0.5, 110 * KMH, "paper")
    assert obs.shape == (N_OBS,) and cl.n_agent_steps == 30
    n = 0
    while not cl.done:
        k0 = cl.k
        res = cl.run_agent_period(w)
        n += 1
        # the observation choosing this period's W_df is the error of its first control step
        np.testing.assert_array_equal(cl.buf[k0, T_ERR : T_ERR + 3], obs[:3])
        e = cl.buf[k0 : cl.k, T_ERR : T_ERR + 3]
        np.testing.assert_allclose(res.mean_sq_error, np.mean(e**2, axis=0))
        np.testing.assert_allclose(res.max_abs_error, np.max(np.abs(e), axis=0))
        obs = res.observation
    assert n == 30 and res.truncated and not res.terminated
    np.testing.assert_array_equal(cl.trace().data, tr_fast.data)
    assert cl.metrics() == m_fast


def test_callable_policy_called_per_agent_step(cl):
    calls = []

    def policy(j, obs):
        calls.append((j, obs.copy()))
        return np.full(4, 40.0 + 30.0 * j)

    tr, _ = cl.run(0.4, 100 * KMH, "paper", w_df=policy)
    assert [c[0] for c in calls] == list(range(30))
    np.testing.assert_array_equal(tr.w_df[::50, 0], 40.0 + 30.0 * np.arange(30))
    assert all(np.all(np.isfinite(c[1])) and c[1].shape == (N_OBS,) for c in calls)


def test_ros_path_controller_class_equals_closed_loop(vp):
    """What the ROS nodes do (sim publishes tyre forces, controller node calls
    TorqueVectoringController.step, sim advances) equals the in-process loop bit for bit."""
    from tv_sim.manoeuvres import SCENARIOS

    n = 400
    w = np.array([100.0, 200.0, 300.0, 400.0])
    tr, _ = ClosedLoop().run(0.4, 100 * KMH, "paper", w_df=w, duration=n * 0.01)
    ctl = TorqueVectoringController(vp)
    p = vp.as_array()
    x = initial_state(100 * KMH)
    delta, tff = sample_driver_inputs(SCENARIOS["paper"].manoeuvre, n, 0.01)
    fx, fy = np.empty(4), np.empty(4)
    for k in range(n):
        tyre_forces_nb(x, delta[k], 0.4, p, fx, fy)
        out = ctl.step(delta[k], tff[k], x[0], x[1], x[3], fx, fy, x[6:10], w)
        np.testing.assert_array_equal(out.torque, tr.torque[k])
        np.testing.assert_array_equal(out.error, tr.error[k])
        assert out.P == tr.P[k]
        advance_nb(x, delta[k], out.torque, 0.4, p, 1e-3, 10)
    np.testing.assert_array_equal(x, tr.x_final)


def test_w_df_out_of_bounds_clipped_and_counted(cl):
    cl.reset(0.4, 100 * KMH, "paper")
    res = cl.run_agent_period([1.0, 100.0, 5000.0, 100.0])
    assert res.n_clipped == 2
    np.testing.assert_array_equal(cl.trace().w_df[0], [40.0, 100.0, 1000.0, 100.0])
    with pytest.raises(ValueError):
        cl.run_agent_period([np.nan, 100.0, 100.0, 100.0])
