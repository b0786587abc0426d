"""Allocator: C.G.-force map, closed-form Jacobian, δF vs a numerical optimiser, symmetry."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from tv_controller.allocation import allocate, cg_forces, jacobian, performance_index

W_E = np.array([0.4, 0.02, 1500.0])


def _cg_reference(fx, fy, delta, vp):
    """Independent numpy C.G.-force map (SPEC §4), for cross-checking."""
    d = np.array([delta, delta, 0.0, 0.0])
    bx = fx * np.cos(d) - fy * np.sin(d)
    by = fx * np.sin(d) + fy * np.cos(d)
    return np.array([bx.sum(), by.sum(), np.sum(vp.x_pos * by - vp.y_pos * bx)])


def test_cg_forces_match_reference(vp, carr, rng):
    for _ in range(20):
        fx, fy = rng.normal(0, 3000, 4), rng.normal(0, 3000, 4)
        delta = rng.uniform(-0.4, 0.4)
        np.testing.assert_allclose(
            cg_forces(fx, fy, delta, carr), _cg_reference(fx, fy, delta, vp), rtol=1e-12, atol=1e-9
        )


def test_jacobian_matches_finite_differences(carr, rng):
    h = 1.0  # N; the map is linear in f_x, so central differences are exact up to rounding
    for _ in range(20):
        fx, fy = rng.normal(0, 3000, 4), rng.normal(0, 3000, 4)
        delta = rng.uniform(-0.5, 0.5)
        J_fd = np.empty((3, 4))
        for i in range(4):
            e = np.zeros(4)
            e[i] = h
            hi = cg_forces(fx + e, fy, delta, carr)
            lo = cg_forces(fx - e, fy, delta, carr)
            J_fd[:, i] = (hi - lo) / (2 * h)
        np.testing.assert_allclose(jacobian(delta, carr), J_fd, atol=1e-6)


def test_jacobian_closed_form_entries(vp, carr):
    d = 0.1
    J = jacobian(d, carr)
    assert J[2, 0] == pytest.approx(vp.lf * np.sin(d) - vp.tf / 2 * np.cos(d))
    assert J[2, 1] == pytest.approx(vp.lf * np.sin(d) + vp.tf / 2 * np.cos(d))
    np.testing.assert_allclose(J[:, 2:], [[1, 1], [0, 0], [-vp.tr / 2, vp.tr / 2]])


def test_allocation_matches_scipy_minimize(carr, rng):
    for _ in range(15):
        E = rng.normal(0, [800.0, 1500.0, 1500.0])
        delta = rng.uniform(-0.3, 0.3)
        w_df = rng.uniform(40.0, 1000.0, 4)
        J = jacobian(delta, carr)

        def P(x, E=E, J=J, w_df=w_df):
            res = E - J @ x
            return 0.5 * (res @ (W_E * res) + x @ (w_df * x))

        def dP(x, E=E, J=J, w_df=w_df):
            return -J.T @ (W_E * (E - J @ x)) + w_df * x

        opt = minimize(P, np.zeros(4), jac=dP, method="BFGS", options={"gtol": 1e-11})
        dF, p = allocate(E, delta, w_df, carr)
        np.testing.assert_allclose(dF, opt.x, rtol=1e-6, atol=1e-6 * np.abs(opt.x).max())
        assert p == pytest.approx(opt.fun, rel=1e-9)
        assert p == pytest.approx(performance_index(E, delta, dF, w_df, carr), rel=1e-12)


def test_large_w_df_gives_vanishing_correction(carr):
    E = np.array([500.0, 1000.0, 2000.0])
    norms = [
        np.linalg.norm(allocate(E, 0.05, np.full(4, w), carr)[0])
        for w in (1e2, 1e4, 1e6, 1e9)
    ]
    assert all(a > b for a, b in zip(norms, norms[1:], strict=False))
    assert norms[-1] < 1e-5 * norms[0]
    # δF ~ JᵀW_E E / W_df for W_df → ∞
    assert norms[-2] * 1e6 == pytest.approx(norms[-1] * 1e9, rel=1e-2)


@pytest.mark.parametrize("w_front,w_rear", [(100.0, 100.0), (40.0, 700.0)])
def test_pure_yaw_error_gives_antisymmetric_correction(carr, w_front, w_rear):
    w_df = np.array([w_front, w_front, w_rear, w_rear])
    dF, _ = allocate(np.array([0.0, 0.0, 1000.0]), 0.0, w_df, carr)
    assert dF[0] == pytest.approx(-dF[1], abs=1e-9)
    assert dF[2] == pytest.approx(-dF[3], abs=1e-9)
    assert abs(dF.sum()) < 1e-9  # zero net Fx
    # positive (counter-clockwise) yaw moment: push the right wheels, brake the left ones
    assert dF[1] > 0 and dF[3] > 0 and dF[0] < 0 and dF[2] < 0


def test_yaw_channel_gain_matches_spec(carr):
    # SPEC §4: the yaw channel's per-step gain ≈ 3375 / (W_df + 3375) at δ = 0.
    for w in (40.0, 100.0, 1000.0):
        dF, _ = allocate(np.array([0.0, 0.0, 1.0]), 0.0, np.full(4, w), carr)
        gz = jacobian(0.0, carr)[2] @ dF
        assert gz == pytest.approx(3375.0 / (w + 3375.0), rel=1e-9)
