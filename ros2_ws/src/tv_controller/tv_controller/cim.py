"""Command interpreter (CIM, SPEC §4): desired C.G. forces [Fx*, Fy*, Gz*] from the driver's inputs.

Two interpreters, chosen by the controller parameter ``cim`` (`cim_step_nb` dispatches):

**paper** (`desired_forces_nb`). The reference assumes normal high-friction driving (μ_nom = 1)
and a linear single-track model with understeer gradient K_us (see `params.understeer_gradient`):

    Fx* = Σ T_ff,i / R_eff
    r_ss = vx δ / (L + K_us vx²) ;  r_d = sign(r_ss) min(|r_ss|, μ_nom g / vx)
    Fy* = clip(m vx r_d, ±μ_nom m g) ;  Gz* = I_z (r_d − r) / τ_r

Guards (our choices): vx is replaced by max(vx, v_min); for an oversteering reference above its
critical speed (L + K_us vx² ≤ 1e-3 L) the denominator is held at 1e-3 L, so r_d takes the
friction limit μ_nom g / vx in the direction of the steer.

**envelope** (`desired_forces_envelope_nb`, beyond the paper; docs/design.md). The same
steady-state yaw rate, bounded by what the road gives and guarded by the sideslip:

    r_lim = k μ̂ g / vx              (k = 0.85; Rajamani, Vehicle Dynamics and Control §8.5)
    β_lim = atan(k_β μ̂ g)           (k_β = 0.02 s²/m; ibid.)
    γ(β)  = 1 for |β| ≤ s β_lim, falling linearly to 0 at |β| = β_lim   (s = 0.5)
    r_d   = sign(r_ss) min(|r_ss|, r_lim) γ(β)
    Fy*   = clip(m vx r_d, ±μ̂ m g) ;  Gz* = I_z (r_d − r) / τ_r

with μ̂ from `friction.estimate_friction_nb` (measured signals only). As |β| grows the yaw demand
falls to 0, so Gz* = −I_z r / τ_r opposes the rotation: the controller stops adding yaw before
the car's sideslip reaches the limit the road allows.
"""

from __future__ import annotations

import math

import numpy as np

from tv_common.jit import njit
from tv_controller.friction import estimate_friction_nb
from tv_controller.params import (
    C_BGUARD,
    C_CIM,
    C_G,
    C_IZ,
    C_KBETA,
    C_KUS,
    C_KYAW,
    C_LF,
    C_LR,
    C_M,
    C_MUNOM,
    C_REFF,
    C_TAUR,
    C_VMIN,
)


@njit(cache=True)
def steady_state_yaw_rate_nb(delta, v, c):
    """r_ss = v δ / (L + K_us v²) of the linear single-track reference (rad/s) at speed v > 0
    (already guarded by v_min), with the denominator held at 1e-3 L above a critical speed."""
    L = c[C_LF] + c[C_LR]
    den = L + c[C_KUS] * v * v
    if den < 1e-3 * L:
        den = 1e-3 * L
    return v * delta / den


@njit(cache=True)
def desired_forces_nb(delta, tff, vx, r, c, out):
    """Desired C.G. forces into out[3] = (Fx* N, Fy* N, Gz* N m); returns r_d (rad/s).

    delta: road-wheel steer (rad); tff: driver torque per wheel (4,) N m; vx: m/s; r: rad/s;
    c: controller array (`params.controller_array`).
    """
    m = c[C_M]
    g = c[C_G]
    mu = c[C_MUNOM]
    out[0] = (tff[0] + tff[1] + tff[2] + tff[3]) / c[C_REFF]
    v = max(vx, c[C_VMIN])
    r_ss = steady_state_yaw_rate_nb(delta, v, c)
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


@njit(cache=True)
def desired_forces_envelope_nb(delta, tff, vx, vy, r, mu_hat, c, out):
    """Envelope CIM: desired C.G. forces into out[3] (N, N, N m) for friction estimate μ̂;
    returns r_d (rad/s). vy: lateral velocity, m/s (sideslip β = atan2(vy, vx))."""
    m = c[C_M]
    g = c[C_G]
    out[0] = (tff[0] + tff[1] + tff[2] + tff[3]) / c[C_REFF]
    v = max(vx, c[C_VMIN])
    r_ss = steady_state_yaw_rate_nb(delta, v, c)
    a = min(abs(r_ss), c[C_KYAW] * mu_hat * g / v)
    beta_lim = math.atan(c[C_KBETA] * mu_hat * g)
    x = abs(math.atan2(vy, v)) / beta_lim
    s = c[C_BGUARD]
    if x >= 1.0:
        a = 0.0
    elif x > s:
        a *= (1.0 - x) / (1.0 - s)
    r_d = a if r_ss > 0.0 else (-a if r_ss < 0.0 else 0.0)
    fy_lim = mu_hat * m * g
    out[1] = min(max(m * v * r_d, -fy_lim), fy_lim)
    out[2] = c[C_IZ] * (r_d - r) / c[C_TAUR]
    return r_d


@njit(cache=True)
def cim_step_nb(delta, tff, vx, vy, r, actual, t_act, est, c, out):
    """The CIM of one control step: paper or envelope by c[C_CIM]. The envelope first updates
    the friction estimate est (in place) from the measured C.G. forces ``actual`` (3,) and the
    delivered wheel torques t_act (4,) N m.
    Writes out[3] = (Fx*, Fy*, Gz*); returns r_d (rad/s)."""
    if c[C_CIM] < 0.5:
        return desired_forces_nb(delta, tff, vx, r, c, out)
    mu_hat = estimate_friction_nb(delta, vx, vy, r, actual, t_act, c, est)
    return desired_forces_envelope_nb(delta, tff, vx, vy, r, mu_hat, c, out)


def desired_forces(
    delta: float, tff: np.ndarray, vx: float, r: float, c: np.ndarray
) -> tuple[np.ndarray, float]:
    """Python wrapper: returns ([Fx*, Fy*, Gz*] (N, N, N m), r_d (rad/s))."""
    out = np.empty(3)
    r_d = desired_forces_nb(
        float(delta), np.ascontiguousarray(tff, dtype=np.float64), float(vx), float(r), c, out
    )
    return out, float(r_d)


class CommandInterpreter:
    """The CIM of one vehicle with its state (the envelope's friction estimate): what the
    controller computes each step, for nodes and tools that need the desired forces without
    running the controller (the tuner's observation, datasets from recordings).

    `step` must see every control step in order (it updates the estimate); `peek` does not
    change the state."""

    def __init__(self, c: np.ndarray) -> None:
        from tv_controller.params import initial_estimate

        self.c = c
        self.est = initial_estimate(c)
        self._initial = self.est.copy()

    def reset(self) -> None:
        """Back to the start of a run (μ̂ = μ_nom)."""
        self.est[:] = self._initial

    @property
    def mu_hat(self) -> float:
        """The current friction estimate (μ_nom for the paper's CIM)."""
        from tv_controller.params import E_MU

        return float(self.est[E_MU])

    def _run(self, est: np.ndarray, delta: float, tff: np.ndarray, vx: float, vy: float,
             r: float, actual: np.ndarray, t_act: np.ndarray) -> tuple[np.ndarray, float]:
        out = np.empty(3)
        r_d = cim_step_nb(float(delta), np.ascontiguousarray(tff, dtype=np.float64), float(vx),
                          float(vy), float(r), np.ascontiguousarray(actual, dtype=np.float64),
                          np.ascontiguousarray(t_act, dtype=np.float64), est, self.c, out)
        return out, float(r_d)

    def step(self, delta: float, tff: np.ndarray, vx: float, vy: float, r: float,
             actual: np.ndarray, t_act: np.ndarray) -> tuple[np.ndarray, float]:
        """Desired C.G. forces (3,) and r_d of this control step; updates the estimate.
        actual: measured C.G. forces (3,) N, N, N m; t_act: delivered wheel torques (4,) N m."""
        return self._run(self.est, delta, tff, vx, vy, r, actual, t_act)

    def peek(self, delta: float, tff: np.ndarray, vx: float, vy: float, r: float,
             actual: np.ndarray, t_act: np.ndarray) -> tuple[np.ndarray, float]:
        """As `step` without changing the estimate."""
        return self._run(self.est.copy(), delta, tff, vx, vy, r, actual, t_act)
