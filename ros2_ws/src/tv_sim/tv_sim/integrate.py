"""Fixed-step RK4 integration of the plant, single vehicle and batch (SPEC.md §3).

All kernels advance the state **in place** and return ``None``. Inputs (δ, T_cmd, μ) are held
constant over the ``n_steps`` physics steps of a call (one control period).

The batch kernel ``advance_batch_nb`` works on a structure-of-arrays copy of the batch so that
LLVM vectorises the tyre arithmetic across vehicles (AVX2/AVX-512; ~3× the per-vehicle
throughput of a loop of single-vehicle calls). It evaluates exactly the same floating-point
operations as ``advance_nb`` (shared inline core, no fast-math), so every row equals the
single-vehicle result bitwise; ``advance_batch_loop_nb`` is the plain loop over ``advance_nb``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from tv_sim.params import (
    P_BF,
    P_BR,
    P_C,
    P_CDA,
    P_CRR,
    P_E,
    P_G,
    P_IZ,
    P_LF,
    P_LR,
    P_M,
    P_REFF,
    P_RHO,
    P_TAUM,
    P_TF,
    P_TR,
    P_VMIN,
    VehicleParams,
)
from tv_sim.vehicle import (
    _WCOS,
    _WD,
    _WSIN,
    N_STATE,
    N_WC,
    _as_batch,
    _body_core,
    _rhs,
    clip_torque_nb,
    params_array,
    wheel_constants_nb,
)

__all__ = [
    "advance",
    "advance_batch",
    "advance_batch_loop_nb",
    "advance_batch_nb",
    "advance_nb",
    "rk4_step_nb",
]


@numba.njit(cache=True, error_model="numpy")
def advance_nb(
    x: np.ndarray,
    delta: float,
    t_cmd: np.ndarray,
    mu: float,
    p: np.ndarray,
    dt: float,
    n_steps: int,
) -> None:
    """Advance one vehicle state ``x`` (10,) in place by ``n_steps`` RK4 steps of ``dt`` s."""
    wc = np.empty((4, N_WC))
    wheel_constants_nb(delta, mu, p, wc)
    tcl = np.empty(4)
    clip_torque_nb(t_cmd, p, tcl)
    ws = np.empty((5, N_STATE))
    k1 = ws[0]
    k2 = ws[1]
    k3 = ws[2]
    k4 = ws[3]
    xt = ws[4]
    h2 = 0.5 * dt
    h6 = dt / 6.0
    for _ in range(n_steps):
        _rhs(x, tcl, wc, p, k1)
        for j in range(N_STATE):
            xt[j] = x[j] + h2 * k1[j]
        _rhs(xt, tcl, wc, p, k2)
        for j in range(N_STATE):
            xt[j] = x[j] + h2 * k2[j]
        _rhs(xt, tcl, wc, p, k3)
        for j in range(N_STATE):
            xt[j] = x[j] + dt * k3[j]
        _rhs(xt, tcl, wc, p, k4)
        for j in range(N_STATE):
            x[j] = x[j] + h6 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


@numba.njit(cache=True, error_model="numpy")
def rk4_step_nb(
    x: np.ndarray, delta: float, t_cmd: np.ndarray, mu: float, p: np.ndarray, dt: float
) -> None:
    """One RK4 step of ``dt`` s on ``x`` (10,), in place."""
    advance_nb(x, delta, t_cmd, mu, p, dt, 1)


@numba.njit(cache=True, error_model="numpy")
def _rhs_soa(
    s: np.ndarray,
    tcl: np.ndarray,
    dpk: np.ndarray,
    cd: np.ndarray,
    sd: np.ndarray,
    p: np.ndarray,
    dx: np.ndarray,
) -> None:
    """Batch right-hand side, structure of arrays: s, dx (10, N); tcl, dpk (4, N); cd, sd (N,)."""
    n = s.shape[1]
    m = p[P_M]
    lf = p[P_LF]
    lr = p[P_LR]
    hf = 0.5 * p[P_TF]
    hr = 0.5 * p[P_TR]
    bf = p[P_BF]
    br = p[P_BR]
    c = p[P_C]
    e = p[P_E]
    vmin = p[P_VMIN]
    inv_reff = 1.0 / p[P_REFF]
    iz = p[P_IZ]
    k_aero = 0.5 * p[P_RHO] * p[P_CDA]
    f_roll = p[P_CRR] * m * p[P_G]
    inv_tau = 1.0 / p[P_TAUM]
    vx_a, vy_a, psi_a, r_a = s[0], s[1], s[2], s[3]
    t0_a, t1_a, t2_a, t3_a = s[6], s[7], s[8], s[9]
    d0_a, d1_a, d2_a, d3_a = dpk[0], dpk[1], dpk[2], dpk[3]
    o0, o1, o2, o3, o4, o5 = dx[0], dx[1], dx[2], dx[3], dx[4], dx[5]
    for k in range(n):  # pure arithmetic: vectorised by LLVM across vehicles
        o0[k], o1[k], o3[k] = _body_core(
            vx_a[k], vy_a[k], r_a[k], t0_a[k], t1_a[k], t2_a[k], t3_a[k],
            d0_a[k], d1_a[k], d2_a[k], d3_a[k], cd[k], sd[k], lf, lr, hf, hr, bf, br, c, e,
            vmin, inv_reff, m, iz, k_aero, f_roll,
        )  # fmt: skip
    for k in range(n):
        vx = vx_a[k]
        vy = vy_a[k]
        cp = math.cos(psi_a[k])
        sp = math.sin(psi_a[k])
        o2[k] = r_a[k]
        o4[k] = vx * cp - vy * sp
        o5[k] = vx * sp + vy * cp
    for i in range(4):
        ti = s[6 + i]
        ci = tcl[i]
        oi = dx[6 + i]
        for k in range(n):
            oi[k] = (ci[k] - ti[k]) * inv_tau


@numba.njit(cache=True, error_model="numpy")
def advance_batch_nb(
    x: np.ndarray,
    delta: np.ndarray,
    t_cmd: np.ndarray,
    mu: np.ndarray,
    p: np.ndarray,
    dt: float,
    n_steps: int,
) -> None:
    """Advance a batch ``x`` (N, 10) in place; delta (N,), t_cmd (N, 4), mu (N,).

    Structure-of-arrays RK4 over all vehicles at once (same arithmetic as :func:`advance_nb`,
    so each row equals the single-vehicle result).
    """
    n = x.shape[0]
    s = np.empty((N_STATE, n))
    for k in range(n):
        for j in range(N_STATE):
            s[j, k] = x[k, j]
    wc = np.empty((4, N_WC))
    tk = np.empty(4)
    dpk = np.empty((4, n))
    tcl = np.empty((4, n))
    cd = np.empty(n)
    sd = np.empty(n)
    for k in range(n):
        wheel_constants_nb(delta[k], mu[k], p, wc)
        clip_torque_nb(t_cmd[k], p, tk)
        for i in range(4):
            dpk[i, k] = wc[i, _WD]
            tcl[i, k] = tk[i]
        cd[k] = wc[0, _WCOS]
        sd[k] = wc[0, _WSIN]
    k1 = np.empty((N_STATE, n))
    k2 = np.empty((N_STATE, n))
    k3 = np.empty((N_STATE, n))
    k4 = np.empty((N_STATE, n))
    xt = np.empty((N_STATE, n))
    h2 = 0.5 * dt
    h6 = dt / 6.0
    for _ in range(n_steps):
        _rhs_soa(s, tcl, dpk, cd, sd, p, k1)
        for j in range(N_STATE):
            for k in range(n):
                xt[j, k] = s[j, k] + h2 * k1[j, k]
        _rhs_soa(xt, tcl, dpk, cd, sd, p, k2)
        for j in range(N_STATE):
            for k in range(n):
                xt[j, k] = s[j, k] + h2 * k2[j, k]
        _rhs_soa(xt, tcl, dpk, cd, sd, p, k3)
        for j in range(N_STATE):
            for k in range(n):
                xt[j, k] = s[j, k] + dt * k3[j, k]
        _rhs_soa(xt, tcl, dpk, cd, sd, p, k4)
        for j in range(N_STATE):
            for k in range(n):
                s[j, k] = s[j, k] + h6 * (k1[j, k] + 2.0 * k2[j, k] + 2.0 * k3[j, k] + k4[j, k])
    for k in range(n):
        for j in range(N_STATE):
            x[k, j] = s[j, k]


@numba.njit(cache=True, error_model="numpy")
def advance_batch_loop_nb(
    x: np.ndarray,
    delta: np.ndarray,
    t_cmd: np.ndarray,
    mu: np.ndarray,
    p: np.ndarray,
    dt: float,
    n_steps: int,
) -> None:
    """Reference batch advance: loops over vehicles calling :func:`advance_nb`."""
    for k in range(x.shape[0]):
        advance_nb(x[k], delta[k], t_cmd[k], mu[k], p, dt, n_steps)


def _check_step(dt: float, n_steps: int) -> tuple[float, int]:
    dt_f = float(dt)
    if not (np.isfinite(dt_f) and dt_f > 0.0):
        raise ValueError(f"dt = {dt!r} must be finite and > 0")
    if isinstance(n_steps, bool) or int(n_steps) != n_steps or n_steps < 0:
        raise ValueError(f"n_steps = {n_steps!r} must be a non-negative integer")
    return dt_f, int(n_steps)


def advance_batch(
    x: np.ndarray,
    delta: float | np.ndarray,
    t_cmd: np.ndarray,
    mu: float | np.ndarray,
    p: VehicleParams | np.ndarray,
    dt: float = 1e-3,
    n_steps: int = 10,
) -> np.ndarray:
    """Validated batch advance. ``x`` (N, 10) float64 C-contiguous is updated in place and
    returned; delta, mu scalar or (N,); t_cmd (4,) or (N, 4)."""
    if not (isinstance(x, np.ndarray) and x.dtype == np.float64 and x.flags.c_contiguous):
        raise ValueError("advance_batch: x must be a C-contiguous float64 array (updated in place)")
    if x.ndim != 2:
        raise ValueError(f"advance_batch: x must have shape (N, {N_STATE}), got {x.shape}")
    dt_f, n = _check_step(dt, n_steps)
    _, _, d, t, m = _as_batch(x, delta, t_cmd, mu)
    advance_batch_nb(x, d, t, m, params_array(p), dt_f, n)
    return x


def advance(
    x: np.ndarray,
    delta: float | np.ndarray,
    t_cmd: np.ndarray,
    mu: float | np.ndarray,
    p: VehicleParams | np.ndarray,
    dt: float = 1e-3,
    n_steps: int = 10,
) -> np.ndarray:
    """Validated advance returning a **new** array (input untouched); single or batch."""
    dt_f, n = _check_step(dt, n_steps)
    single, xa, d, t, m = _as_batch(x, delta, t_cmd, mu)
    xa = xa.copy()
    advance_batch_nb(xa, d, t, m, params_array(p), dt_f, n)
    return xa[0] if single else xa
