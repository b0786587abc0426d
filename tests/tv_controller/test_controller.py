"""Per-step controller: accumulated correction, torque limits and back-calculation anti-windup."""

from __future__ import annotations

import numpy as np
import pytest

from tv_controller.controller import TorqueVectoringController


def test_anti_windup_stops_growth_on_saturated_wheel(vp):
    """A wheel that cannot deliver its torque: the correction is held at the back-calculated value
    while an unclamped integrator fed the same δF grows without bound."""
    ctl = TorqueVectoringController(vp)
    tff = np.full(4, 500.0)  # Fx* = 6667 N > Fx = 5000 N: the error keeps asking for more
    fx = np.array([2000.0, 2000.0, 500.0, 500.0])  # FL, FR saturated at D = 2000 N
    fy = np.zeros(4)
    t_act = np.array([900.0, 900.0, 150.0, 150.0])  # |T_act / R| = 3000 N > |f_x| + 1
    integ = np.zeros(4)
    hist = []
    for _ in range(6000):
        out = ctl.step(0.0, tff, 25.0, 0.0, 0.0, fx, fy, t_act, np.full(4, 100.0))
        # the same increment without clamp or anti-windup: R δF = Δu of the unsaturated wheels
        integ += 0.3 * _delta_f(ctl, out.error)
        hist.append(out.correction.copy())
    hist = np.array(hist)
    u_bc = 0.3 * 2000.0 - 500.0
    # the saturated front wheels: correction held at u_bc, command = R f_x
    assert np.all(hist[:, :2] <= u_bc + 1e-9)
    np.testing.assert_allclose(hist[-50:, :2], u_bc)
    np.testing.assert_allclose(out.torque[:2], 0.3 * 2000.0)
    # the unclamped integrator keeps growing (linearly) far beyond T_max
    assert integ[0] > 10 * vp.t_max
    assert integ[0] > 2 * np.abs(hist[:, 0]).max()
    # the unsaturated rear wheels integrate up to the torque limit
    assert hist[-1, 2] == pytest.approx(vp.t_max)
    assert np.all(np.abs(out.torque) <= vp.t_max)


def _delta_f(ctl, E):
    from tv_controller.allocation import allocate

    return allocate(E, 0.0, np.full(4, 100.0), ctl.c)[0]


def test_anti_windup_releases_in_the_other_direction(vp):
    ctl = TorqueVectoringController(vp)
    tff = np.zeros(4)
    fx = np.full(4, -2000.0)  # braking, saturated
    t_act = np.full(4, -900.0)
    ctl.u[:] = -800.0
    out = ctl.step(0.0, tff, 25.0, 0.0, 0.0, fx, np.zeros(4), t_act)
    # pulled back to R f_x - T_ff = -600
    np.testing.assert_allclose(out.correction, -600.0 + 0.0 * out.correction, atol=200.0)
    assert np.all(out.correction >= -600.0 - 1e-9)


def test_no_tv_passes_driver_torque(vp):
    ctl = TorqueVectoringController(vp, tv_enabled=False)
    tff = np.array([150.0, 150.0, 1500.0, -1500.0])
    out = ctl.step(0.02, tff, 25.0, 0.0, 0.0, np.zeros(4), np.zeros(4), np.zeros(4))
    np.testing.assert_array_equal(out.torque, [150.0, 150.0, 1000.0, -1000.0])
    np.testing.assert_array_equal(out.correction, 0.0)


def test_step_validates_w_df(vp):
    ctl = TorqueVectoringController(vp)
    z = np.zeros(4)
    ctl.step(0.0, z, 25.0, 0.0, 0.0, z, z, z, [1.0, 100.0, 100.0, 5000.0])
    assert ctl.n_clipped == 2
    with pytest.raises(ValueError):
        ctl.step(0.0, z, 25.0, 0.0, 0.0, z, z, z, [np.nan, 100.0, 100.0, 100.0])
    with pytest.raises(ValueError):
        ctl.step(0.0, z, 25.0, 0.0, 0.0, z, z, z, [100.0, 100.0])


def test_select_w_df_node_policy():
    from tv_controller.controller import select_w_df
    from tv_controller.params import ControllerParams

    cp = ControllerParams()
    w, why = select_w_df([50.0, 60.0, 70.0, 80.0], 0.4, cp)
    assert why == "ok" and w.tolist() == [50.0, 60.0, 70.0, 80.0]
    for args, reason in [
        (([50.0] * 4, 2.0), "stale"),
        (([np.nan, 50, 50, 50], 0.1), "invalid"),
        (([50.0] * 3, 0.1), "invalid"),
        (([30.0, 50, 50, 50], 0.1), "out_of_bounds"),
        ((None, 0.0), "none"),
    ]:
        w, why = select_w_df(*args, cp)
        assert why == reason and w.tolist() == [100.0] * 4
