"""Validated numpy API of the plant (SPEC.md §3): the kernels of :mod:`tv_sim.vehicle` and
:mod:`tv_sim.integrate` for single ``(10,)`` or batch ``(N, 10)`` states.

Every function checks shapes and finiteness, broadcasts scalar inputs (δ, μ scalar or (N,);
T_cmd (4,) or (N, 4)) and accepts ``VehicleParams`` or the flat parameter array; units are SI
as in :mod:`tv_sim.vehicle`.
"""

from __future__ import annotations

import numba
import numpy as np

from tv_sim.integrate import advance_batch_nb
from tv_sim.params import VehicleParams, params_array, validate_mu
from tv_sim.vehicle import N_STATE, S_VX, S_VY, derivatives_nb, slip_angles_nb, tyre_forces_nb

__all__ = ["advance", "advance_batch", "derivatives", "sideslip", "slip_angles", "tyre_forces"]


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


def _check_step(dt: float, n_steps: int) -> tuple[float, int]:
    dt_f = float(dt)
    if not (np.isfinite(dt_f) and dt_f > 0.0):
        raise ValueError(f"dt = {dt!r} must be finite and > 0")
    if isinstance(n_steps, bool) or int(n_steps) != n_steps or n_steps < 0:
        raise ValueError(f"n_steps = {n_steps!r} must be a non-negative integer")
    return dt_f, int(n_steps)


# --------------------------------------------------------------------------- row loops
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


# --------------------------------------------------------------------------- API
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
