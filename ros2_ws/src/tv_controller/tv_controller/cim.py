"""Command interpreter (CIM, SPEC §4): desired C.G. forces [Fx*, Fy*, Gz*] from the driver's inputs.

The reference assumes normal high-friction driving (μ_nom = 1) and a linear single-track model with
understeer gradient K_us (see `params.understeer_gradient`):

    Fx* = Σ T_ff,i / R_eff
    r_ss = vx δ / (L + K_us vx²) ;  r_d = sign(r_ss) min(|r_ss|, μ_nom g / vx)
    Fy* = clip(m vx r_d, ±μ_nom m g) ;  Gz* = I_z (r_d − r) / τ_r

Guards (our choices): vx is replaced by max(vx, v_min); for an oversteering reference above its
critical speed (L + K_us vx² ≤ 1e-3 L) the denominator is held at 1e-3 L, so r_d takes the
friction limit μ_nom g / vx in the direction of the steer.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from tv_controller.params import (
    C_G,
    C_IZ,
    C_KUS,
    C_LF,
    C_LR,
    C_M,
    C_MUNOM,
    C_REFF,
    C_TAUR,
    C_VMIN,
)


@njit(cache=True)
def desired_forces_nb(delta, tff, vx, r, c, out):
    """Desired C.G. forces into out[3] = (Fx* N, Fy* N, Gz* N m); returns r_d (rad/s).

    delta: road-wheel steer (rad); tff: driver torque per wheel (4,) N m; vx: m/s; r: rad/s;
    c: controller array (`params.controller_array`).
    """
    reff = c[C_REFF]
    m = c[C_M]
    g = c[C_G]
    mu = c[C_MUNOM]
    L = c[C_LF] + c[C_LR]
    out[0] = (tff[0] + tff[1] + tff[2] + tff[3]) / reff
    v = max(vx, c[C_VMIN])
    den = L + c[C_KUS] * v * v
    if den < 1e-3 * L:
        den = 1e-3 * L
    r_ss = v * delta / den
    r_lim = mu * g / v
    a = abs(r_ss)
    if a > r_lim:
        a = r_lim
    r_d = a if r_ss > 0.0 else (-a if r_ss < 0.0 else 0.0)
    fy = m * v * r_d
    fy_lim = mu * m * g
    if fy > fy_lim:
        fy = fy_lim
    elif fy < -fy_lim:
        fy = -fy_lim
    out[1] = fy
    out[2] = c[C_IZ] * (r_d - r) / c[C_TAUR]
    return r_d


def desired_forces(
    delta: float, tff: np.ndarray, vx: float, r: float, c: np.ndarray
) -> tuple[np.ndarray, float]:
    """Python wrapper: returns ([Fx*, Fy*, Gz*] (N, N, N m), r_d (rad/s))."""
    out = np.empty(3)
    r_d = desired_forces_nb(
        float(delta), np.ascontiguousarray(tff, dtype=np.float64), float(vx), float(r), c, out
    )
    return out, float(r_d)
