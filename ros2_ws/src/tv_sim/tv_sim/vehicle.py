"""Six-state four-wheel vehicle model with motor lag (SPEC.md §3): state layout and the numba
kernels of the state derivative.

State (float64, single vehicle ``(10,)``, batch ``(N, 10)``), indexed by the ``S_*`` constants::

    [vx, vy, psi, r, X, Y, Tact_FL, Tact_FR, Tact_RL, Tact_RR]
     m/s m/s rad rad/s m  m  N m ...

ISO 8855 axes (x forward, y left, yaw counter-clockwise), wheel order FL, FR, RL, RR.
Inputs: road-wheel steering angle ``delta`` (rad, both front wheels), commanded wheel torques
``t_cmd`` (4,) N m, road friction ``mu`` (-). ``p`` is ``VehicleParams.as_array()``.

The tyre forces come from :mod:`tv_sim.tyre`; :mod:`tv_sim.integrate` steps the state with
RK4 and :mod:`tv_sim.plant` is the validated numpy API. The kernels do not validate. Inputs held
over a control period are prepared once (``wheel_constants_nb``, ``clip_torque_nb``, or
``batch_inputs_soa_nb`` for a batch), then ``rhs_nb`` / ``rhs_soa_nb`` evaluate the derivative.
Both share the inline core ``body_accelerations_nb``, so a batch row equals the single vehicle
bitwise.
"""

from __future__ import annotations

import math
from typing import NamedTuple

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
)
from tv_sim.tyre import slip_angle_nb, wheel_forces_nb

__all__ = [
    "BETA_MAX",
    "N_STATE",
    "N_WC",
    "S_PSI",
    "S_R",
    "S_TACT",
    "S_VX",
    "S_VY",
    "S_X",
    "S_Y",
    "ModelConstants",
    "batch_inputs_soa_nb",
    "body_accelerations_nb",
    "clip_torque_nb",
    "derivatives_nb",
    "initial_state",
    "initial_state_batch",
    "is_terminated_nb",
    "model_constants_nb",
    "rhs_nb",
    "rhs_soa_nb",
    "sideslip_nb",
    "slip_angles_nb",
    "tyre_forces_nb",
    "wheel_constants_nb",
]

# --------------------------------------------------------------------------- state layout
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


def initial_state(v0: float) -> np.ndarray:
    """Single-vehicle state (10,) driving straight at ``v0`` m/s, everything else zero."""
    v = float(v0)
    if not math.isfinite(v):
        raise ValueError(f"v0 = {v0!r} must be finite")
    x = np.zeros(N_STATE)
    x[S_VX] = v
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


@numba.njit(cache=True, error_model="numpy")
def sideslip_nb(x: np.ndarray) -> float:
    """Sideslip β = atan2(vy, vx), rad."""
    return math.atan2(x[S_VY], x[S_VX])


@numba.njit(cache=True, error_model="numpy")
def is_terminated_nb(x: np.ndarray) -> bool:
    """The termination predicate of every run: True when a component of ``x`` (10,) is not
    finite or |β| > BETA_MAX (8°)."""
    for j in range(N_STATE):
        if not math.isfinite(x[j]):
            return True
    return not abs(sideslip_nb(x)) <= BETA_MAX


# --------------------------------------------------------------------------- model constants
class ModelConstants(NamedTuple):
    """Constants of the model derived once from ``p`` (:func:`model_constants_nb`)."""

    lf: float  # C.G. to front axle, m
    lr: float  # C.G. to rear axle, m
    hf: float  # half front track, m
    hr: float  # half rear track, m
    b_f: float  # Magic Formula B, front, 1/rad
    b_r: float  # Magic Formula B, rear, 1/rad
    c: float  # Magic Formula C, -
    e: float  # Magic Formula E, -
    v_min: float  # floor of the wheel longitudinal speed in the slip angle, m/s
    inv_reff: float  # 1 / R_eff, 1/m
    m: float  # mass, kg
    iz: float  # yaw inertia, kg m^2
    k_aero: float  # ½ ρ C_d A, kg/m
    f_roll: float  # rolling resistance c_rr m g, N
    inv_tau_m: float  # 1 / τ_m, 1/s


@numba.njit(cache=True, error_model="numpy", inline="always")
def model_constants_nb(p: np.ndarray) -> ModelConstants:
    """:class:`ModelConstants` of the parameter vector ``p``."""
    m = p[P_M]
    return ModelConstants(
        lf=p[P_LF],
        lr=p[P_LR],
        hf=0.5 * p[P_TF],
        hr=0.5 * p[P_TR],
        b_f=p[P_BF],
        b_r=p[P_BR],
        c=p[P_C],
        e=p[P_E],
        v_min=p[P_VMIN],
        inv_reff=1.0 / p[P_REFF],
        m=m,
        iz=p[P_IZ],
        k_aero=0.5 * p[P_RHO] * p[P_CDA],
        f_roll=p[P_CRR] * m * p[P_G],
        inv_tau_m=1.0 / p[P_TAUM],
    )


# --------------------------------------------------------------------------- held inputs
# Columns of the per-wheel table wc (4, N_WC) of the inputs held over a control period.
_WX, _WY, _WD, _WCOS, _WSIN = 0, 1, 2, 3, 4
N_WC = 5


@numba.njit(cache=True, error_model="numpy")
def wheel_constants_nb(delta: float, mu: float, p: np.ndarray, wc: np.ndarray) -> None:
    """Fill ``wc`` (4, N_WC) with x_i, y_i, D_i = λ_i μ F_z,i, cos δ_i, sin δ_i per wheel."""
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
            wc[i, _WCOS] = cd
            wc[i, _WSIN] = sd
        else:
            wc[i, _WX] = -lr
            wc[i, _WY] = 0.5 * p[P_TR] if left else -0.5 * p[P_TR]
            wc[i, _WD] = p[P_LAMR] * mu * w * lf
            wc[i, _WCOS] = 1.0
            wc[i, _WSIN] = 0.0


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
def batch_inputs_soa_nb(
    delta: np.ndarray,
    t_cmd: np.ndarray,
    mu: np.ndarray,
    p: np.ndarray,
    tcl: np.ndarray,
    d_peak: np.ndarray,
    cos_delta: np.ndarray,
    sin_delta: np.ndarray,
) -> None:
    """Held inputs of a batch, structure of arrays: from delta (N,), t_cmd (N, 4), mu (N,) fill
    the clipped commands ``tcl`` (4, N), peak forces ``d_peak`` (4, N) and cos δ, sin δ (N,)."""
    wc = np.empty((4, N_WC))
    tk = np.empty(4)
    for k in range(delta.shape[0]):
        wheel_constants_nb(delta[k], mu[k], p, wc)
        clip_torque_nb(t_cmd[k], p, tk)
        for i in range(4):
            d_peak[i, k] = wc[i, _WD]
            tcl[i, k] = tk[i]
        cos_delta[k] = wc[0, _WCOS]
        sin_delta[k] = wc[0, _WSIN]


# --------------------------------------------------------------------------- body model
@numba.njit(cache=True, error_model="numpy", inline="always")
def _wheel_frame_velocity(
    vx: float, vy: float, r: float, xi: float, yi: float, cd: float, sd: float
) -> tuple[float, float]:
    """(v_l, v_c) of the wheel at (xi, yi) steered by δ (cd = cos δ, sd = sin δ), m/s."""
    vxi = vx - yi * r
    vyi = vy + xi * r
    return vxi * cd + vyi * sd, -vxi * sd + vyi * cd


@numba.njit(cache=True, error_model="numpy", inline="always")
def _front_wheel(
    vx: float,
    vy: float,
    r: float,
    xi: float,
    yi: float,
    cd: float,
    sd: float,
    t_act: float,
    d: float,
    mc: ModelConstants,
) -> tuple[float, float, float, float]:
    """Steered wheel: wheel-frame (f_x, f_y) and body-frame (F_x, F_y), N."""
    vl, vc = _wheel_frame_velocity(vx, vy, r, xi, yi, cd, sd)
    fx, fy = wheel_forces_nb(
        alpha=slip_angle_nb(vl, vc, mc.v_min),
        f_drive=t_act * mc.inv_reff,
        b=mc.b_f,
        c=mc.c,
        e=mc.e,
        d=d,
    )
    return fx, fy, fx * cd - fy * sd, fx * sd + fy * cd


@numba.njit(cache=True, error_model="numpy", inline="always")
def _rear_wheel(
    vx: float, vy: float, r: float, xi: float, yi: float, t_act: float, d: float, mc: ModelConstants
) -> tuple[float, float]:
    """Unsteered wheel: (f_x, f_y), N (wheel frame == body frame)."""
    return wheel_forces_nb(
        alpha=slip_angle_nb(vx - yi * r, vy + xi * r, mc.v_min),
        f_drive=t_act * mc.inv_reff,
        b=mc.b_r,
        c=mc.c,
        e=mc.e,
        d=d,
    )


@numba.njit(cache=True, error_model="numpy", inline="always")
def body_accelerations_nb(
    vx: float,
    vy: float,
    r: float,
    t_act: tuple[float, float, float, float],
    d_peak: tuple[float, float, float, float],
    cos_delta: float,
    sin_delta: float,
    mc: ModelConstants,
) -> tuple[float, float, float]:
    """(v̇x, v̇y, ṙ) from the velocities, the actual torques and peak forces D_i per wheel
    (FL, FR, RL, RR) and the steering angle. Pure arithmetic (vectorisable); shared by the
    single and the batch right-hand side."""
    t0, t1, t2, t3 = t_act
    d0, d1, d2, d3 = d_peak
    lf, lr, hf, hr = mc.lf, mc.lr, mc.hf, mc.hr
    cd, sd = cos_delta, sin_delta
    _, _, bx0, by0 = _front_wheel(vx, vy, r, xi=lf, yi=hf, cd=cd, sd=sd, t_act=t0, d=d0, mc=mc)
    _, _, bx1, by1 = _front_wheel(vx, vy, r, xi=lf, yi=-hf, cd=cd, sd=sd, t_act=t1, d=d1, mc=mc)
    bx2, by2 = _rear_wheel(vx, vy, r, xi=-lr, yi=hr, t_act=t2, d=d2, mc=mc)
    bx3, by3 = _rear_wheel(vx, vy, r, xi=-lr, yi=-hr, t_act=t3, d=d3, mc=mc)
    sfx = ((bx0 + bx1) + bx2) + bx3
    sfy = ((by0 + by1) + by2) + by3
    mz = ((lf * by0 - hf * bx0) + (lf * by1 + hf * bx1)) + (
        (-lr * by2 - hr * bx2) + (-lr * by3 + hr * bx3)
    )
    fr = mc.f_roll
    if vx < 0.0:
        fr = -mc.f_roll
    elif vx == 0.0:
        fr = 0.0
    f_res = mc.k_aero * vx * abs(vx) + fr
    return vy * r + (sfx - f_res) / mc.m, -vx * r + sfy / mc.m, mz / mc.iz


@numba.njit(cache=True, error_model="numpy")
def rhs_nb(x: np.ndarray, tcl: np.ndarray, wc: np.ndarray, p: np.ndarray, dx: np.ndarray) -> None:
    """Right-hand side of one vehicle into dx (10,) given clipped torque commands tcl (4,) and
    the wheel table wc (:func:`wheel_constants_nb`)."""
    mc = model_constants_nb(p)
    vx = x[S_VX]
    vy = x[S_VY]
    psi = x[S_PSI]
    r = x[S_R]
    dvx, dvy, dr = body_accelerations_nb(
        vx=vx,
        vy=vy,
        r=r,
        t_act=(x[S_TACT], x[S_TACT + 1], x[S_TACT + 2], x[S_TACT + 3]),
        d_peak=(wc[0, _WD], wc[1, _WD], wc[2, _WD], wc[3, _WD]),
        cos_delta=wc[0, _WCOS],
        sin_delta=wc[0, _WSIN],
        mc=mc,
    )
    cp = math.cos(psi)
    sp = math.sin(psi)
    dx[S_VX] = dvx
    dx[S_VY] = dvy
    dx[S_PSI] = r
    dx[S_R] = dr
    dx[S_X] = vx * cp - vy * sp
    dx[S_Y] = vx * sp + vy * cp
    for i in range(4):
        dx[S_TACT + i] = (tcl[i] - x[S_TACT + i]) * mc.inv_tau_m


@numba.njit(cache=True, error_model="numpy")
def rhs_soa_nb(
    s: np.ndarray,
    tcl: np.ndarray,
    d_peak: np.ndarray,
    cos_delta: np.ndarray,
    sin_delta: np.ndarray,
    p: np.ndarray,
    dx: np.ndarray,
) -> None:
    """Batch right-hand side, structure of arrays: s, dx (10, N); tcl, d_peak (4, N);
    cos_delta, sin_delta (N,) (:func:`batch_inputs_soa_nb`). Same arithmetic as :func:`rhs_nb`."""
    n = s.shape[1]
    mc = model_constants_nb(p)
    vx_a, vy_a, psi_a, r_a = s[S_VX], s[S_VY], s[S_PSI], s[S_R]
    t0_a, t1_a, t2_a, t3_a = s[S_TACT], s[S_TACT + 1], s[S_TACT + 2], s[S_TACT + 3]
    d0_a, d1_a, d2_a, d3_a = d_peak[0], d_peak[1], d_peak[2], d_peak[3]
    o_vx, o_vy, o_psi, o_r, o_x, o_y = dx[S_VX], dx[S_VY], dx[S_PSI], dx[S_R], dx[S_X], dx[S_Y]
    for k in range(n):  # pure arithmetic: vectorised by LLVM across vehicles
        o_vx[k], o_vy[k], o_r[k] = body_accelerations_nb(
            vx=vx_a[k],
            vy=vy_a[k],
            r=r_a[k],
            t_act=(t0_a[k], t1_a[k], t2_a[k], t3_a[k]),
            d_peak=(d0_a[k], d1_a[k], d2_a[k], d3_a[k]),
            cos_delta=cos_delta[k],
            sin_delta=sin_delta[k],
            mc=mc,
        )
    for k in range(n):
        vx = vx_a[k]
        vy = vy_a[k]
        cp = math.cos(psi_a[k])
        sp = math.sin(psi_a[k])
        o_psi[k] = r_a[k]
        o_x[k] = vx * cp - vy * sp
        o_y[k] = vx * sp + vy * cp
    for i in range(4):
        ti = s[S_TACT + i]
        ci = tcl[i]
        oi = dx[S_TACT + i]
        for k in range(n):
            oi[k] = (ci[k] - ti[k]) * mc.inv_tau_m


@numba.njit(cache=True, error_model="numpy")
def derivatives_nb(
    x: np.ndarray, delta: float, t_cmd: np.ndarray, mu: float, p: np.ndarray, dx_out: np.ndarray
) -> None:
    """State derivative (10,) of one vehicle written into ``dx_out``."""
    wc = np.empty((4, N_WC))
    wheel_constants_nb(delta, mu, p, wc)
    tcl = np.empty(4)
    clip_torque_nb(t_cmd, p, tcl)
    rhs_nb(x, tcl, wc, p, dx_out)


# --------------------------------------------------------------------------- tyre outputs
@numba.njit(cache=True, error_model="numpy")
def tyre_forces_nb(
    x: np.ndarray, delta: float, mu: float, p: np.ndarray, fx_out: np.ndarray, fy_out: np.ndarray
) -> None:
    """Wheel-frame longitudinal and lateral tyre forces (4,) each, N, written in place."""
    wc = np.empty((4, N_WC))
    wheel_constants_nb(delta, mu, p, wc)
    mc = model_constants_nb(p)
    vx = x[S_VX]
    vy = x[S_VY]
    r = x[S_R]
    for i in range(2):
        fx_out[i], fy_out[i], _, _ = _front_wheel(
            vx,
            vy,
            r,
            xi=wc[i, _WX],
            yi=wc[i, _WY],
            cd=wc[i, _WCOS],
            sd=wc[i, _WSIN],
            t_act=x[S_TACT + i],
            d=wc[i, _WD],
            mc=mc,
        )
    for i in range(2, 4):
        fx_out[i], fy_out[i] = _rear_wheel(
            vx, vy, r, xi=wc[i, _WX], yi=wc[i, _WY], t_act=x[S_TACT + i], d=wc[i, _WD], mc=mc
        )


@numba.njit(cache=True, error_model="numpy")
def slip_angles_nb(x: np.ndarray, delta: float, p: np.ndarray, alpha_out: np.ndarray) -> None:
    """Slip angles α_i (4,), rad, with the v_min floor on the wheel longitudinal speed."""
    wc = np.empty((4, N_WC))
    wheel_constants_nb(delta, 1.0, p, wc)
    for i in range(4):
        vl, vc = _wheel_frame_velocity(
            x[S_VX], x[S_VY], x[S_R], wc[i, _WX], wc[i, _WY], wc[i, _WCOS], wc[i, _WSIN]
        )
        alpha_out[i] = slip_angle_nb(vl, vc, p[P_VMIN])
