"""Fixed-step RK4 integration of the plant, single vehicle and batch (SPEC.md §3).

All kernels advance the state **in place** and return ``None``. Inputs (δ, T_cmd, μ) are held
constant over the ``n_steps`` physics steps of a call (one control period). The validated numpy
versions are ``advance`` and ``advance_batch`` in :mod:`tv_sim.plant`.

The batch kernel ``advance_batch_nb`` works on a structure-of-arrays copy of the batch so that
LLVM vectorises the tyre arithmetic across vehicles (AVX2/AVX-512; ~3× the per-vehicle
throughput of a loop of single-vehicle calls). It evaluates exactly the same floating-point
operations as ``advance_nb`` (shared inline core, no fast-math), so every row equals the
single-vehicle result bitwise; ``advance_batch_loop_nb`` is the plain loop over ``advance_nb``,
kept as the reference the batch kernel is tested against.
"""

from __future__ import annotations

import numba
import numpy as np

from tv_sim.vehicle import (
    N_STATE,
    N_WC,
    batch_inputs_soa_nb,
    clip_torque_nb,
    rhs_nb,
    rhs_soa_nb,
    wheel_constants_nb,
)

__all__ = ["advance_batch_loop_nb", "advance_batch_nb", "advance_nb"]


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
        rhs_nb(x, tcl, wc, p, k1)
        for j in range(N_STATE):
            xt[j] = x[j] + h2 * k1[j]
        rhs_nb(xt, tcl, wc, p, k2)
        for j in range(N_STATE):
            xt[j] = x[j] + h2 * k2[j]
        rhs_nb(xt, tcl, wc, p, k3)
        for j in range(N_STATE):
            xt[j] = x[j] + dt * k3[j]
        rhs_nb(xt, tcl, wc, p, k4)
        for j in range(N_STATE):
            x[j] = x[j] + h6 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])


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
    tcl = np.empty((4, n))
    dpk = np.empty((4, n))
    cd = np.empty(n)
    sd = np.empty(n)
    batch_inputs_soa_nb(delta, t_cmd, mu, p, tcl, dpk, cd, sd)
    k1 = np.empty((N_STATE, n))
    k2 = np.empty((N_STATE, n))
    k3 = np.empty((N_STATE, n))
    k4 = np.empty((N_STATE, n))
    xt = np.empty((N_STATE, n))
    h2 = 0.5 * dt
    h6 = dt / 6.0
    for _ in range(n_steps):
        rhs_soa_nb(s, tcl, dpk, cd, sd, p, k1)
        for j in range(N_STATE):
            for k in range(n):
                xt[j, k] = s[j, k] + h2 * k1[j, k]
        rhs_soa_nb(xt, tcl, dpk, cd, sd, p, k2)
        for j in range(N_STATE):
            for k in range(n):
                xt[j, k] = s[j, k] + h2 * k2[j, k]
        rhs_soa_nb(xt, tcl, dpk, cd, sd, p, k3)
        for j in range(N_STATE):
            for k in range(n):
                xt[j, k] = s[j, k] + dt * k3[j, k]
        rhs_soa_nb(xt, tcl, dpk, cd, sd, p, k4)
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
