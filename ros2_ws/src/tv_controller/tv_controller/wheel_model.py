"""Delivered torques and wheel forces the controller needs but a vehicle stack does not publish.

On tyre-force inputs (``/tv/vehicle_state``) the controller reads T_act and the wheel-frame tyre
forces f_x; its back-calculation anti-windup compares them (|T_act / R_eff| > |f_x| + tol marks
a wheel whose tyre does not deliver). On standard inputs (odometry + IMU) neither exists, and
without them the anti-windup is off, which at μ ≤ 0.55 raises max |e_x| by 30–300 % (measured:
docs/design.md, "Standard inputs"). `WheelModel` estimates both from the nominal vehicle model
(the controller's ``vehicle`` parameter set) and the measured signals:

- **T̂_act** — the first-order motor lag of the plant driven by the controller's own commands
  (held over a control period, clipped to ±T_max):
  T̂_{k+1} = T_cmd,k + (T̂_k − T_cmd,k) e^{−dt/τ_m},  T̂_0 = 0;
- **μ̂_w** — the road friction that makes the nominal tyre model (the plant's own kernel,
  `tv_sim.vehicle.tyre_forces_nb`: Magic Formula, friction ellipse, drive force clipped at
  λ_i μ F_z,i) at the measured vx, vy, r, δ and T̂_act give the measured lateral force F_y = m a_y
  (bisection on [μ_min, μ_nom]); observable while the tyres are excited
  (|F_y(μ_nom)| ≥ ``EXCITATION`` m g) and the measurement has the model's sign; while they are
  not excited μ̂_w returns to μ_nom with the envelope's recovery time constant (τ_rec, 10 s);
  excited with the opposite sign (no μ explains the measurement: a fast transient at the limit)
  μ̂_w holds — evidence that fits no friction is no evidence of more grip;
- **f̂_x** — the model's wheel-frame longitudinal forces at μ̂_w: f̂_x,i = clip(T̂_act,i / R_eff,
  ±λ_i μ̂_w F_z,i).

With the nominal model equal to the plant (the simulator) this recovers T_act and f_x to
rounding; on a vehicle the anti-windup is as good as the tyre model (a stack with wheel-speed
sensors would detect a spinning wheel from its slip instead). The μ̂_w here serves the anti-windup
only; the envelope CIM keeps its own, filtered estimate (`friction.py`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from tv_controller.allocation import cg_forces_nb
from tv_controller.params import C_G, C_M, C_MUMIN, C_MUNOM, C_MUREC
from tv_sim.vehicle import N_STATE, S_R, S_TACT, S_VX, S_VY, tyre_forces_nb

#: predicted lateral force at μ_nom, in m g, above which μ is observable for the wheel model
EXCITATION = 0.05


@njit(cache=True)
def model_lateral_force_nb(xs, delta, mu, p, c, fx, fy, act):
    """Body-frame lateral force F_y [N] of the nominal tyres at state xs (10,: vx, vy, r, T_act
    set) and steer δ [rad] on a road of friction μ; the wheel forces into fx, fy (4,)."""
    tyre_forces_nb(xs, delta, mu, p, fx, fy)
    cg_forces_nb(fx, fy, delta, c, act)
    return act[1]


@njit(cache=True)
def wheel_forces_estimate_nb(vx, vy, r, delta, fy_meas, t_act, mu_prev, dt, p, c, fx, fy):
    """One step of the wheel-force model: returns μ̂_w and writes the model's wheel-frame tyre
    forces at μ̂_w into fx, fy (4,) N. vx, vy [m/s], r [rad/s] (base_link), δ [rad], fy_meas
    measured lateral force [N], t_act (4,) delivered torques [N m], mu_prev the last μ̂_w, dt the
    control period [s]; p the vehicle parameter array, c the controller array."""
    xs = np.zeros(N_STATE)
    xs[S_VX] = vx
    xs[S_VY] = vy
    xs[S_R] = r
    for i in range(4):
        xs[S_TACT + i] = t_act[i]
    act = np.empty(3)
    mu_hi = c[C_MUNOM]
    f_hi = model_lateral_force_nb(xs, delta, mu_hi, p, c, fx, fy, act)
    if abs(f_hi) < EXCITATION * c[C_M] * c[C_G]:
        mu = mu_prev + min(dt / c[C_MUREC], 1.0) * (mu_hi - mu_prev)
    elif f_hi * fy_meas <= 0.0:
        mu = mu_prev
    elif abs(fy_meas) >= abs(f_hi):
        mu = mu_hi
    else:
        lo = c[C_MUMIN]
        hi = mu_hi
        for _ in range(40):  # to 1e-12: |F_y| grows with μ where the tyres are excited
            mid = 0.5 * (lo + hi)
            if abs(model_lateral_force_nb(xs, delta, mid, p, c, fx, fy, act)) < abs(fy_meas):
                lo = mid
            else:
                hi = mid
        mu = 0.5 * (lo + hi)
    model_lateral_force_nb(xs, delta, mu, p, c, fx, fy, act)
    return mu


class WheelModel:
    """T̂_act and f̂_x of one vehicle from its commands and the measured signals (module doc)."""

    def __init__(self, vehicle_params: object, c: np.ndarray, dt_control: float) -> None:
        """vehicle_params: the nominal `tv_sim.params.VehicleParams`; c: the controller array
        (`params.controller_array`); dt_control [s]: the period a command is held."""
        self.p = vehicle_params.as_array()
        self.c = c
        self.dt = float(dt_control)
        self.decay = math.exp(-self.dt / float(vehicle_params.tau_m))
        self.t_max = float(vehicle_params.t_max)
        self.fx = np.zeros(4)
        self.fy = np.zeros(4)
        self.reset()

    def reset(self) -> None:
        """Motors at rest (T̂_act = 0), μ̂_w = μ_nom."""
        self.t_act = np.zeros(4)
        self.mu = float(self.c[C_MUNOM])

    def wheel_forces(self, vx: float, vy: float, r: float, delta: float,
                     fy_meas: float) -> np.ndarray:
        """f̂_x (4,) [N] of this step (updates μ̂_w; see `wheel_forces_estimate_nb`)."""
        self.mu = float(wheel_forces_estimate_nb(float(vx), float(vy), float(r), float(delta),
                                                 float(fy_meas), self.t_act, self.mu, self.dt,
                                                 self.p, self.c, self.fx, self.fy))
        return self.fx

    def command(self, torque: np.ndarray) -> None:
        """Advance T̂_act over one control period with the command ``torque`` (4,) [N m]."""
        t_cmd = np.clip(np.asarray(torque, dtype=np.float64), -self.t_max, self.t_max)
        self.t_act = t_cmd + (self.t_act - t_cmd) * self.decay
