"""In-process reference of the graph on standard inputs (``tv launch --inputs standard``).

What the nodes compute when the controller and the tuner read ``/tv/odom`` + ``/tv/imu`` +
``/tv/driver_input`` instead of ``/tv/vehicle_state``, step by step in one process:

1. sim: driver inputs (δ_k, T_ff,k) and the tyre forces at x(t_k); the odometry (vx, vy, r, X, Y,
   yaw as a quaternion) and the IMU (a_x, a_y = tyre forces / m: `tv_sim.imu`) of step k;
2. tuner: the yaw unwrapped from the quaternion and the observation of `StandardObserver`
   (every step; W_df chosen from the observation at steps 50 j);
3. controller: `StandardInputController` — F = m a_x, m a_y, I_z ṙ (ṙ from consecutive yaw
   rates), T̂_act and f̂_x of the wheel model, `TorqueVectoringController.step_measured`;
4. the plant advances over the control period with T_cmd,k (RK4, as the sim node);
5. terminated once |β| > 8° (or a non-finite state): t_end = t_{k+1}.

A lockstep graph on standard inputs equals this loop to rounding (tests/graph/
test_standard_inputs.py), so comparing it with `closed_loop.ClosedLoop` (the graph on
``/tv/vehicle_state``) measures what the standard inputs cost: ṙ from yaw-rate differences
instead of the tyres' yaw moment, T_act and f_x from the wheel model instead of the plant.
One Python iteration per control step (~0.1 ms): a reference, not a training loop.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tv_common.frames import yaw_to_quaternion
from tv_controller.closed_loop import WdfSpec, _Base
from tv_controller.measured import StandardObserver, StandardSample, Unwrapper
from tv_controller.metrics import Metrics, compute_metrics
from tv_controller.observation_box import InPeriodGuard
from tv_controller.params import E_MU, ControllerParams
from tv_controller.scenario import sample_driver_inputs
from tv_controller.standard_controller import StandardInputController
from tv_controller.trace import (
    N_TRACE,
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
    Trace,
)
from tv_sim.imu import cg_accelerations
from tv_sim.integrate import advance_nb
from tv_sim.params import SimConfig, VehicleParams, validate_mu
from tv_sim.vehicle import (
    N_STATE,
    S_PSI,
    S_R,
    S_VX,
    S_VY,
    S_X,
    S_Y,
    initial_state,
    is_terminated_nb,
    tyre_forces_nb,
)


class StandardInputLoop(_Base):
    """Single-vehicle loop of the standard-input graph; ``run`` as `ClosedLoop.run`.

    ``yaw_acceleration`` and ``wheel_model`` are the controller node's parameters of the same
    names (`StandardInputController`)."""

    def __init__(self, vehicle_params: VehicleParams | str | None = None,
                 controller_params: ControllerParams | None = None,
                 sim_config: SimConfig | None = None, tv_enabled: bool = True,
                 controller_vehicle_params: VehicleParams | None = None,
                 yaw_acceleration: str = "bdf2", wheel_model: bool = True) -> None:
        super().__init__(vehicle_params, controller_params, sim_config, tv_enabled,
                         controller_vehicle_params)
        self.controller_vehicle = controller_vehicle_params or self.vehicle_params
        self.yaw_acceleration = yaw_acceleration
        self.wheel_model = bool(wheel_model)

    def run(self, mu: float | None = None, v0: float | None = None, scenario: Any = "paper",
            w_df: WdfSpec = None, duration: float | None = None) -> tuple[Trace, Metrics]:
        """Whole episode: μ (-), v0 (m/s; None → the scenario's), w_df None (manual), constant
        (4,), per-agent-step array (n_agent_steps, 4) or ``policy(agent_step, obs (9,))``;
        the observation is the tuner node's on standard inputs (`StandardObserver`), in the
        layout of a callable's ``observation_layout`` (`tv_rl_tuner.tuners.schedule`) or else
        the loop's."""
        self._setup(scenario, duration)
        sc = self.scenario
        mu = float(validate_mu(sc.mu if mu is None else mu))
        v0 = sc.v0 if v0 is None else v0
        if v0 is None:
            raise ValueError("v0 is required for this scenario")
        delta_seq, tff_seq = sample_driver_inputs(sc.manoeuvre, self.n_steps, self.dt_control)
        schedule = self._schedule(w_df)
        ctrl = StandardInputController(self.controller_vehicle, self.controller_params,
                                       self.dt_control, self.yaw_acceleration, self.wheel_model,
                                       self.tv_enabled)
        observer = StandardObserver(self.c, self._run_layout(w_df), self.dt_control)
        unwrap = Unwrapper()
        x = initial_state(float(v0))
        fx, fy = np.empty(4), np.empty(4)
        buf = np.empty((self.n_steps, N_TRACE))
        w = self._w(self.controller_params.w_df_manual)[0]
        k, terminated, n_clipped = 0, False, 0
        if self.sideslip_shield is not None:
            self.sideslip_shield.reset()
        guard = None
        if self.in_period_guard is not None:
            box, fallback, hold = self.in_period_guard
            guard = InPeriodGuard(box, fallback, self.steps_per_agent, self.dt_control, hold)
        while k < self.n_steps and not terminated:
            t = round(k * self.dt_control * 1e9) * 1e-9  # as the graph's stamp (integer ns)
            delta, tff = float(delta_seq[k]), tff_seq[k]
            tyre_forces_nb(x, delta, mu, self.p, fx, fy)
            a_x, a_y, _ = cg_accelerations(fx, fy, delta, self.p)
            q = yaw_to_quaternion(float(x[S_PSI]))
            sample = StandardSample(t=t, vx=float(x[S_VX]), vy=float(x[S_VY]), yaw=unwrap(*q),
                                    r=float(x[S_R]), x=float(x[S_X]), y=float(x[S_Y]), a_x=a_x,
                                    a_y=a_y, gyro_z=float(x[S_R]), delta=delta, tff=tff)
            obs = observer.step(sample)
            if k % self.steps_per_agent == 0:
                w, n = self._w(schedule(k // self.steps_per_agent, obs))
                n_clipped += n
                if self.sideslip_shield is not None and self.tv_enabled:
                    w = self.sideslip_shield.choose(ctrl.model_state(sample), ctrl.core.u,
                                                    ctrl.core.est, delta, tff, w)
            choose = None
            if guard is not None:
                def choose(error, mu_hat, w_k, k=k, s=sample):
                    return guard.choose(k, w_k, error, s.vx, s.vy, s.r, mu_hat, s.delta)
            out = ctrl.step(sample, w, checked=True, choose=choose)
            row = buf[k]
            row[T_T] = t
            row[T_STATE:T_STATE + N_STATE] = x
            row[T_DELTA] = delta
            row[T_TFF:T_TFF + 4] = tff
            row[T_FX:T_FX + 4] = fx
            row[T_FY:T_FY + 4] = fy
            row[T_DES:T_DES + 3] = out.desired
            row[T_ACT:T_ACT + 3] = out.actual
            row[T_ERR:T_ERR + 3] = out.error
            row[T_P] = out.P
            row[T_TORQUE:T_TORQUE + 4] = out.torque
            row[T_CORR:T_CORR + 4] = out.correction
            row[T_WDF:T_WDF + 4] = out.w_df
            row[T_BETA] = math.atan2(x[S_VY], x[S_VX])
            row[T_MUHAT] = ctrl.core.est[E_MU]
            advance_nb(x, delta, np.ascontiguousarray(out.torque), mu, self.p, self.dt_physics,
                       self.n_sub)
            k += 1
            terminated = bool(is_terminated_nb(x))
        self.guard_steps = 0 if guard is None else guard.steps_replaced
        trace = Trace(buf[:k].copy(), x.copy(), terminated, k * self.dt_control, mu, float(v0),
                      self.tv_enabled, n_clipped)
        return trace, compute_metrics(trace, self.c)

    def _schedule(self, w_df: WdfSpec) -> Any:
        """``f(agent_step, obs) -> W_df`` of a `run` argument."""
        if w_df is None or (not callable(w_df) and np.ndim(w_df) == 1):
            fixed = self.controller_params.w_df_manual if w_df is None else w_df
            return lambda _j, _obs: fixed
        if callable(w_df):
            return w_df
        sched = np.asarray(w_df, dtype=np.float64)
        if sched.ndim != 2 or len(sched) == 0:
            raise ValueError(f"w_df schedule must have shape (n_agent_steps, 4), got "
                             f"{sched.shape}")
        return lambda j, _obs: sched[min(j, len(sched) - 1)]
