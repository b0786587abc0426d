"""Per-control-step torque-vectoring controller (SPEC §4): CIM → error → allocation → command.

Each control step k:

    F*  = CIM(δ, T_ff, vx, r)                  F = C.G. forces of the measured tyre forces
    E   = F* − F ;  δF_k = (W_df + JᵀW_E J)⁻¹ JᵀW_E E
    u_k = clip(u_{k−1} + R_eff δF_k, ±T_max)    (accumulated correction, u_0 = 0)
    T_cmd,k = clip(T_ff,k + u_k, ±T_max)

Back-calculation anti-windup: on a wheel whose tyre does not deliver its torque
(|T_act / R_eff| > |f_x| + tol, tol = 1 N), u may not push further in the direction of T_act and
is pulled back to u_bc = R_eff f_x − T_ff (the value that makes T_cmd = R_eff f_x):
u_k = min(u_k, u_bc) if T_act > 0, max(u_k, u_bc) if T_act < 0.

Without torque vectoring (``tv_on`` false) the command is the driver's torque, u stays 0, and P is
that of δF = 0 (½ EᵀW_E E). `controller_step_nb` is the one kernel both the ROS controller node (via
`TorqueVectoringController`) and the in-process closed loop call.

**Measured C.G. forces** (`TorqueVectoringController.step_measured`, kernel
`step_from_actual_nb`): next to a vehicle stack there are no tyre forces; F comes from the IMU
(`tv_controller.measured`: m a_x, m a_y, I_z ṙ). T_act, which no stack publishes, is given (an
estimate: `tv_controller.wheel_model`) or the controller's own last command (the motor lag
ignored); the anti-windup runs on given wheel forces f_x (estimated) and is off without them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit

from tv_controller.allocation import allocate_nb, cg_forces_nb
from tv_controller.cim import cim_step_nb
from tv_controller.params import (
    C_AW,
    C_AWTOL,
    C_REFF,
    C_TMAX,
    C_WEX,
    E_MU,
    ControllerParams,
    controller_array,
    initial_estimate,
    validate_w_df,
)

#: ``choose(error (3,), mu_hat, w_df (4,)) -> w_df``: W_df picked once a step's error and the
#: friction estimate its CIM used are known
Choose = Callable[[np.ndarray, float, np.ndarray], np.ndarray]


@njit(cache=True)
def controller_step_nb(
    delta, tff, vx, vy, r, fx, fy, t_act, w_df, u, est, c, tv_on, torque, desired, actual, error
):
    """One control step for one vehicle; updates the accumulated correction u (4,) and the CIM
    state est (N_EST,: the friction estimate of the envelope CIM) in place.

    Inputs: delta (rad), tff (4,) N m, vx, vy (m/s), r (rad/s), fx/fy wheel-frame tyre forces
    (4,) N, t_act delivered motor torque (4,) N m, w_df (4,) diagonal, c controller array,
    tv_on bool. Outputs (written): torque T_cmd (4,) N m, desired F* (3,), actual F (3,),
    error E (3,). Returns the performance index P of the applied δF.
    """
    cg_forces_nb(fx, fy, delta, c, actual)
    return step_from_actual_nb(delta, tff, vx, vy, r, actual, fx, t_act, w_df, u, est, c, tv_on,
                               True, torque, desired, error)


@njit(cache=True)
def step_from_actual_nb(
    delta, tff, vx, vy, r, actual, fx, t_act, w_df, u, est, c, tv_on, wheel_forces, torque,
    desired, error
):
    """CIM → error → allocation → command from the actual C.G. forces ``actual`` (3,) (N, N,
    N m): the kernel of `controller_step_nb` and of the measured-force path. ``wheel_forces``
    True: ``fx`` holds the wheel-frame longitudinal tyre forces (4,) N (measured or estimated)
    and the anti-windup (if enabled in c) uses them; False: fx is ignored and the anti-windup is
    off. Returns P. The two halves, `cim_error_nb` and `command_nb`, run apart where W_df is
    chosen after seeing the error (the in-period domain guard)."""
    cim_error_nb(delta, tff, vx, vy, r, actual, t_act, est, c, desired, error)
    return command_nb(delta, tff, error, fx, t_act, w_df, u, c, tv_on, wheel_forces, torque)


@njit(cache=True)
def cim_error_nb(delta, tff, vx, vy, r, actual, t_act, est, c, desired, error):
    """First half of a step: desired forces F* (CIM; updates est) and the error E = F* − F."""
    cim_step_nb(delta, tff, vx, vy, r, actual, t_act, est, c, desired)
    for a in range(3):
        error[a] = desired[a] - actual[a]


@njit(cache=True)
def command_nb(delta, tff, error, fx, t_act, w_df, u, c, tv_on, wheel_forces, torque):
    """Second half of a step: allocation of ``error`` with ``w_df``, accumulated correction u
    (updated) with the anti-windup, and the command ``torque``. Returns P."""
    tmax = c[C_TMAX]
    if not tv_on:
        for i in range(4):
            u[i] = 0.0
            torque[i] = min(max(tff[i], -tmax), tmax)
        return 0.5 * (
            c[C_WEX] * error[0] ** 2 + c[C_WEX + 1] * error[1] ** 2 + c[C_WEX + 2] * error[2] ** 2
        )
    dF = np.empty(4)
    p = allocate_nb(error, delta, w_df, c, dF)
    reff = c[C_REFF]
    aw = wheel_forces and c[C_AW] > 0.5
    tol = c[C_AWTOL]
    for i in range(4):
        ui = u[i] + reff * dF[i]
        if aw:
            ta = t_act[i]
            if abs(ta / reff) > abs(fx[i]) + tol:
                u_bc = reff * fx[i] - tff[i]
                if ta > 0.0:
                    if ui > u_bc:
                        ui = u_bc
                elif ui < u_bc:
                    ui = u_bc
        ui = min(max(ui, -tmax), tmax)
        u[i] = ui
        torque[i] = min(max(tff[i] + ui, -tmax), tmax)
    return p


@dataclass(frozen=True)
class ControlOutput:
    """Result of one control step (SI): torque T_cmd (4,) N m, correction u (4,) N m,
    desired / actual / error C.G. forces (3,) (N, N, N m), performance index P, W_df used (4,),
    friction estimate μ̂ of the CIM (envelope; μ_nom for the paper's CIM)."""

    torque: np.ndarray
    correction: np.ndarray
    desired: np.ndarray
    actual: np.ndarray
    error: np.ndarray
    P: float
    w_df: np.ndarray
    mu_hat: float


class TorqueVectoringController:
    """Stateful single-vehicle controller (holds the accumulated correction u and the CIM state).

    The ROS controller node calls `step` once per DriverInput/VehicleState pair; it runs the same
    numba kernel as the in-process closed loop, so both give identical commands.
    """

    def __init__(
        self,
        vehicle_params: object | None = None,
        params: ControllerParams | None = None,
        tv_enabled: bool = True,
        dt_control: float = 0.01,
    ) -> None:
        if vehicle_params is None:
            from tv_sim.params import load_params

            vehicle_params = load_params("paper")
        self.vehicle_params = vehicle_params
        self.params = params or ControllerParams()
        self.c = controller_array(vehicle_params, self.params, dt_control)
        self.tv_enabled = bool(tv_enabled)
        self.u = np.zeros(4)
        self.est = initial_estimate(self.c)
        self.n_clipped = 0  # W_df entries clipped to the bounds so far
        self.last_command = np.zeros(4)  # T_cmd of the last step_measured, N m (0 after reset)
        self._torque = np.empty(4)
        self._des = np.empty(3)
        self._act = np.empty(3)
        self._err = np.empty(3)

    def reset(self) -> None:
        """Zero the accumulated correction (u_0 = 0) and restart the friction estimate."""
        self.u[:] = 0.0
        self.est[:] = initial_estimate(self.c)
        self.last_command[:] = 0.0

    def step(
        self,
        delta: float,
        tff: np.ndarray,
        vx: float,
        vy: float,
        r: float,
        fx: np.ndarray,
        fy: np.ndarray,
        t_act: np.ndarray,
        w_df: np.ndarray | None = None,
        checked: bool = False,
        choose: Choose | None = None,
    ) -> ControlOutput:
        """One control step. w_df None → manual weights; values outside the bounds are clipped
        (counted in `n_clipped`); non-finite or wrong-length W_df raises ValueError.

        ``checked=True`` skips that check: the caller guarantees a float64 (4,) array inside the
        bounds (the ROS node validates weights once, on receipt, not 100 times a second).
        ``choose(error (3,), mu_hat, w) -> w``: the W_df actually used, picked once this step's
        error and friction estimate are known (the in-period domain guard,
        `observation_box.InPeriodGuard`); it must return ``w`` or validated weights."""
        w = self._weights(w_df, checked)
        if choose is not None:
            fxa = np.ascontiguousarray(fx, dtype=np.float64)
            cg_forces_nb(fxa, np.ascontiguousarray(fy, dtype=np.float64), float(delta), self.c,
                         self._act)
            return self._two_halves(delta, tff, vx, vy, r, fxa,
                                    np.ascontiguousarray(t_act, dtype=np.float64), w, True,
                                    choose)
        p = controller_step_nb(
            float(delta),
            np.ascontiguousarray(tff, dtype=np.float64),
            float(vx),
            float(vy),
            float(r),
            np.ascontiguousarray(fx, dtype=np.float64),
            np.ascontiguousarray(fy, dtype=np.float64),
            np.ascontiguousarray(t_act, dtype=np.float64),
            w,
            self.u,
            self.est,
            self.c,
            self.tv_enabled,
            self._torque,
            self._des,
            self._act,
            self._err,
        )
        return self._output(p, w)

    def step_measured(
        self,
        delta: float,
        tff: np.ndarray,
        vx: float,
        vy: float,
        r: float,
        actual: np.ndarray,
        t_act: np.ndarray | None = None,
        fx: np.ndarray | None = None,
        w_df: np.ndarray | None = None,
        checked: bool = False,
        choose: Choose | None = None,
    ) -> ControlOutput:
        """One control step from measured C.G. forces ``actual`` (3,) (Fx N, Fy N, Gz N m; e.g.
        `tv_controller.measured.ImuForces`) instead of tyre forces. ``t_act`` (4,) N m: the
        delivered wheel torques; None → this controller's last command (`last_command`: the
        motor lag ignored). ``fx`` (4,) N: wheel-frame longitudinal tyre forces for the
        anti-windup; None → anti-windup off. W_df and ``choose`` as in `step`."""
        w = self._weights(w_df, checked)
        ta = self.last_command if t_act is None else np.ascontiguousarray(t_act, dtype=np.float64)
        self._act[:] = np.asarray(actual, dtype=np.float64).reshape(3)
        if choose is not None:
            out = self._two_halves(delta, tff, vx, vy, r,
                                   ta if fx is None else np.ascontiguousarray(fx, np.float64),
                                   ta, w, fx is not None, choose)
            self.last_command[:] = self._torque
            return out
        p = step_from_actual_nb(
            float(delta),
            np.ascontiguousarray(tff, dtype=np.float64),
            float(vx),
            float(vy),
            float(r),
            self._act,
            ta if fx is None else np.ascontiguousarray(fx, dtype=np.float64),
            ta,
            w,
            self.u,
            self.est,
            self.c,
            self.tv_enabled,
            fx is not None,
            self._torque,
            self._des,
            self._err,
        )
        self.last_command[:] = self._torque
        return self._output(p, w)

    def _two_halves(self, delta: float, tff: np.ndarray, vx: float, vy: float, r: float,
                    fx: np.ndarray, t_act: np.ndarray, w: np.ndarray, wheel_forces: bool,
                    choose: Choose) -> ControlOutput:
        """`step_from_actual_nb` as its two halves, W_df picked by ``choose`` in between."""
        tffa = np.ascontiguousarray(tff, dtype=np.float64)
        cim_error_nb(float(delta), tffa, float(vx), float(vy), float(r), self._act, t_act,
                     self.est, self.c, self._des, self._err)
        w = choose(self._err.copy(), float(self.est[E_MU]), w)
        p = command_nb(float(delta), tffa, self._err, fx, t_act, w, self.u, self.c,
                       self.tv_enabled, wheel_forces, self._torque)
        return self._output(p, w)

    def _weights(self, w_df: np.ndarray | None, checked: bool) -> np.ndarray:
        if w_df is None:
            return self.params.w_df_manual_array
        if checked:
            return w_df
        w, n = validate_w_df(w_df, self.params.w_df_min, self.params.w_df_max)
        self.n_clipped += n
        return w

    def _output(self, p: float, w: np.ndarray) -> ControlOutput:
        return ControlOutput(
            torque=self._torque.copy(),
            correction=self.u.copy(),
            desired=self._des.copy(),
            actual=self._act.copy(),
            error=self._err.copy(),
            P=float(p),
            w_df=w,
            mu_hat=float(self.est[E_MU]),
        )


def select_w_df(
    w_df: object | None, age_s: float, params: ControllerParams
) -> tuple[np.ndarray, str]:
    """Node-level W_df safety policy (SPEC §2): the received W_df if it is fresh
    (age ≤ ``params.command_stale_s``), has 4 finite entries and lies in the bounds; otherwise the
    manual weights. Returns (w_df (4,), reason) with reason ``"ok"``, ``"none"``, ``"stale"``,
    ``"invalid"`` or ``"out_of_bounds"``."""
    manual = params.w_df_manual_array
    if w_df is None:
        return manual, "none"
    if not (math.isfinite(age_s) and age_s <= params.command_stale_s):
        return manual, "stale"
    try:
        w, n = validate_w_df(w_df, params.w_df_min, params.w_df_max)
    except ValueError:
        return manual, "invalid"
    if n:
        return manual, "out_of_bounds"
    return w, "ok"
