"""The torque-vectoring controller on standard inputs (odometry + IMU + driver input).

One control step from a `StandardSample` (what ``/tv/odom``, ``/tv/imu`` and
``/tv/driver_input`` of one stamp carry):

    F      = [m a_x, m a_y, I_z ṙ]                   (`measured.ImuForces`, ṙ from yaw rates)
    T̂_act, f̂_x                                        (`wheel_model.WheelModel`; or, with
                                                        ``wheel_model`` False, T_act = the last
                                                        command and no anti-windup)
    T_cmd  = `TorqueVectoringController.step_measured`(δ, T_ff, vx, vy, r, F, T̂_act, f̂_x, W_df)

The controller node (``inputs:=standard``) and the in-process reference of that graph
(`standard_loop.StandardInputLoop`) both run this class, so they give the same commands.
"""

from __future__ import annotations

import numpy as np

from tv_controller.controller import Choose, ControlOutput, TorqueVectoringController
from tv_controller.measured import ImuForces, StandardSample
from tv_controller.params import ControllerParams
from tv_controller.wheel_model import WheelModel


class StandardInputController:
    """Stateful single-vehicle controller on standard inputs (see the module doc)."""

    def __init__(self, vehicle_params: object | None = None,
                 params: ControllerParams | None = None, dt_control: float = 0.01,
                 yaw_acceleration: str = "bdf2", wheel_model: bool = True,
                 tv_enabled: bool = True) -> None:
        """vehicle_params: the nominal vehicle (geometry, R_eff, τ_m, tyres; default ``paper``);
        yaw_acceleration: ṙ scheme of `ImuForces` (``bdf2`` or ``backward``); wheel_model: True
        → T̂_act and f̂_x from `WheelModel` (anti-windup on); False → T_act = the last command,
        anti-windup off."""
        if vehicle_params is None:
            from tv_sim.params import load_params

            vehicle_params = load_params("paper")
        self.core = TorqueVectoringController(vehicle_params, params, tv_enabled, dt_control)
        self.imu = ImuForces.from_controller_array(self.core.c, method=yaw_acceleration)
        self.wheels = WheelModel(vehicle_params, self.core.c, dt_control) if wheel_model \
            else None

    @property
    def c(self) -> np.ndarray:
        """The controller array."""
        return self.core.c

    def reset(self) -> None:
        """Start of a run: u = 0, μ̂ = μ_nom, no yaw-rate history, motors at rest."""
        self.core.reset()
        self.imu.reset()
        if self.wheels is not None:
            self.wheels.reset()

    def model_state(self, s: StandardSample) -> np.ndarray:
        """The vehicle state (10,) this controller believes in before the step of ``s``: the
        odometry's vx, vy, ψ, r, X, Y and the delivered torques T̂_act of the wheel model (the
        last command without it) — where the sideslip shield's model starts."""
        t_act = self.wheels.t_act if self.wheels is not None else self.core.last_command
        return np.array([s.vx, s.vy, s.yaw, s.r, s.x, s.y, *t_act], dtype=np.float64)

    def step(self, s: StandardSample, w_df: np.ndarray | None = None,
             checked: bool = False, choose: Choose | None = None) -> ControlOutput:
        """One control step (the samples in time order; W_df and ``choose`` as in
        `TorqueVectoringController.step`)."""
        actual = self.imu.update(s.t, s.a_x, s.a_y, s.gyro_z)
        if self.wheels is None:
            return self.core.step_measured(s.delta, s.tff, s.vx, s.vy, s.r, actual, None, None,
                                           w_df, checked, choose)
        fx = self.wheels.wheel_forces(s.vx, s.vy, s.r, s.delta, actual[1])
        out = self.core.step_measured(s.delta, s.tff, s.vx, s.vy, s.r, actual,
                                      self.wheels.t_act, fx, w_df, checked, choose)
        self.wheels.command(out.torque)
        return out
