"""Six-state four-wheel vehicle plant with motor lag (SPEC.md §3).

State (float64, single vehicle ``(10,)``, batch ``(N, 10)``)::

    [vx, vy, psi, r, X, Y, Tact_FL, Tact_FR, Tact_RL, Tact_RR]
     m/s m/s rad rad/s m  m  N m ...

ISO 8855 axes (x forward, y left, yaw counter-clockwise), wheel order FL, FR, RL, RR.
Inputs: road-wheel steering angle ``delta`` (rad, both front wheels), commanded wheel torques
``t_cmd`` (4,) N m, road friction ``mu`` (-). ``p`` is ``VehicleParams.as_array()``.

The ``*_nb`` functions are numba kernels (no validation, callable from other njit code); the
plain functions below them are validated numpy-facing wrappers accepting single or batch arrays.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from tv_sim.params import (
    N_PARAMS,
    P_BF,
    P_BR,
    P_C,
    P_CDA,
    P_CRR,
    P_E,
    P_G,
    P_IZ,
    P_LAMF,
    P_LAMR,
    P_LF,
    P_LR,
    P_M,
    P_REFF,
    P_RHO,
    P_TAUM,
    P_TF,
    P_TMAX,
    P_TR,
    P_VMIN,
    VehicleParams,
    validate_mu,
)
from tv_sim.tyre import atan_nb, sin_nb

__all__ = [
    "BETA_MAX",
    "N_STATE",
    "S_PSI",
    "S_R",
    "S_TACT",
    "S_VX",
    "S_VY",
    "S_X",
    "S_Y",
    "body_forces_nb",
    "derivatives",
    "derivatives_nb",
    "initial_state",
    "initial_state_batch",
    "is_terminated_nb",
    "sideslip",
    "sideslip_nb",
    "slip_angles",
    "slip_angles_nb",
    "tyre_forces",
    "tyre_forces_nb",
]

S_VX = 0
S_VY = 1
S_PSI = 2
S_R = 3
S_X = 4
S_Y = 5
S_TACT = 6  # first of the four actual motor torques
N_STATE = 10

BETA_MAX = float(np.deg2rad(8.0))
"""Sideslip magnitude that terminates a run, rad (|β| > 8°)."""

# Columns of the per-wheel constant table wc (4, N_WC) used by the kernels.
_WX, _WY, _WD, _WB, _WCOS, _WSIN = 0, 1, 2, 3, 4, 5
N_WC = 6


# --------------------------------------------------------------------------- numba kernels
@numba.njit(cache=True, error_model="numpy")
def wheel_constants_nb(delta: float, mu: float, p: np.ndarray, wc: np.ndarray) -> None:
    """Fill ``wc`` (4, 6) with x_i, y_i, D_i = λ_i μ F_z,i, B_i, cos δ_i, sin δ_i per wheel."""
    lf = p[P_LF]
    lr = p[P_LR]
    w = p[P_M] * p[P_G] / (2.0 * (lf + lr))
    cd = math.cos(delta)
    sd = math.sin(delta)
    for i in range(4):
        front = i < 2
        left = i % 2 == 0
        if front:
            wc[i, _WX] = lf
            wc[i, _WY] = 0.5 * p[P_TF] if left else -0.5 * p[P_TF]
            wc[i, _WD] = p[P_LAMF] * mu * w * lr
            wc[i, _WB] = p[P_BF]
            wc[i, _WCOS] = cd
            wc[i, _WSIN] = sd
        else:
            wc[i, _WX] = -lr
            wc[i, _WY] = 0.5 * p[P_TR] if left else -0.5 * p[P_TR]
            wc[i, _WD] = p[P_LAMR] * mu * w * lf
            wc[i, _WB] = p[P_BR]
            wc[i, _WCOS] = 1.0
            wc[i, _WSIN] = 0.0


@numba.njit(cache=True, error_model="numpy", inline="always")
def _wheel_force(
    vl: float,
    vc: float,
    tact: float,
    d: float,
    b: float,
    c: float,
    e: float,
    vmin: float,
    inv_reff: float,
) -> tuple[float, float]:
    """Wheel-frame (f_x, f_y), N, from wheel-frame velocity (vl, vc) and actual torque."""
    alpha = atan_nb(vc / max(vl, vmin))  # == atan2(vc, max(vl, vmin)): denominator > 0
    ba = b * alpha
    fy0 = -d * sin_nb(c * atan_nb(ba - e * (ba - atan_nb(ba))))
    fx = tact * inv_reff
    if fx > d:
        fx = d
    elif fx < -d:
        fx = -d
    q = fx / d
    arg = 1.0 - q * q
    if arg < 0.0:
        arg = 0.0
    return fx, fy0 * math.sqrt(arg)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _front_wheel(
    vx: float,
    vy: float,
    r: float,
    xi: float,
    yi: float,
    cd: float,
    sd: float,
    tact: float,
    d: float,
    b: float,
    c: float,
    e: float,
    vmin: float,
    inv_reff: float,
) -> tuple[float, float, float, float]:
    """Steered wheel: wheel-frame (f_x, f_y) and body-frame (F_x, F_y), N."""
    vxi = vx - yi * r
    vyi = vy + xi * r
    vl = vxi * cd + vyi * sd
    vc = -vxi * sd + vyi * cd
    fx, fy = _wheel_force(vl, vc, tact, d, b, c, e, vmin, inv_reff)
    return fx, fy, fx * cd - fy * sd, fx * sd + fy * cd


@numba.njit(cache=True, error_model="numpy", inline="always")
def _rear_wheel(
    vx: float,
    vy: float,
    r: float,
    xi: float,
    yi: float,
    tact: float,
    d: float,
    b: float,
    c: float,
    e: float,
    vmin: float,
    inv_reff: float,
) -> tuple[float, float]:
    """Unsteered wheel: (f_x, f_y), N (wheel frame == body frame)."""
    return _wheel_force(vx - yi * r, vy + xi * r, tact, d, b, c, e, vmin, inv_reff)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _body_core(
    vx: float,
    vy: float,
    r: float,
    ta0: float,
    ta1: float,
    ta2: float,
    ta3: float,
    d0: float,
    d1: float,
    d2: float,
    d3: float,
    cd: float,
    sd: float,
    lf: float,
    lr: float,
    hf: float,
    hr: float,
    bf: float,
    br: float,
    c: float,
    e: float,
    vmin: float,
    inv_reff: float,
    m: float,
    iz: float,
    k_aero: float,
    f_roll: float,
) -> tuple[float, float, float]:
    """(v̇x, v̇y, ṙ) from the velocities, actual torques, peak forces D_i and geometry
    (hf, hr: half tracks). Pure arithmetic (vectorisable); shared by single and batch."""
    _, _, bx0, by0 = _front_wheel(vx, vy, r, lf, hf, cd, sd, ta0, d0, bf, c, e, vmin, inv_reff)
    _, _, bx1, by1 = _front_wheel(vx, vy, r, lf, -hf, cd, sd, ta1, d1, bf, c, e, vmin, inv_reff)
    bx2, by2 = _rear_wheel(vx, vy, r, -lr, hr, ta2, d2, br, c, e, vmin, inv_reff)
    bx3, by3 = _rear_wheel(vx, vy, r, -lr, -hr, ta3, d3, br, c, e, vmin, inv_reff)
    sfx = ((bx0 + bx1) + bx2) + bx3
    sfy = ((by0 + by1) + by2) + by3
    mz = ((lf * by0 - hf * bx0) + (lf * by1 + hf * bx1)) + (
        (-lr * by2 - hr * bx2) + (-lr * by3 + hr * bx3)
    )
    fr = f_roll
    if vx < 0.0:
        fr = -f_roll
    elif vx == 0.0:
        fr = 0.0
    f_res = k_aero * vx * abs(vx) + fr
    return vy * r + (sfx - f_res) / m, -vx * r + sfy / m, mz / iz


@numba.njit(cache=True, error_model="numpy")
def _tyres(x: np.ndarray, wc: np.ndarray, p: np.ndarray, fx: np.ndarray, fy: np.ndarray) -> None:
    """Wheel-frame tyre forces (4,) into fx, fy from state x and wheel table wc."""
    vx = x[0]
    vy = x[1]
    r = x[3]
    c = p[P_C]
    e = p[P_E]
    vmin = p[P_VMIN]
    inv_reff = 1.0 / p[P_REFF]
    for i in range(2):
        fx[i], fy[i], _, _ = _front_wheel(
            vx,
            vy,
            r,
            wc[i, _WX],
            wc[i, _WY],
            wc[i, _WCOS],
            wc[i, _WSIN],
            x[6 + i],
            wc[i, _WD],
            wc[i, _WB],
            c,
            e,
            vmin,
            inv_reff,
        )
    for i in range(2, 4):
        fx[i], fy[i] = _rear_wheel(
            vx,
            vy,
            r,
            wc[i, _WX],
            wc[i, _WY],
            x[6 + i],
            wc[i, _WD],
            wc[i, _WB],
            c,
            e,
            vmin,
            inv_reff,
        )


@numba.njit(cache=True, error_model="numpy")
def _rhs(x: np.ndarray, tcl: np.ndarray, wc: np.ndarray, p: np.ndarray, dx: np.ndarray) -> None:
    """Right-hand side into dx given clipped torque commands tcl (4,) and wheel table wc."""
    vx = x[0]
    vy = x[1]
    psi = x[2]
    r = x[3]
    m = p[P_M]
    dvx, dvy, dr = _body_core(
        vx,
        vy,
        r,
        x[6],
        x[7],
        x[8],
        x[9],
        wc[0, _WD],
        wc[1, _WD],
        wc[2, _WD],
        wc[3, _WD],
        wc[0, _WCOS],
        wc[0, _WSIN],
        p[P_LF],
        p[P_LR],
        0.5 * p[P_TF],
        0.5 * p[P_TR],
        p[P_BF],
        p[P_BR],
        p[P_C],
        p[P_E],
        p[P_VMIN],
        1.0 / p[P_REFF],
        m,
        p[P_IZ],
        0.5 * p[P_RHO] * p[P_CDA],
        p[P_CRR] * m * p[P_G],
    )
    cp = math.cos(psi)
    sp = math.sin(psi)
    inv_tau = 1.0 / p[P_TAUM]
    dx[0] = dvx
    dx[1] = dvy
    dx[2] = r
    dx[3] = dr
    dx[4] = vx * cp - vy * sp
    dx[5] = vx * sp + vy * cp
    for i in range(4):
        dx[6 + i] = (tcl[i] - x[6 + i]) * inv_tau


@numba.njit(cache=True, error_model="numpy")
def clip_torque_nb(t_cmd: np.ndarray, p: np.ndarray, tcl: np.ndarray) -> None:
    """tcl = clip(t_cmd, ±T_max), (4,) N m."""
    tmax = p[P_TMAX]
    for i in range(4):
        t = t_cmd[i]
        if t > tmax:
            t = tmax
        elif t < -tmax:
            t = -tmax
        tcl[i] = t


@numba.njit(cache=True, error_model="numpy")
def tyre_forces_nb(
    x: np.ndarray, delta: float, mu: float, p: np.ndarray, fx_out: np.ndarray, fy_out: np.ndarray
) -> None:
    """Wheel-frame longitudinal and lateral tyre forces (4,) each, N, written in place."""
    wc = np.empty((4, N_WC))
    wheel_constants_nb(delta, mu, p, wc)
    _tyres(x, wc, p, fx_out, fy_out)


@numba.njit(cache=True, error_model="numpy")
def derivatives_nb(
    x: np.ndarray, delta: float, t_cmd: np.ndarray, mu: float, p: np.ndarray, dx_out: np.ndarray
) -> None:
    """State derivative (10,) of one vehicle written into ``dx_out``."""
    wc = np.empty((4, N_WC))
    wheel_constants_nb(delta, mu, p, wc)
    tcl = np.empty(4)
    clip_torque_nb(t_cmd, p, tcl)
    _rhs(x, tcl, wc, p, dx_out)


@numba.njit(cache=True, error_model="numpy")
def slip_angles_nb(x: np.ndarray, delta: float, p: np.ndarray, alpha_out: np.ndarray) -> None:
    """Slip angles α_i (4,), rad, with the v_min floor on the wheel longitudinal speed."""
    wc = np.empty((4, N_WC))
    wheel_constants_nb(delta, 1.0, p, wc)
    for i in range(4):
        cd = wc[i, _WCOS]
        sd = wc[i, _WSIN]
        vxi = x[0] - wc[i, _WY] * x[3]
        vyi = x[1] + wc[i, _WX] * x[3]
        vl = vxi * cd + vyi * sd
        vc = -vxi * sd + vyi * cd
        alpha_out[i] = atan_nb(vc / max(vl, p[P_VMIN]))


@numba.njit(cache=True, error_model="numpy")
def body_forces_nb(
    fx: np.ndarray, fy: np.ndarray, delta: float, p: np.ndarray, out: np.ndarray
) -> None:
    """C.G. forces from wheel-frame tyre forces, N and N m.

    out = [Σ F_x,i, Σ F_y,i, Σ (x_i F_y,i − y_i F_x,i)] with body-frame F_x,i, F_y,i.
    """
    wc = np.empty((4, N_WC))
    wheel_constants_nb(delta, 1.0, p, wc)
    sfx = 0.0
    sfy = 0.0
    mz = 0.0
    for i in range(4):
        bx = fx[i] * wc[i, _WCOS] - fy[i] * wc[i, _WSIN]
        by = fx[i] * wc[i, _WSIN] + fy[i] * wc[i, _WCOS]
        sfx += bx
        sfy += by
        mz += wc[i, _WX] * by - wc[i, _WY] * bx
    out[0] = sfx
    out[1] = sfy
    out[2] = mz


@numba.njit(cache=True, error_model="numpy")
def sideslip_nb(x: np.ndarray) -> float:
    """Sideslip β = atan2(vy, vx), rad."""
    return math.atan2(x[1], x[0])


@numba.njit(cache=True, error_model="numpy")
def is_terminated_nb(x: np.ndarray) -> bool:
    """True when |β| > BETA_MAX (8°)."""
    return abs(math.atan2(x[1], x[0])) > BETA_MAX


# --------------------------------------------------------------------------- numpy wrappers
def initial_state(v0: float) -> np.ndarray:
    """Single-vehicle state (10,) driving straight at ``v0`` m/s, everything else zero."""
    x = np.zeros(N_STATE)
    x[S_VX] = _finite_scalar(v0, "v0")
    return x


def initial_state_batch(v0: float | np.ndarray, n: int | None = None) -> np.ndarray:
    """Batch state (N, 10); ``v0`` scalar (needs ``n``) or (N,) per-vehicle speeds, m/s."""
    v = np.asarray(v0, dtype=np.float64)
    if v.ndim == 0:
        if n is None or n < 1:
            raise ValueError("initial_state_batch: n must be >= 1 when v0 is a scalar")
        v = np.full(int(n), float(v))
    elif v.ndim != 1 or (n is not None and v.shape[0] != n):
        raise ValueError(f"initial_state_batch: v0 must be a scalar or shape (N,), got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError("initial_state_batch: v0 must be finite")
    x = np.zeros((v.shape[0], N_STATE))
    x[:, S_VX] = v
    return x


def params_array(params: VehicleParams | np.ndarray) -> np.ndarray:
    """Return the float64 params vector for either a VehicleParams or an existing array."""
    if isinstance(params, VehicleParams):
        return params.as_array()
    p = np.ascontiguousarray(params, dtype=np.float64)
    if p.shape != (N_PARAMS,):
        raise ValueError(f"params must be VehicleParams or shape ({N_PARAMS},), got {p.shape}")
    return p


def _finite_scalar(v: float, name: str) -> float:
    f = float(v)
    if not math.isfinite(f):
        raise ValueError(f"{name} = {v!r} must be finite")
    return f


def _as_batch(
    x: np.ndarray,
    delta: float | np.ndarray,
    t_cmd: np.ndarray | None,
    mu: float | np.ndarray,
) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Validate and broadcast inputs to batch form; returns (single, X, delta, t_cmd, mu)."""
    xa = np.asarray(x, dtype=np.float64)
    single = xa.ndim == 1
    if single:
        if xa.shape != (N_STATE,):
            raise ValueError(f"x must have shape ({N_STATE},) or (N, {N_STATE}), got {xa.shape}")
        xa = xa[None, :]
    elif xa.ndim != 2 or xa.shape[1] != N_STATE:
        raise ValueError(f"x must have shape ({N_STATE},) or (N, {N_STATE}), got {xa.shape}")
    n = xa.shape[0]
    if not np.all(np.isfinite(xa)):
        raise ValueError("x contains non-finite values")
    d = np.asarray(delta, dtype=np.float64)
    if d.ndim == 0:
        d = np.full(n, float(d))
    elif d.shape != (n,):
        raise ValueError(f"delta must be a scalar or shape ({n},), got {d.shape}")
    if not np.all(np.isfinite(d)):
        raise ValueError("delta contains non-finite values")
    if t_cmd is None:
        t = np.zeros((n, 4))
    else:
        t = np.asarray(t_cmd, dtype=np.float64)
        if t.shape == (4,):
            t = np.broadcast_to(t, (n, 4))
        elif t.shape != (n, 4):
            raise ValueError(f"t_cmd must have shape (4,) or ({n}, 4), got {t.shape}")
        if not np.all(np.isfinite(t)):
            raise ValueError("t_cmd contains non-finite values")
    mu_a = validate_mu(mu)
    if mu_a.ndim == 0:
        mu_a = np.full(n, float(mu_a))
    elif mu_a.shape != (n,):
        raise ValueError(f"mu must be a scalar or shape ({n},), got {mu_a.shape}")
    return (
        single,
        np.ascontiguousarray(xa),
        np.ascontiguousarray(d),
        np.ascontiguousarray(t),
        np.ascontiguousarray(mu_a),
    )


@numba.njit(cache=True, error_model="numpy")
def _derivatives_batch_nb(
    x: np.ndarray,
    delta: np.ndarray,
    t_cmd: np.ndarray,
    mu: np.ndarray,
    p: np.ndarray,
    out: np.ndarray,
) -> None:
    for k in range(x.shape[0]):
        derivatives_nb(x[k], delta[k], t_cmd[k], mu[k], p, out[k])


@numba.njit(cache=True, error_model="numpy")
def _tyre_forces_batch_nb(
    x: np.ndarray, delta: np.ndarray, mu: np.ndarray, p: np.ndarray, fx: np.ndarray, fy: np.ndarray
) -> None:
    for k in range(x.shape[0]):
        tyre_forces_nb(x[k], delta[k], mu[k], p, fx[k], fy[k])


@numba.njit(cache=True, error_model="numpy")
def _slip_angles_batch_nb(x: np.ndarray, delta: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    for k in range(x.shape[0]):
        slip_angles_nb(x[k], delta[k], p, out[k])


def derivatives(
    x: np.ndarray,
    delta: float | np.ndarray,
    t_cmd: np.ndarray,
    mu: float | np.ndarray,
    params: VehicleParams | np.ndarray,
) -> np.ndarray:
    """State derivative, same shape as ``x`` ((10,) or (N, 10)); SI units per component."""
    single, xa, d, t, m = _as_batch(x, delta, t_cmd, mu)
    out = np.empty_like(xa)
    _derivatives_batch_nb(xa, d, t, m, params_array(params), out)
    return out[0] if single else out


def tyre_forces(
    x: np.ndarray,
    delta: float | np.ndarray,
    mu: float | np.ndarray,
    params: VehicleParams | np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Wheel-frame tyre forces (f_x, f_y), N, each (4,) or (N, 4)."""
    single, xa, d, _, m = _as_batch(x, delta, None, mu)
    fx = np.empty((xa.shape[0], 4))
    fy = np.empty((xa.shape[0], 4))
    _tyre_forces_batch_nb(xa, d, m, params_array(params), fx, fy)
    return (fx[0], fy[0]) if single else (fx, fy)


def slip_angles(
    x: np.ndarray, delta: float | np.ndarray, params: VehicleParams | np.ndarray
) -> np.ndarray:
    """Slip angles α_i, rad, (4,) or (N, 4)."""
    single, xa, d, _, _ = _as_batch(x, delta, None, 1.0)
    out = np.empty((xa.shape[0], 4))
    _slip_angles_batch_nb(xa, d, params_array(params), out)
    return out[0] if single else out


def sideslip(x: np.ndarray) -> float | np.ndarray:
    """Sideslip β = atan2(vy, vx), rad: float for (10,), (N,) for (N, 10)."""
    xa = np.asarray(x, dtype=np.float64)
    if xa.shape == (N_STATE,):
        return float(np.arctan2(xa[S_VY], xa[S_VX]))
    if xa.ndim == 2 and xa.shape[1] == N_STATE:
        return np.arctan2(xa[:, S_VY], xa[:, S_VX])
    raise ValueError(f"x must have shape ({N_STATE},) or (N, {N_STATE}), got {xa.shape}")
