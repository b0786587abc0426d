"""Road-friction estimate μ̂ for the ``envelope`` CIM, from signals a car measures.

Inputs per control step: road-wheel steer δ, speed v_x, lateral velocity v_y (from the sideslip
estimate, v_y = v_x tan β), yaw rate r, and the measured C.G. forces F = (F_x, F_y, G_z) — from the
tyre forces in the simulator, or m a_x, m a_y from an IMU on a vehicle. Never the true μ.

Model-based lateral estimator (nominal Magic Formula with friction ellipse, per wheel i):

    α_f = δ − atan2(v_y + l_f r, v_x)        α_r = −atan2(v_y − l_r r, v_x)     (cornering angles)
    MF(α) = sin(C atan(Bα − E(Bα − atan Bα)))          f_x,i = T_act,i / R_eff  (drive force)
    F̂_y(μ) = Σ_i MF(α_i) √(max((μ F_z,i)² − f_x,i², 0))     (F_z,i: λ-scaled nominal load)
    μ_obs  = the μ with F̂_y(μ) = F_y (bisection on [0, μ_nom]),  and μ_obs ≥ ρ = √(F_x²+F_y²)/(m g)

F̂_y(μ) is the lateral force the tyres give at the measured slip angles and drive forces on a road
of friction μ (the plant's Magic Formula scales its peak with μ; the drive forces, the torque
vectoring's own among them, use up part of each tyre's friction ellipse). It is observable only
when the tyres are excited: |F̂_y(μ_nom)| ≥ a_exc m g, with the sign of F_y. Then μ̂ follows μ_obs
with time constant τ_μ; otherwise μ̂
returns to μ_nom with τ_rec (friction is unobservable in straight driving, and the envelope must
not restrict a car on a dry road). Always μ̂ ≥ ρ (the road gives at least what the car uses) and
μ_min ≤ μ̂ ≤ μ_nom.
"""

from __future__ import annotations

import math

import numpy as np

from tv_common.jit import njit
from tv_controller.params import (
    C_BF,
    C_BR,
    C_CSH,
    C_DT,
    C_ECURV,
    C_FZF,
    C_FZR,
    C_G,
    C_LF,
    C_LR,
    C_M,
    C_MUEXC,
    C_MUMIN,
    C_MUNOM,
    C_MUREC,
    C_MUTAU,
    C_REFF,
    C_VMIN,
    E_MU,
)


@njit(cache=True)
def magic_formula_unit_nb(alpha: float, b: float, c_shape: float, e: float) -> float:
    """Magic Formula lateral force per unit peak, sin(C atan(Bα − E(Bα − atan Bα))), -."""
    ba = b * alpha
    return math.sin(c_shape * math.atan(ba - e * (ba - math.atan(ba))))


@njit(cache=True)
def predicted_lateral_force_nb(mu: float, mf, fz, fx) -> float:
    """F̂_y(μ) = Σ_i mf_i √(max((μ fz_i)² − fx_i², 0)), N (mf, fz, fx: (4,) per wheel)."""
    total = 0.0
    for i in range(4):
        cap = (mu * fz[i]) ** 2 - fx[i] * fx[i]
        if cap > 0.0:
            total += mf[i] * math.sqrt(cap)
    return total


@njit(cache=True)
def observed_friction_nb(delta: float, vx: float, vy: float, r: float, fy_meas: float, t_act,
                         c) -> float:
    """μ_obs in [0, μ_nom] that explains the measured lateral force F_y (N) at the current slip
    angles and drive torques t_act (4,) N m; −1.0 when the tyres are not excited enough."""
    v = max(vx, c[C_VMIN])
    cs = c[C_CSH]
    e = c[C_ECURV]
    mf_f = magic_formula_unit_nb(delta - math.atan2(vy + c[C_LF] * r, v), c[C_BF], cs, e)
    mf_r = magic_formula_unit_nb(-math.atan2(vy - c[C_LR] * r, v), c[C_BR], cs, e)
    mf = np.array((mf_f, mf_f, mf_r, mf_r))
    fz = np.array((0.5 * c[C_FZF], 0.5 * c[C_FZF], 0.5 * c[C_FZR], 0.5 * c[C_FZR]))
    fx = np.empty(4)
    for i in range(4):
        fx[i] = t_act[i] / c[C_REFF]
    mu_hi = c[C_MUNOM]
    f_hi = predicted_lateral_force_nb(mu_hi, mf, fz, fx)
    mg = c[C_M] * c[C_G]
    if abs(f_hi) < c[C_MUEXC] * mg or f_hi * fy_meas <= 0.0:
        return -1.0
    if abs(fy_meas) >= abs(f_hi):
        return mu_hi
    lo, hi = 0.0, mu_hi
    for _ in range(30):  # bisection to 1e-9 μ_nom: F̂_y grows with μ where it is excited
        mid = 0.5 * (lo + hi)
        if abs(predicted_lateral_force_nb(mid, mf, fz, fx)) < abs(fy_meas):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@njit(cache=True)
def estimate_friction_nb(delta: float, vx: float, vy: float, r: float, actual, t_act, c,
                         est) -> float:
    """One estimator step: updates est[E_MU] in place from the measured C.G. forces
    ``actual`` (3,) (N, N, N m) and the delivered wheel torques t_act (4,) N m; returns μ̂."""
    mg = c[C_M] * c[C_G]
    rho = math.sqrt(actual[0] * actual[0] + actual[1] * actual[1]) / mg
    mu = est[E_MU]
    mu_obs = observed_friction_nb(delta, vx, vy, r, actual[1], t_act, c)
    if mu_obs >= 0.0:
        target = max(mu_obs, rho)
        tau = c[C_MUTAU]
    else:
        target = c[C_MUNOM]
        tau = c[C_MUREC]
    gain = min(c[C_DT] / tau, 1.0)
    mu += gain * (target - mu)
    mu = max(mu, rho)
    mu = min(max(mu, c[C_MUMIN]), c[C_MUNOM])
    est[E_MU] = mu
    return mu
