"""Actual C.G. forces, closed-form Jacobian and the weighted least-squares allocator (SPEC §4).

    Fx = Σ F_x,i ,  Fy = Σ F_y,i ,  Gz = Σ (x_i F_y,i − y_i F_x,i)
    F_x,i = f_x,i cos δ_i − f_y,i sin δ_i ,  F_y,i = f_x,i sin δ_i + f_y,i cos δ_i   (δ_rear = 0)
    J = ∂[Fx, Fy, Gz] / ∂f_x  (lateral wheel-frame forces held; columns FL, FR, RL, RR)
    δF = (W_df + Jᵀ W_E J)⁻¹ Jᵀ W_E E
    P  = ½ [(E − J δF)ᵀ W_E (E − J δF) + δFᵀ W_df δF]

W_E and W_df are diagonal; the 4×4 SPD system is solved by a hand-written Cholesky factorisation.
"""

from __future__ import annotations

import math

import numpy as np

from tv_common.jit import njit
from tv_controller.params import C_LF, C_LR, C_TF, C_TR, C_WEMZ, C_WEX, C_WEY


@njit(cache=True)
def cg_forces_nb(fx, fy, delta, c, out):
    """Actual C.G. forces from wheel-frame tyre forces fx, fy (4,) N and steer δ (rad).

    Writes out[3] = (Fx N, Fy N, Gz N m).
    """
    cd = math.cos(delta)
    sd = math.sin(delta)
    lf = c[C_LF]
    lr = c[C_LR]
    hf = 0.5 * c[C_TF]
    hr = 0.5 * c[C_TR]
    # front wheels (steered)
    bx0 = fx[0] * cd - fy[0] * sd
    by0 = fx[0] * sd + fy[0] * cd
    bx1 = fx[1] * cd - fy[1] * sd
    by1 = fx[1] * sd + fy[1] * cd
    # rear wheels
    bx2 = fx[2]
    by2 = fy[2]
    bx3 = fx[3]
    by3 = fy[3]
    out[0] = bx0 + bx1 + bx2 + bx3
    out[1] = by0 + by1 + by2 + by3
    # x_i F_y,i − y_i F_x,i with (x, y): FL (lf, +hf), FR (lf, −hf), RL (−lr, +hr), RR (−lr, −hr)
    out[2] = (
        lf * by0 - hf * bx0
        + lf * by1 + hf * bx1
        - lr * by2 - hr * bx2
        - lr * by3 + hr * bx3
    )


@njit(cache=True)
def jacobian_nb(delta, c, J):
    """Closed-form Jacobian J (3, 4) of [Fx, Fy, Gz] w.r.t. the longitudinal tyre forces."""
    cd = math.cos(delta)
    sd = math.sin(delta)
    lf = c[C_LF]
    hf = 0.5 * c[C_TF]
    hr = 0.5 * c[C_TR]
    J[0, 0] = cd
    J[0, 1] = cd
    J[0, 2] = 1.0
    J[0, 3] = 1.0
    J[1, 0] = sd
    J[1, 1] = sd
    J[1, 2] = 0.0
    J[1, 3] = 0.0
    J[2, 0] = lf * sd - hf * cd
    J[2, 1] = lf * sd + hf * cd
    J[2, 2] = -hr
    J[2, 3] = hr


@njit(cache=True)
def performance_index_nb(E, J, dF, w_df, c):
    """P = ½[(E − J δF)ᵀ W_E (E − J δF) + δFᵀ W_df δF]."""
    p = 0.0
    for a in range(3):
        res = E[a]
        for i in range(4):
            res -= J[a, i] * dF[i]
        p += c[C_WEX + a] * res * res
    for i in range(4):
        p += w_df[i] * dF[i] * dF[i]
    return 0.5 * p


@njit(cache=True)
def allocate_nb(E, delta, w_df, c, dF):
    """Solve δF = (W_df + Jᵀ W_E J)⁻¹ Jᵀ W_E E into dF (4,) N; returns the performance index P.

    E: force error (3,) = F* − F; delta: steer, rad; w_df: W_df diagonal (4,) (> 0).
    """
    J = np.empty((3, 4))
    jacobian_nb(delta, c, J)
    we0 = c[C_WEX]
    we1 = c[C_WEY]
    we2 = c[C_WEMZ]
    A = np.empty((4, 4))
    b = np.empty(4)
    for i in range(4):
        b[i] = J[0, i] * we0 * E[0] + J[1, i] * we1 * E[1] + J[2, i] * we2 * E[2]
        for j in range(i, 4):
            v = J[0, i] * we0 * J[0, j] + J[1, i] * we1 * J[1, j] + J[2, i] * we2 * J[2, j]
            A[i, j] = v
            A[j, i] = v
        A[i, i] += w_df[i]
    # Cholesky A = L Lᵀ (in place, lower triangle)
    for j in range(4):
        s = A[j, j]
        for k in range(j):
            s -= A[j, k] * A[j, k]
        d = math.sqrt(s)
        A[j, j] = d
        for i in range(j + 1, 4):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    # forward: L y = b ; backward: Lᵀ x = y
    for i in range(4):
        s = b[i]
        for k in range(i):
            s -= A[i, k] * dF[k]
        dF[i] = s / A[i, i]
    for i in range(3, -1, -1):
        s = dF[i]
        for k in range(i + 1, 4):
            s -= A[k, i] * dF[k]
        dF[i] = s / A[i, i]
    return performance_index_nb(E, J, dF, w_df, c)


def cg_forces(fx: np.ndarray, fy: np.ndarray, delta: float, c: np.ndarray) -> np.ndarray:
    """Python wrapper of `cg_forces_nb`: [Fx, Fy, Gz] (N, N, N m)."""
    out = np.empty(3)
    cg_forces_nb(
        np.ascontiguousarray(fx, dtype=np.float64),
        np.ascontiguousarray(fy, dtype=np.float64),
        float(delta),
        c,
        out,
    )
    return out


def jacobian(delta: float, c: np.ndarray) -> np.ndarray:
    """Python wrapper of `jacobian_nb`: J (3, 4)."""
    J = np.empty((3, 4))
    jacobian_nb(float(delta), c, J)
    return J


def allocate(
    E: np.ndarray, delta: float, w_df: np.ndarray, c: np.ndarray
) -> tuple[np.ndarray, float]:
    """Python wrapper of `allocate_nb`: (δF (4,) N, P)."""
    dF = np.empty(4)
    p = allocate_nb(
        np.ascontiguousarray(E, dtype=np.float64),
        float(delta),
        np.ascontiguousarray(w_df, dtype=np.float64),
        c,
        dF,
    )
    return dF, float(p)


def performance_index(
    E: np.ndarray, delta: float, dF: np.ndarray, w_df: np.ndarray, c: np.ndarray
) -> float:
    """P for a given δF (Python wrapper)."""
    return float(
        performance_index_nb(
            np.ascontiguousarray(E, dtype=np.float64),
            jacobian(delta, c),
            np.ascontiguousarray(dF, dtype=np.float64),
            np.ascontiguousarray(w_df, dtype=np.float64),
            c,
        )
    )
