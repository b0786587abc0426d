"""The sideslip shield (`tv_controller.sideslip_shield`): its prediction against an independent
step-by-step run of the controller core and the validated plant API, its rule, and the closed
loop with it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tv_controller.closed_loop import ClosedLoop
from tv_controller.controller import TorqueVectoringController
from tv_controller.params import E_MU, initial_estimate, load_controller_params
from tv_controller.sideslip_shield import SideslipShield
from tv_controller.trace import T_WDF
from tv_sim import plant
from tv_sim.params import load_params

CP = load_controller_params("envelope")
VP = load_params("paper")
LOW = np.full(4, 40.0)


def _mid_manoeuvre(k: int = 250, mu: float = 0.4) -> ClosedLoop:
    """A closed loop on the paper manoeuvre run with the manual W_df up to control step k."""
    cl = ClosedLoop(VP, CP)
    cl.reset(mu, 27.78, "paper")
    while cl.k < k:
        cl.run_agent_period(None)
    return cl


def _shield(cl: ClosedLoop) -> SideslipShield:
    return SideslipShield(VP.as_array(), cl.c, CP.w_df_manual_array, cl.steps_per_agent,
                          cl.dt_control)


def _independent_peak(cl: ClosedLoop, w: np.ndarray, horizon: int = 1) -> float:
    """The shield's prediction step by step: the controller core and `tv_sim.plant`, the
    friction estimate as the road, the driver inputs of the current step held; ``w`` in the
    first agent period, the manual W_df in the ``horizon − 1`` after it."""
    ctrl = TorqueVectoringController(VP, CP, dt_control=cl.dt_control)
    ctrl.u[:] = cl.u
    ctrl.est[:] = cl.est
    mu_hat = float(cl.est[E_MU])
    x = cl.x.copy()
    delta, tff = float(cl.delta_seq[cl.k]), cl.tff_seq[cl.k].copy()
    peak = 0.0
    for k in range(cl.steps_per_agent * horizon):
        peak = max(peak, abs(math.atan2(x[1], x[0])))
        fx, fy = plant.tyre_forces(x, delta, mu_hat, VP)
        weights = w if k < cl.steps_per_agent else CP.w_df_manual_array
        out = ctrl.step(delta, tff, x[0], x[1], x[3], fx, fy, x[6:10], weights)
        x = plant.advance(x, delta, out.torque, mu_hat, VP, 1e-3, 10)
    return peak


@pytest.mark.parametrize("k", [0, 150, 250, 450])
def test_prediction_equals_an_independent_step_by_step_run(k: int) -> None:
    cl = _mid_manoeuvre(k)
    x0, u0, est0 = cl.x.copy(), cl.u.copy(), cl.est.copy()
    shield = _shield(cl)
    for w in (LOW, CP.w_df_manual_array, np.array([40.0, 800.0, 800.0, 40.0])):
        got = shield.predicted_peak_beta(cl.x, cl.u, cl.est, cl.delta_seq[cl.k],
                                         cl.tff_seq[cl.k], w)
        assert got == pytest.approx(_independent_peak(cl, w), rel=1e-12, abs=1e-15)
    # the loop's own state is not touched
    assert np.array_equal(cl.x, x0) and np.array_equal(cl.u, u0) and np.array_equal(cl.est, est0)


@pytest.mark.parametrize("horizon", [2, 3])
def test_longer_horizon_predicts_the_manual_weights_after_the_first_period(horizon: int) -> None:
    cl = _mid_manoeuvre(250)
    shield = SideslipShield(VP.as_array(), cl.c, CP.w_df_manual_array, cl.steps_per_agent,
                            cl.dt_control, horizon=horizon)
    one = _shield(cl)
    args = (cl.x, cl.u, cl.est, cl.delta_seq[cl.k], cl.tff_seq[cl.k])
    for w in (LOW, np.array([40.0, 800.0, 800.0, 40.0])):
        got = shield.predicted_peak_beta(*args, w)
        assert got == pytest.approx(_independent_peak(cl, w, horizon), rel=1e-12, abs=1e-15)
        assert got >= one.predicted_peak_beta(*args, w)  # the first period is part of it


@pytest.mark.parametrize("horizon", [0, -1, 1.5, True, "2"])
def test_horizon_must_be_a_whole_number_of_periods(horizon) -> None:
    cl = ClosedLoop(VP, CP)
    with pytest.raises(ValueError, match="horizon"):
        SideslipShield(VP.as_array(), cl.c, CP.w_df_manual_array, cl.steps_per_agent,
                       cl.dt_control, horizon=horizon)


def test_rule_vetoes_exactly_a_larger_predicted_peak() -> None:
    vetoed = kept = 0
    for k in range(0, 1500, 50):
        cl = _mid_manoeuvre(k)
        shield = _shield(cl)
        args = (cl.x, cl.u, cl.est, cl.delta_seq[cl.k], cl.tff_seq[cl.k])
        tuned = shield.predicted_peak_beta(*args, LOW)
        manual = shield.predicted_peak_beta(*args, CP.w_df_manual_array)
        w = shield.choose(*args, LOW)
        assert shield.last_vetoed == (tuned > manual)
        assert np.array_equal(w, CP.w_df_manual_array if tuned > manual else LOW)
        vetoed += shield.last_vetoed
        kept += not shield.last_vetoed
        # the manual W_df is never predicted against itself
        assert np.array_equal(shield.choose(*args, CP.w_df_manual_array), CP.w_df_manual_array)
        assert not shield.last_vetoed
    # the paper manoeuvre at μ 0.4 has periods of both kinds for W_df 40
    assert vetoed > 0 and kept > 0


def test_closed_loop_with_the_shield() -> None:
    plain = ClosedLoop(VP, CP)
    shielded = ClosedLoop(VP, CP)
    shielded.set_sideslip_shield()
    # manual weights: nothing to veto, bit for bit the unshielded run
    tr_a, _ = plain.run(0.4, 27.78, "paper")
    tr_b, _ = shielded.run(0.4, 27.78, "paper")
    assert np.array_equal(tr_a.data, tr_b.data) and shielded.shield_periods == 0
    # a constant low W_df runs period by period; every period runs on its own W_df or manual,
    # and the shield's periods are the manual ones
    tr, _ = shielded.run(0.4, 27.78, "paper", w_df=LOW)
    per = shielded.steps_per_agent
    w = tr.data[::per, T_WDF:T_WDF + 4]
    is_manual = np.all(w == CP.w_df_manual_array, axis=1)
    assert np.all(is_manual | np.all(w == LOW, axis=1))
    assert int(is_manual.sum()) == shielded.shield_periods > 0
    # and it keeps the peak sideslip of the constant W_df 40 at or below the unshielded one
    _, m_low = plain.run(0.4, 27.78, "paper", w_df=LOW)
    _, m_sh = shielded.run(0.4, 27.78, "paper", w_df=LOW)
    assert m_sh.max_abs_beta_deg <= m_low.max_abs_beta_deg
    shielded.set_sideslip_shield(False)
    tr_c, _ = shielded.run(0.4, 27.78, "paper", w_df=LOW)
    assert shielded.shield_periods == 0 and np.all(tr_c.data[:, T_WDF:T_WDF + 4] == LOW)


def test_bad_configuration_is_refused() -> None:
    cl = ClosedLoop(VP, CP)
    with pytest.raises(ValueError, match="multiple of the model step"):
        SideslipShield(VP.as_array(), cl.c, CP.w_df_manual_array, 50, 0.0105)
    with pytest.raises(ValueError, match="4 entries"):
        SideslipShield(VP.as_array(), cl.c, np.ones(3), 50, 0.01)
    shield = _shield(cl)
    with pytest.raises(ValueError, match="state must have 10 entries"):
        shield.predicted_peak_beta(np.zeros(6), np.zeros(4), initial_estimate(cl.c), 0.0,
                                    np.zeros(4), LOW)


def test_standard_input_loop_with_the_shield() -> None:
    """On standard inputs the model starts from the odometry and the wheel model's T̂_act: with
    the manual W_df nothing changes; with a constant low W_df the vetoed periods are exactly the
    manual ones, and the batch loop refuses the shield."""
    from tv_controller.closed_loop import BatchClosedLoop
    from tv_controller.standard_loop import StandardInputLoop

    plain, shielded = StandardInputLoop(VP, CP), StandardInputLoop(VP, CP)
    shielded.set_sideslip_shield()
    tr_a, _ = plain.run(0.4, 27.78, "paper", duration=6.0)
    tr_b, _ = shielded.run(0.4, 27.78, "paper", duration=6.0)
    assert np.array_equal(tr_a.data, tr_b.data) and shielded.shield_periods == 0
    tr, _ = shielded.run(0.4, 27.78, "paper", w_df=LOW, duration=6.0)
    w = tr.data[:: shielded.steps_per_agent, T_WDF:T_WDF + 4]
    is_manual = np.all(w == CP.w_df_manual_array, axis=1)
    assert np.all(is_manual | np.all(w == LOW, axis=1))
    assert int(is_manual.sum()) == shielded.shield_periods > 0
    with pytest.raises(ValueError, match="single-vehicle"):
        BatchClosedLoop(VP, CP).set_sideslip_shield()
