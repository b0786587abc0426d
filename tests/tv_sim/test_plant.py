"""Physics tests of the tv_sim plant (SPEC.md §3): each would fail on a wrong model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tv_sim.integrate import advance_batch_loop_nb, advance_batch_nb, advance_nb
from tv_sim.params import VehicleParams
from tv_sim.plant import advance, advance_batch, derivatives, sideslip, slip_angles, tyre_forces
from tv_sim.simulate import run_inputs_nb
from tv_sim.tyre import atan_nb, peak_slip_angle, sin_nb
from tv_sim.vehicle import (
    BETA_MAX,
    N_STATE,
    S_PSI,
    S_R,
    S_TACT,
    S_VX,
    S_VY,
    S_X,
    S_Y,
    derivatives_nb,
    initial_state,
    is_terminated_nb,
)

P = VehicleParams()
PA = P.as_array()


# --------------------------------------------------------------------------- reference model
def reference_rhs(
    x: np.ndarray, delta: float, t_cmd: np.ndarray, mu: float, prm: VehicleParams
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SPEC §3 written out independently (rotation matrices, per-axle tables)."""
    vx, vy, psi, r = x[:4]
    t_act = x[6:]
    length = prm.lf + prm.lr
    pos = np.array(
        [[prm.lf, prm.tf / 2], [prm.lf, -prm.tf / 2], [-prm.lr, prm.tr / 2], [-prm.lr, -prm.tr / 2]]
    )
    steer = np.array([delta, delta, 0.0, 0.0])
    fz = np.array([prm.lr, prm.lr, prm.lf, prm.lf]) * prm.m * prm.g / (2 * length)
    lam = np.array([prm.lambda_f, prm.lambda_f, prm.lambda_r, prm.lambda_r])
    bb = np.array([prm.b_f, prm.b_f, prm.b_r, prm.b_r])
    fx_w = np.zeros(4)
    fy_w = np.zeros(4)
    force_body = np.zeros((4, 2))
    for i in range(4):
        v_body = np.array([vx, vy]) + r * np.array([-pos[i, 1], pos[i, 0]])  # v + r ẑ × p
        rot = np.array(
            [[math.cos(steer[i]), -math.sin(steer[i])], [math.sin(steer[i]), math.cos(steer[i])]]
        )
        v_l, v_c = rot.T @ v_body
        alpha = math.atan2(v_c, max(v_l, prm.v_min))
        d = lam[i] * mu * fz[i]
        f_x = min(max(t_act[i] / prm.r_eff, -d), d)
        u = bb[i] * alpha
        f_y0 = -d * math.sin(prm.c_shape * math.atan(u - prm.e_curv * (u - math.atan(u))))
        f_y = f_y0 * math.sqrt(max(0.0, 1.0 - (f_x / d) ** 2))
        fx_w[i], fy_w[i] = f_x, f_y
        force_body[i] = rot @ np.array([f_x, f_y])
    f_res = (0.5 * prm.rho * prm.cd_a * vx**2 + prm.c_rr * prm.m * prm.g) * np.sign(vx)
    mz = float(np.sum(pos[:, 0] * force_body[:, 1] - pos[:, 1] * force_body[:, 0]))
    t_cl = np.clip(t_cmd, -prm.t_max, prm.t_max)
    dx = np.concatenate(
        [
            [
                vy * r + (force_body[:, 0].sum() - f_res) / prm.m,
                -vx * r + force_body[:, 1].sum() / prm.m,
                r,
                mz / prm.iz,
                vx * math.cos(psi) - vy * math.sin(psi),
                vx * math.sin(psi) + vy * math.cos(psi),
            ],
            (t_cl - t_act) / prm.tau_m,
        ]
    )
    return dx, fx_w, fy_w


CASES = [
    # moderate cornering with mixed drive/brake torques
    (
        np.array([25.0, 0.4, 0.3, 0.15, 10.0, -5.0, 200.0, -100.0, 400.0, 50.0]),
        0.03,
        np.array([300.0, 300.0, -200.0, -200.0]),
        0.9,
    ),
    # low speed: some wheels have v_l < v_min; commands beyond ±T_max are clipped
    (
        np.array([0.5, 0.2, -2.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        0.2,
        np.array([1200.0, -1500.0, 0.0, 10.0]),
        0.5,
    ),
    # low μ: longitudinal forces saturated at ±D (no lateral force left on those wheels)
    (
        np.array([30.0, -1.5, 1.0, -0.4, -3.0, 7.0, 3000.0, -3000.0, 500.0, 1200.0]),
        -0.05,
        np.zeros(4),
        0.3,
    ),
]


@pytest.mark.parametrize("case", range(len(CASES)))
def test_derivatives_match_independent_reference(case: int) -> None:
    x, delta, t_cmd, mu = CASES[case]
    dx_ref, fx_ref, fy_ref = reference_rhs(x, delta, t_cmd, mu, P)
    np.testing.assert_allclose(derivatives(x, delta, t_cmd, mu, P), dx_ref, rtol=1e-12, atol=1e-9)
    fx, fy = tyre_forces(x, delta, mu, P)
    np.testing.assert_allclose(fx, fx_ref, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(fy, fy_ref, rtol=1e-12, atol=1e-9)
    out = np.empty(N_STATE)
    derivatives_nb(x, delta, t_cmd, mu, PA, out)
    np.testing.assert_allclose(out, dx_ref, rtol=1e-12, atol=1e-9)


def test_reference_cases_exercise_the_nonlinearities() -> None:
    """Guard that the cases above hit the v_min floor, the torque clip and the force clip."""
    x, delta, _, _ = CASES[1]
    vx_w = x[0] - P.y_pos * x[3]
    vy_w = x[1] + P.x_pos * x[3]
    steer = np.array([delta, delta, 0, 0])
    v_l = vx_w * np.cos(steer) + vy_w * np.sin(steer)
    assert np.any(v_l < P.v_min)
    assert np.any(np.abs(CASES[1][2]) > P.t_max)
    x, _, _, mu = CASES[2]
    assert np.any(np.abs(x[6:] / P.r_eff) > P.lam * mu * P.fz)


def test_straight_coasting_matches_analytic_solution() -> None:
    v0, t_end = 35.0, 20.0
    a = 0.5 * P.rho * P.cd_a
    b = P.c_rr * P.m * P.g
    theta0 = math.atan(v0 * math.sqrt(a / b))
    k = math.sqrt(a * b) / P.m
    x = initial_state(v0)
    for step in range(1, 21):  # 20 × 1 s
        advance_nb(x, 0.0, np.zeros(4), 1.0, PA, 1e-3, 1000)
        t = float(step)
        v_exact = math.sqrt(b / a) * math.tan(theta0 - k * t)  # m v' = -a v^2 - b
        x_exact = (P.m / a) * math.log(math.cos(theta0 - k * t) / math.cos(theta0))
        assert x[S_VX] == pytest.approx(v_exact, rel=1e-6)
        assert x[S_X] == pytest.approx(x_exact, rel=1e-6)
        assert x[S_VY] == 0.0 and x[S_R] == 0.0 and x[S_Y] == 0.0 and x[S_PSI] == 0.0
    assert t_end == 20.0 and x[S_VX] < 0.8 * v0  # the resistances did act


def _run(x0: np.ndarray, delta: np.ndarray, t_cmd: np.ndarray, mu: float) -> np.ndarray:
    x = x0.copy()
    out = np.empty((len(delta), N_STATE))
    for k in range(len(delta)):
        advance_nb(x, float(delta[k]), t_cmd[k], mu, PA, 1e-3, 10)
        out[k] = x
    return out


def test_mirror_symmetry() -> None:
    t = np.arange(0, 6.0, 0.01)
    delta = np.deg2rad(2.0) * np.sin(2 * np.pi * 0.5 * t) * (t > 0.5)
    torque = np.outer(np.minimum(t, 2.0), [150.0, 40.0, 120.0, -30.0])  # asymmetric
    mirrored = torque[:, [1, 0, 3, 2]]
    x0 = initial_state(25.0)
    a = _run(x0, delta, torque, 0.6)
    b = _run(x0, -delta, mirrored, 0.6)
    assert np.max(np.abs(a[:, S_R])) > 0.1  # a real manoeuvre
    for idx in (S_VX, S_X):
        np.testing.assert_allclose(b[:, idx], a[:, idx], rtol=1e-10, atol=1e-9)
    for idx in (S_VY, S_PSI, S_R, S_Y):
        np.testing.assert_allclose(b[:, idx], -a[:, idx], rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(b[:, S_TACT:], a[:, S_TACT:][:, [1, 0, 3, 2]], atol=1e-9)


def test_linear_range_steady_yaw_rate() -> None:
    v, delta, mu = 20.0, math.radians(0.5), 1.0
    # drive torque balancing the resistances at v, split over four wheels
    f_res = 0.5 * P.rho * P.cd_a * v**2 + P.c_rr * P.m * P.g
    t_cmd = np.full(4, f_res * P.r_eff / 4)
    x = initial_state(v)
    x[S_TACT:] = t_cmd
    advance_nb(x, delta, t_cmd, mu, PA, 1e-3, 8000)
    dx = derivatives(x, delta, t_cmd, mu, P)
    assert abs(dx[S_R]) < 1e-3 * abs(x[S_R]) and abs(dx[S_VY]) < 1e-4  # quasi-steady
    # linearised tyres: C_alpha,i = B_i C D_i = B_i C lambda_i mu F_z,i (slope of MF at 0)
    length = P.lf + P.lr
    fz_f = P.m * P.g * P.lr / (2 * length)
    fz_r = P.m * P.g * P.lf / (2 * length)
    c_f = 2 * P.b_f * P.c_shape * P.lambda_f * mu * fz_f
    c_r = 2 * P.b_r * P.c_shape * P.lambda_r * mu * fz_r
    k_us = (P.m / length) * (P.lr / c_f - P.lf / c_r)
    assert k_us > 0  # the paper set understeers in the linear range
    vx = x[S_VX]
    r_ss = vx * delta / (length + k_us * vx**2)
    assert x[S_R] == pytest.approx(r_ss, rel=0.02)
    # and it is clearly different from the neutral-steer value (the test can tell)
    assert abs(x[S_R] - vx * delta / length) > 0.1 * r_ss


def test_tyre_slope_at_zero_slip_is_bcd() -> None:
    x = initial_state(30.0)
    x[S_VY] = -30.0 * 1e-4  # small positive slip angle on every wheel: alpha = atan(-vy... )
    _, fy = tyre_forces(x, 0.0, 0.7, P)
    alpha = slip_angles(x, 0.0, P)
    c_alpha = P.b * P.c_shape * P.lam * 0.7 * P.fz
    np.testing.assert_allclose(fy, -c_alpha * alpha, rtol=1e-6)


def test_friction_limit_ramp_steer_understeers() -> None:
    mu, v_target = 0.3, 15.0
    n = 4000  # 40 s ramp 0 -> 12 deg road-wheel (quasi-steady)
    x = initial_state(v_target)
    ay = np.empty(n)
    beta = np.empty(n)
    t_rear = 0.0
    for k in range(n):
        delta = math.radians(12.0) * k / n
        t_rear += 5.0 * (v_target - x[S_VX])  # integral speed hold, rear-wheel drive
        t_rear = min(max(t_rear, -300.0), 300.0)
        t_cmd = np.array([0.0, 0.0, t_rear, t_rear])
        advance_nb(x, delta, t_cmd, mu, PA, 1e-3, 10)
        dx = derivatives(x, delta, t_cmd, mu, P)
        ay[k] = dx[S_VY] + x[S_VX] * x[S_R]  # lateral acceleration at the C.G.
        beta[k] = sideslip(x)
    lam_max = max(P.lambda_f, P.lambda_r)
    assert np.max(np.abs(ay)) <= lam_max * mu * P.g
    # understeer at the limit: the front axle caps a_y near lambda_f mu g, clearly below the
    # lambda_r mu g the rear could still give (quasi-steady, so allow a few per cent)
    assert 0.95 * P.lambda_f * mu * P.g < np.max(ay) < 1.05 * P.lambda_f * mu * P.g
    assert np.max(ay) < 0.92 * P.lambda_r * mu * P.g
    assert abs(x[S_VX] - v_target) < 0.5
    alpha = slip_angles(x, delta, P)
    assert np.all(np.abs(alpha[:2]) > peak_slip_angle(P.b_f, P.c_shape, P.e_curv))  # front past
    assert np.all(np.abs(alpha[2:]) < peak_slip_angle(P.b_r, P.c_shape, P.e_curv))  # rear below
    assert np.max(np.abs(beta)) < BETA_MAX


def test_rk4_fourth_order() -> None:
    x0 = np.array([20.0, 0.5, 0.1, 0.3, 0.0, 0.0, 0.0, 50.0, 100.0, 150.0])
    delta, t_cmd, mu, t_end = 0.04, np.array([200.0, 200.0, 250.0, 150.0]), 1.0, 0.4

    def solve(dt: float) -> np.ndarray:
        x = x0.copy()
        advance_nb(x, delta, t_cmd, mu, PA, dt, int(round(t_end / dt)))
        return x

    scale = np.array([1, 1, 1, 1, 10, 10, 100, 100, 100, 100], dtype=float)
    ref = solve(5e-5)
    e1 = np.linalg.norm((solve(4e-3) - ref) / scale)
    e2 = np.linalg.norm((solve(2e-3) - ref) / scale)
    assert e2 > 1e-11  # well above the reference's own error and round-off
    assert e1 / e2 >= 12.0


@pytest.mark.parametrize("tau", [0.02, 0.05])
def test_motor_lag_63_percent_at_tau(tau: float) -> None:
    prm = P.replace(tau_m=tau)
    pa = prm.as_array()
    for cmd, final in ((500.0, 500.0), (-5000.0, -prm.t_max)):
        x = initial_state(20.0)
        advance_nb(x, 0.0, np.full(4, cmd), 1.0, pa, 1e-3, int(round(tau / 1e-3)))
        np.testing.assert_allclose(x[S_TACT:] / final, 1 - math.exp(-1), rtol=0.02)


@pytest.mark.parametrize("n", [1, 6, 37])  # 37 covers the vectorised body and its remainder
def test_batch_equals_single(n: int) -> None:
    rng = np.random.default_rng(3)
    xb = np.tile(initial_state(25.0), (n, 1))
    xb[:, S_VY] = rng.uniform(-0.5, 0.5, n)
    xb[:, S_R] = rng.uniform(-0.3, 0.3, n)
    xb[:, S_TACT:] = rng.uniform(-300, 300, (n, 4))
    delta = rng.uniform(-0.05, 0.05, n)
    t_cmd = rng.uniform(-800, 800, (n, 4))
    mu = rng.uniform(0.3, 1.0, n)
    singles = xb.copy()
    for k in range(n):
        advance_nb(singles[k], delta[k], t_cmd[k], mu[k], PA, 1e-3, 50)
    batch = xb.copy()
    advance_batch(batch, delta, t_cmd, mu, P, 1e-3, 50)
    np.testing.assert_allclose(batch, singles, rtol=0, atol=1e-12)
    looped = xb.copy()
    advance_batch_loop_nb(looped, delta, t_cmd, mu, PA, 1e-3, 50)
    np.testing.assert_allclose(looped, singles, rtol=0, atol=1e-12)
    one = xb[:1].copy()
    advance_batch_nb(one, delta[:1], t_cmd[:1], mu[:1], PA, 1e-3, 50)
    np.testing.assert_allclose(one[0], singles[0], rtol=0, atol=1e-12)
    # the copying wrapper gives the same and leaves its input alone
    x_in = xb[-1].copy()
    np.testing.assert_allclose(
        advance(x_in, delta[-1], t_cmd[-1], mu[-1], P, 1e-3, 50), singles[-1], atol=1e-12
    )
    assert np.array_equal(x_in, xb[-1])
    # batch derivatives agree row by row
    d = derivatives(xb, delta, t_cmd, mu, P)
    for k in range(n):
        np.testing.assert_allclose(d[k], derivatives(xb[k], delta[k], t_cmd[k], mu[k], P))


def test_sideslip_and_wrapper_validation() -> None:
    x = initial_state(10.0)
    x[S_VY] = 10.0 * math.tan(math.radians(9.0))
    assert sideslip(x) == pytest.approx(math.radians(9.0))
    assert sideslip(np.stack([x, initial_state(5.0)])).shape == (2,)
    with pytest.raises(ValueError, match="mu"):
        derivatives(x, 0.0, np.zeros(4), 1.6, P)
    with pytest.raises(ValueError, match="mu"):
        advance(x, 0.0, np.zeros(4), 0.0, P)
    with pytest.raises(ValueError, match="t_cmd"):
        derivatives(x, 0.0, np.zeros(3), 1.0, P)
    with pytest.raises(ValueError, match="x"):
        derivatives(np.zeros(9), 0.0, np.zeros(4), 1.0, P)
    bad = x.copy()
    bad[0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        derivatives(bad, 0.0, np.zeros(4), 1.0, P)
    with pytest.raises(ValueError, match="n_steps"):
        advance(x, 0.0, np.zeros(4), 1.0, P, 1e-3, -1)


def test_termination_predicate() -> None:
    """|β| > 8° or any non-finite component terminates; NaN does not slip through."""
    x = initial_state(20.0)
    assert not is_terminated_nb(x)
    for beta_deg, expected in ((7.99, False), (-7.99, False), (8.01, True), (-8.01, True)):
        x[S_VY] = 20.0 * math.tan(math.radians(beta_deg))
        assert is_terminated_nb(x) is expected, beta_deg
    for j in range(N_STATE):
        for bad in (np.nan, np.inf, -np.inf):
            y = initial_state(20.0)
            y[j] = bad
            assert is_terminated_nb(y), (j, bad)
    # the open-loop runner stops on a state that became non-finite
    x0 = initial_state(20.0)
    x0[S_TACT] = np.nan
    states = np.zeros((4, N_STATE))
    done = run_inputs_nb(x0, np.zeros(3), np.zeros((3, 4)), 1.0, PA, 1e-3, 10, states)
    assert done == 1


def test_elementary_functions_match_libm() -> None:
    """The vectorisable atan/sin used by the kernels agree with libm to a few ulp."""
    xs = np.concatenate([np.linspace(-60, 60, 20001), np.geomspace(1e-12, 1e6, 2001)])
    xs = np.concatenate([xs, -xs, [0.0, 0.66, 2.41421356237309504880]])
    for v in xs:
        ref = math.atan(v)
        assert abs(atan_nb(v) - ref) <= 2 * np.spacing(abs(ref)) + 1e-300, v
    for v in np.concatenate([np.linspace(-3.2, 3.2, 20001), np.geomspace(1e-12, 3.2, 2001)]):
        ref = math.sin(v)
        assert abs(sin_nb(v) - ref) <= 2 * np.spacing(max(abs(ref), 1e-300)) + 1e-300, v
