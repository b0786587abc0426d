"""Numba kernels of the in-process closed loop (one control step = tyre forces → controller step →
trace row → RK4 physics over the control period → termination check), single and batched.

The batch kernels loop over vehicles calling the single-vehicle kernel, so a batch equals the
single runs bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from tv_controller.allocation import cg_forces_nb
from tv_controller.cim import cim_step_nb
from tv_controller.controller import cim_error_nb, command_nb
from tv_controller.params import E_MU
from tv_controller.trace import (
    T_ACT,
    T_BETA,
    T_CORR,
    T_DELTA,
    T_DES,
    T_ERR,
    T_FX,
    T_FY,
    T_MUHAT,
    T_P,
    T_STATE,
    T_T,
    T_TFF,
    T_TORQUE,
    T_WDF,
)
from tv_sim.integrate import advance_nb
from tv_sim.vehicle import N_STATE, S_R, S_TACT, S_VX, S_VY, is_terminated_nb, tyre_forces_nb


@njit(cache=True)
def errors_nb(x, delta, tff, mu, p, c, est, err):
    """Force error E = F* − F (3,) at state x with driver inputs (δ, T_ff) — what the controller
    computes at this step — without side effects (the CIM state ``est`` is not changed)."""
    fx = np.empty(4)
    fy = np.empty(4)
    tyre_forces_nb(x, delta, mu, p, fx, fy)
    des = np.empty(3)
    act = np.empty(3)
    cg_forces_nb(fx, fy, delta, c, act)
    cim_step_nb(delta, tff, x[S_VX], x[S_VY], x[S_R], act, x[S_TACT:S_TACT + 4], est.copy(), c,
                des)
    for a in range(3):
        err[a] = des[a] - act[a]


#: the box of `run_steps_nb`: every step inside (a NaN error still "leaves" it, but then the
#: fallback is the same W_df)
_EVERYWHERE_LOW = np.full(6, -np.inf)
_EVERYWHERE_HIGH = np.full(6, np.inf)


@njit(cache=True, nogil=True)
def run_steps_nb(x, u, est, mu, p, c, delta_seq, tff_seq, w_df, k0, k1, n_sub, dt_phys, dt_ctrl,
                 tv_on, buf):
    """Run control steps k0 … k1−1 of one vehicle (x (10,), correction u (4,) and CIM state
    est (N_EST,) updated in place).

    delta_seq (K+1,), tff_seq (K+1, 4): driver inputs per control step; buf (K, N_TRACE): trace.
    Returns (k_next, terminated). `run_steps_guarded_nb` without a guard: W_df throughout.
    """
    kn, term, _ = run_steps_guarded_nb(x, u, est, mu, p, c, delta_seq, tff_seq, w_df, w_df,
                                       _EVERYWHERE_LOW, _EVERYWHERE_HIGH, 1, k0, k1, n_sub,
                                       dt_phys, dt_ctrl, tv_on, buf, 0,
                                       np.zeros(2, np.int64))
    return kn, term


@njit(cache=True)
def _write_row_nb(row, t, x, delta, tff, fx, fy, torque, u, w_df, des, act, err, pidx, est):
    """One trace row (`tv_controller.trace` layout) of a control step at time t (s)."""
    row[T_T] = t
    for j in range(N_STATE):
        row[T_STATE + j] = x[j]
    row[T_DELTA] = delta
    for i in range(4):
        row[T_TFF + i] = tff[i]
        row[T_FX + i] = fx[i]
        row[T_FY + i] = fy[i]
        row[T_TORQUE + i] = torque[i]
        row[T_CORR + i] = u[i]
        row[T_WDF + i] = w_df[i]
    for a in range(3):
        row[T_DES + a] = des[a]
        row[T_ACT + a] = act[a]
        row[T_ERR + a] = err[a]
    row[T_P] = pidx
    row[T_BETA] = math.atan2(x[S_VY], x[S_VX])
    row[T_MUHAT] = est[E_MU]


@njit(cache=True)
def inside_nb(err, vx, vy, r, mu_hat, delta, delta_rate, low, high):
    """Whether a step's force error (3,), vx, vy (m/s), r (rad/s) and, as far as low/high have
    the entries (`observation_box.STEP_BOX_ENTRIES`), the friction estimate μ̂, the road-wheel
    angle δ (rad) and its rate (rad/s) lie inside [low, high] —
    `observation_box.ObservationBox.contains_step`; NaN: outside."""
    for a in range(3):
        if not (low[a] <= err[a] <= high[a]):
            return False
    if not ((low[3] <= vx <= high[3]) and (low[4] <= vy <= high[4])
            and (low[5] <= r <= high[5])):
        return False
    n = len(low)
    return ((n < 7 or low[6] <= mu_hat <= high[6]) and (n < 8 or low[7] <= delta <= high[7])
            and (n < 9 or low[8] <= delta_rate <= high[8]))


@njit(cache=True)
def run_steps_guarded_nb(x, u, est, mu, p, c, delta_seq, tff_seq, w_df, w_fallback, low, high,
                         steps_per_period, k0, k1, n_sub, dt_phys, dt_ctrl, tv_on, buf, hold,
                         state):
    """`run_steps_nb` with the controller's in-period domain guard
    (`observation_box.InPeriodGuard`): from the first step of an agent period whose force
    error, (vx, vy, r), friction estimate μ̂ and (for a box with them) road-wheel angle δ and
    its rate (backward difference over dt_ctrl; 0 at step 0) leave [low, high], that period runs on
    ``w_fallback``. The step is `controller_step_nb` in its two halves (`cim_error_nb`,
    `command_nb`) with W_df picked in between (the same arithmetic: an untripped run equals the
    controller's step by step, bit for bit). ``hold``: after a period that tripped, the next
    ``hold`` periods run on the fallback too (a trip in a held period starts the hold again).
    ``state`` (int64 (2,): periods still held including the current one, whether the current
    period tripped; updated) carries the latch across calls of one episode (zeros at its
    start). `run_steps_nb` is this kernel without a guard.
    Returns (k_next, terminated, steps run on the fallback)."""
    fx = np.empty(4)
    fy = np.empty(4)
    torque = np.empty(4)
    des = np.empty(3)
    act = np.empty(3)
    err = np.empty(3)
    held = state[0]
    tripped = state[1] != 0
    replaced = 0
    for k in range(k0, k1):
        if k % steps_per_period == 0:
            held = hold if tripped else max(held - 1, 0)
            tripped = False
        delta = delta_seq[k]
        tff = tff_seq[k]
        tyre_forces_nb(x, delta, mu, p, fx, fy)
        t_act = x[S_TACT:S_TACT + 4]
        cg_forces_nb(fx, fy, delta, c, act)
        cim_error_nb(delta, tff, x[S_VX], x[S_VY], x[S_R], act, t_act, est, c, des, err)
        if not tripped:
            rate = (delta - delta_seq[k - 1]) / dt_ctrl if k > 0 else 0.0
            if not inside_nb(err, x[S_VX], x[S_VY], x[S_R], est[E_MU], delta, rate, low, high):
                tripped = True
        on_fallback = tripped or held > 0
        w = w_fallback if on_fallback else w_df
        replaced += on_fallback
        pidx = command_nb(delta, tff, err, fx, t_act, w, u, c, tv_on, True, torque)
        _write_row_nb(buf[k], k * dt_ctrl, x, delta, tff, fx, fy, torque, u, w, des, act, err,
                      pidx, est)
        advance_nb(x, delta, torque, mu, p, dt_phys, n_sub)
        if is_terminated_nb(x):
            state[0], state[1] = held, tripped
            return k + 1, True, replaced
    state[0], state[1] = held, tripped
    return k1, False, replaced


@njit(cache=True)
def run_batch_nb(X, U, EST, mu, p, c, delta_seq, tff_seq, W, k_next, done, k1, n_sub, dt_phys,
                 dt_ctrl, tv_on, buf):
    """Batch of `run_steps_nb` up to k1: X (N,10), U (N,4), EST (N,N_EST), mu (N,),
    delta_seq (N,K+1), tff_seq (N,K+1,4), W (N,4); k_next (N,) int64 and done (N,) bool updated,
    buf (N,K,N_TRACE)."""
    for n in range(X.shape[0]):
        if done[n] or k_next[n] >= k1:
            continue
        kn, term = run_steps_nb(X[n], U[n], EST[n], mu[n], p, c, delta_seq[n], tff_seq[n], W[n],
                                k_next[n], k1, n_sub, dt_phys, dt_ctrl, tv_on, buf[n])
        k_next[n] = kn
        done[n] = term


@njit(cache=True, parallel=True)
def run_batch_par_nb(X, U, EST, mu, p, c, delta_seq, tff_seq, W, k_next, done, k1, n_sub,
                     dt_phys, dt_ctrl, tv_on, buf):
    """`run_batch_nb` over vehicles in parallel threads (identical results)."""
    for n in prange(X.shape[0]):
        if done[n] or k_next[n] >= k1:
            continue
        kn, term = run_steps_nb(X[n], U[n], EST[n], mu[n], p, c, delta_seq[n], tff_seq[n], W[n],
                                k_next[n], k1, n_sub, dt_phys, dt_ctrl, tv_on, buf[n])
        k_next[n] = kn
        done[n] = term


@njit(cache=True)
def errors_batch_nb(X, EST, delta_seq, tff_seq, k_idx, mu, p, c, out):
    """`errors_nb` of N vehicles at their control steps k_idx (N,) into out (N, 3)."""
    for n in range(X.shape[0]):
        errors_nb(X[n], delta_seq[n, k_idx[n]], tff_seq[n, k_idx[n]], mu[n], p, c, EST[n],
                  out[n])
