"""``tv_controller`` node: CIM + torque-vectoring allocator on every ``/tv/vehicle_state``.

For each VehicleState of step k it pairs the DriverInput of the same step (waiting at most
``driver_input_wait`` for it, then using the latest one), runs one step of
:class:`~tv_controller.controller.TorqueVectoringController` (the same numba kernel as the
in-process closed loop) and publishes ``/tv/wheel_torques`` and ``/tv/cg_forces`` for step k.

W_df comes from ``/tv/w_df``; it falls back to the manual weights (source ``fallback``) when the
last weights are older than ``w_df_timeout`` (node clock) or invalid (non-finite, wrong length,
outside [40, 1000]). With ``wait_for_weights`` (lockstep) the step that starts agent period j
waits for the tuner's weights of period j, so the graph applies new weights at exactly the step
the in-process loop does. The weights actually applied are published on ``/tv/w_df_applied``
whenever they or their source change.

With ``inputs:=standard`` the node reads ``/tv/odom`` + ``/tv/imu`` + ``/tv/driver_input``
instead (what a vehicle stack publishes; never ``/tv/vehicle_state``):
`standard_node.StandardControllerMixin`.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from tv_common import topics
from tv_common.diagnostics import Diagnostics
from tv_common.jit import without_scipy_linalg
from tv_common.ros_params import Param, declare, run_node
from tv_controller.controller import Choose, TorqueVectoringController
from tv_controller.observation_box import InPeriodGuard, load_step_box
from tv_controller.params import RECOMMENDED_PRESET, load_controller_params, validate_w_df
from tv_controller.sideslip_shield import SHIELD_MODES, SideslipShield, shield_on
from tv_controller.standard_inputs import STANDARD_PARAMS, WHEEL_MODEL_PARAM
from tv_controller.standard_node import StandardControllerMixin
from tv_msgs.msg import CgForces, ControlWeights, DriverInput, VehicleState, WheelTorques
from tv_sim.params import load_params
from tv_sim.vehicle import initial_state

PARAMS = [
    Param("preset", RECOMMENDED_PRESET, "controller parameter set name or YAML path (W_E, W_df "
          "bounds, CIM; envelope: the recommended, paper: the paper's)"),
    Param("vehicle", "paper", "vehicle parameter set name or YAML path (geometry, R_eff)"),
    Param("manual_w_df", [100.0, 100.0, 100.0, 100.0],
          "fallback W_df diagonal FL, FR, RL, RR, each in [40, 1000]"),
    Param("w_df_timeout", 1.5, "W_df older than this falls back to manual [s]", 0.0, 3600.0),
    Param("wait_for_weights", False, "lockstep: wait for the W_df of each agent period"),
    Param("weights_timeout", 0.5, "wait_for_weights: wall-time limit [s]", 0.001, 60.0),
    Param("agent_period", 0.5, "tuner period [s]", 0.01, 60.0),
    Param("control_period", 0.01, "control period [s] (QoS deadline, agent-step boundary)",
          1e-4, 1.0),
    Param("stats_path", "", "write per-step timing (state received, command published; "
          "time.monotonic) as JSON here at shutdown (tv bench graph)"),
    Param("wait_for_sim", False, "subscribe to the state only once /tv/wheel_torques has a "
          "subscriber (the sim): the answer to the first state cannot be lost (tv launch)"),
    Param("driver_input_wait", 0.005, "wait this long for the DriverInput of a state [s] wall",
          0.0, 1.0),
    Param("domain_guard_box", "", "beyond the paper: the domain guard's file (tv guard); from "
          "the first step of an agent period whose error, state, friction estimate or steering "
          "(road-wheel angle and its rate, if the file bounds them) leave its "
          "controller box, that period runs on the manual W_df (source domain_guard), and so "
          "do the next periods of the file's hold; empty: off"),
    Param("sideslip_shield", "auto", "beyond the paper: at the start of each agent period the "
          "controller's model (nominal vehicle on its friction estimate, driver inputs held) "
          "predicts the period with the tuner's and the manual W_df; a larger peak |beta| puts "
          "the period on the manual W_df (source sideslip_shield); auto: enabled with the "
          "envelope preset, disabled with paper", choices=SHIELD_MODES),
    *STANDARD_PARAMS,  # inputs:=standard: odometry + IMU + driver input (standard_node.py)
    WHEEL_MODEL_PARAM,
]


@dataclass
class Weights:
    """Last valid W_df received, with its agent step, source and receipt time [s] (node clock)."""

    w_df: np.ndarray
    step: int
    source: str
    received: float


class ControllerNode(StandardControllerMixin, Node):
    """Thin adapter: messages → :class:`TorqueVectoringController` → messages (on standard
    inputs: `StandardControllerMixin`)."""

    def __init__(self) -> None:
        super().__init__("tv_controller")
        cfg = declare(self, PARAMS)
        self.cfg = cfg
        cparams = load_controller_params(cfg["preset"])
        manual, _ = validate_w_df(np.array(cfg["manual_w_df"], dtype=np.float64),
                                  cparams.w_df_min, cparams.w_df_max)
        cparams = cparams.replace(w_df_manual=tuple(manual), command_stale_s=cfg["w_df_timeout"])
        self.params = cparams
        vehicle = load_params(cfg["vehicle"])
        self.core = TorqueVectoringController(vehicle, cparams, dt_control=cfg["control_period"])
        # compile / load the numba kernel now, not on the first state of a run
        self.core.step(0.0, np.zeros(4), 20.0, 0.0, 0.0, np.zeros(4), np.zeros(4), np.zeros(4))
        self.core.reset()
        self.manual = cparams.w_df_manual_array
        self.n_agent = max(1, round(cfg["agent_period"] / cfg["control_period"]))
        self.in_guard: InPeriodGuard | None = None
        if cfg["domain_guard_box"]:
            box, hold = load_step_box(Path(cfg["domain_guard_box"]))
            self.in_guard = InPeriodGuard(box, self.manual, self.n_agent, cfg["control_period"],
                                          hold)
            # and the guard's two-half step (a compile in the middle of a run stalls it)
            self.core.step(0.0, np.zeros(4), 20.0, 0.0, 0.0, np.zeros(4), np.zeros(4),
                           np.zeros(4), choose=lambda _e, _m, w: w)
            self.core.step_measured(0.0, np.zeros(4), 20.0, 0.0, 0.0, np.zeros(3),
                                    choose=lambda _e, _m, w: w)
            self.core.reset()
        self.shield: SideslipShield | None = None
        self.shield_key: tuple[int, bytes] | None = None  # (agent period, W_df) decided
        if shield_on(cfg["sideslip_shield"], cfg["preset"]):
            self.shield = SideslipShield(vehicle.as_array(), self.core.c, self.manual,
                                         self.n_agent, cfg["control_period"])
            # compile / load the kernel now
            self.shield.predicted_peak_beta(initial_state(20.0), self.core.u, self.core.est, 0.0,
                                            np.zeros(4), self.manual)
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.weights: Weights | None = None
        self.applied_source = ""
        self.applied_w = np.full(4, np.nan)
        self.inputs = topics.DriverInputs()
        self.pending: VehicleState | None = None
        self.pending_since = 0.0
        self.steps = 0
        self.fallback_steps = 0
        self.weight_waits_timed_out = 0
        self.input_substitutions = 0
        # stats_path: per step (k, state received, command published) on time.monotonic
        self.step_log: list[tuple[int, float, float]] | None = [] if cfg["stats_path"] else None
        qos = {t: topics.qos_for(t, cfg["control_period"]) for t in topics.TOPIC_TYPES}
        self.pub_torques = self.create_publisher(WheelTorques, topics.WHEEL_TORQUES,
                                                 qos[topics.WHEEL_TORQUES])
        self.pub_forces = self.create_publisher(CgForces, topics.CG_FORCES, qos[topics.CG_FORCES])
        self.pub_applied = self.create_publisher(ControlWeights, topics.W_DF_APPLIED,
                                                 qos[topics.W_DF_APPLIED])
        log = self.get_logger().warning
        self.in_state = topics.Inbox(topics.VEHICLE_STATE, VehicleState,
                                     topics.validate_vehicle_state, self._on_state, log)
        self.in_input = topics.Inbox(topics.DRIVER_INPUT, DriverInput,
                                     topics.validate_driver_input, self._on_input, log)
        self.in_w = topics.Inbox(topics.W_DF, ControlWeights, self._validate_weights,
                                 self._on_weights, log)
        self.standard = cfg["inputs"] == "standard"
        if self.standard:
            self._init_standard(cfg, vehicle, cparams)
            self.std_in.subscribe_inputs()
        # the state last: a participant announces its subscriptions in order, so once the sim
        # sees this node's state subscription its input and weights ones are known too
        for inbox in (self.in_w,) if self.standard else (self.in_input, self.in_w):
            self.create_subscription(inbox.msg_type, inbox.topic, inbox, qos[inbox.topic],
                                     raw=True)
        self._state_qos = qos[topics.VEHICLE_STATE]
        # runs only while a state waits for its driver input or weights
        self.pending_timer = self.create_timer(0.001, self._check_pending, clock=self.steady)
        self.pending_timer.cancel()
        self._state_gate = None
        if cfg["wait_for_sim"]:  # subscribe once the sim can receive our answer to step 0
            self._state_gate = self.create_timer(0.002, self._subscribe_state_when_answered,
                                                 clock=self.steady)
        else:
            self._subscribe_state()
        Diagnostics(self, self._diagnostic_values, self._diagnostic_level)

    # ------------------------------------------------------------------ inputs
    def _subscribe_state(self) -> None:
        if self.standard:  # the odometry plays the state's part
            self.std_in.subscribe_odom()
            return
        self.create_subscription(VehicleState, topics.VEHICLE_STATE, self.in_state,
                                 self._state_qos, raw=True)

    def _subscribe_state_when_answered(self) -> None:
        """``wait_for_sim``: the state subscription appears only once the command publisher has
        matched a subscriber (the sim), so the sim, which starts on its state subscribers,
        cannot publish a step whose answer would be lost."""
        if self.pub_torques.get_subscription_count() > 0:
            self._state_gate.cancel()
            self._subscribe_state()

    def _validate_weights(self, msg: ControlWeights) -> None:
        w = topics.check_array(msg, "w_df", 4)
        if np.any(w < self.params.w_df_min) or np.any(w > self.params.w_df_max):
            raise topics.InvalidMessage(
                f"w_df {w.tolist()} outside [{self.params.w_df_min}, {self.params.w_df_max}]")

    def _on_weights(self, msg: ControlWeights) -> None:
        self.weights = Weights(np.array(msg.w_df, dtype=np.float64).reshape(4), int(msg.step),
                               msg.source or "tuner", self._now())
        self._check_pending()

    def _on_input(self, msg: DriverInput) -> None:
        self.inputs.add(msg)
        if self.pending is not None and self.pending.step == msg.step:
            self._check_pending()

    def _on_state(self, msg: VehicleState) -> None:
        if self.pending is not None:  # superseded before it could be answered
            self._compute(self.pending, self._weights_for(self.pending.step, force=True))
        self.pending = msg
        self.pending_since = time.monotonic()
        self._check_pending()
        if self.pending is not None:
            self.pending_timer.reset()

    # ------------------------------------------------------------------ the step
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _weights_for(self, step: int, force: bool) -> tuple[np.ndarray, str] | None:
        """W_df and source for control step ``step``; None = keep waiting for the tuner."""
        w = self.weights
        if self.cfg["wait_for_weights"] and step % self.n_agent == 0 and not force:
            if w is None or w.step < step // self.n_agent:
                return None
        if w is None:
            return self.manual, "fallback"
        age = self._now() - w.received
        if self.cfg["wait_for_weights"] and w.step == step // self.n_agent:
            age = 0.0  # the weights of this very period: fresh whatever the clock says
        if not (math.isfinite(age) and age <= self.cfg["w_df_timeout"]):
            return self.manual, "fallback"
        return w.w_df, w.source

    def _check_pending(self) -> None:
        if self.standard:
            self._check_pending_odom()
            return
        msg = self.pending
        if msg is None:
            return
        waited = time.monotonic() - self.pending_since
        if self.inputs.get(msg.step) is None and waited < self.cfg["driver_input_wait"]:
            return
        weights = self._weights_for(msg.step, force=waited >= self.cfg["weights_timeout"])
        if weights is None:
            return
        if self.cfg["wait_for_weights"] and waited >= self.cfg["weights_timeout"] and \
                msg.step % self.n_agent == 0:
            self.weight_waits_timed_out += 1
        self._compute(msg, weights)

    def _compute(self, msg: VehicleState, weights: tuple[np.ndarray, str]) -> None:
        self.pending = None
        self.pending_timer.cancel()
        di = self.inputs.get(msg.step)
        if di is None:
            self.input_substitutions += 1
            di = self.inputs.latest
        delta = msg.steering_angle if di is None else di.steering_angle
        tff = np.zeros(4) if di is None else np.asarray(di.drive_torque, dtype=np.float64)
        w, source = weights
        w, source = self._shielded(
            msg.step, lambda: np.array([msg.vx, msg.vy, msg.yaw, msg.yaw_rate, msg.x, msg.y,
                                        *msg.wheel_torque], dtype=np.float64),
            self.core, delta, tff, w, source)
        # w: the manual weights (validated at start-up) or weights validated on receipt
        out = self.core.step(delta, tff, msg.vx, msg.vy, msg.yaw_rate, msg.tire_fx, msg.tire_fy,
                             msg.wheel_torque, w, checked=True,
                             choose=self._guard(msg.step, msg.vx, msg.vy, msg.yaw_rate, delta))
        self._publish_step(msg.step, msg.header, out, out.w_df, self._guarded_source(source))

    def _shielded(self, step: int, state: Callable[[], np.ndarray], core: object, delta: float,
                  tff: np.ndarray, w: np.ndarray, source: str) -> tuple[np.ndarray, str]:
        """The sideslip shield (``sideslip_shield``) for control step ``step``: decided once per
        agent period and W_df — at the period's first step in lockstep, as `ClosedLoop` does —
        from the model's start ``state()`` (10,), the correction and CIM state of ``core`` (a
        `TorqueVectoringController`) before this step, and the driver's inputs."""
        if self.shield is None or source == "fallback":
            return w, source
        key = (step // self.n_agent, w.tobytes())
        if key != self.shield_key:
            self.shield_key = key
            self.shield.choose(state(), core.u, core.est, delta, tff, w)
        # last_vetoed: the decision of this period and W_df (choose runs once per key)
        return (self.manual, "sideslip_shield") if self.shield.last_vetoed else (w, source)

    def _guard(self, step: int, vx: float, vy: float, r: float,
               delta: float) -> Choose | None:
        """The in-period domain guard (``domain_guard_box``) for this step (the state and the
        driver's road-wheel angle δ, rad): the manual W_df from the first step of an agent
        period outside its box to the period's end."""
        if self.in_guard is None:
            return None
        guard = self.in_guard
        return lambda error, mu_hat, w: guard.choose(step, w, error, vx, vy, r, mu_hat, delta)

    def _guarded_source(self, source: str) -> str:
        """``domain_guard`` for a step the guard put on the manual W_df, unless the weights
        were the stale-tuner fallback anyway (which stays counted as such)."""
        guard = self.in_guard
        if guard is not None and guard.last_replaced and source != "fallback":
            return "domain_guard"
        return source

    def _publish_step(self, step: int, header: object, out: object, w: np.ndarray,
                      source: str) -> None:
        """Command, C.G. forces and (on a change) the applied weights of control step ``step``,
        stamped with ``header`` (that of the state or odometry answered)."""
        self.steps += 1
        if source == "fallback":
            self.fallback_steps += 1
        cmd = WheelTorques(step=step, torque=out.torque, correction=out.correction)
        cmd.header = header
        self.pub_torques.publish(cmd)
        if self.step_log is not None:
            self.step_log.append((step, self.pending_since, time.monotonic()))
        forces = CgForces(step=step, desired=out.desired, actual=out.actual,
                          error=out.error, performance_index=out.P, w_df=out.w_df)
        forces.header = header
        self.pub_forces.publish(forces)
        if source != self.applied_source or not np.array_equal(w, self.applied_w):
            if source == "fallback" and self.applied_source not in ("", "fallback"):
                self.get_logger().warning("W_df stale or missing: using the manual weights")
            self.applied_source, self.applied_w = source, np.array(w)
            applied = ControlWeights(step=step // self.n_agent, w_df=w, source=source)
            applied.header = header
            self.pub_applied.publish(applied)

    # ------------------------------------------------------------------ diagnostics
    def _diagnostic_values(self) -> dict[str, object]:
        return {"steps": self.steps, "w_df_source": self.applied_source,
                "w_df": self.applied_w.tolist(), "fallback_steps": self.fallback_steps,
                "rejected_vehicle_state": self.in_state.rejected,
                "rejected_driver_input": self.in_input.rejected,
                "rejected_w_df": self.in_w.rejected,
                "weight_waits_timed_out": self.weight_waits_timed_out,
                "domain_guard_steps": self.in_guard.steps_replaced
                if self.in_guard is not None else 0,
                "sideslip_shield_periods": self.shield.periods_vetoed
                if self.shield is not None else 0,
                "driver_input_substitutions": self.input_substitutions,
                "inputs": self.cfg["inputs"],
                **(self._standard_diagnostics() if self.standard else {})}

    def _diagnostic_level(self) -> tuple[int, str]:
        if self.applied_source == "fallback":
            return DiagnosticStatus.WARN, "manual fallback weights"
        return DiagnosticStatus.OK, "ok"

    def shutdown(self) -> None:
        if self.step_log:
            with open(self.cfg["stats_path"], "w") as f:
                json.dump(dict(zip(("step", "received", "published"),
                                   map(list, zip(*self.step_log, strict=True)), strict=True)), f)
        self.get_logger().info(
            f"{self.steps} steps, fallback steps {self.fallback_steps}, rejected: state "
            f"{self.in_state.rejected}, input {self.in_input.rejected}, w_df {self.in_w.rejected}")


def main(argv: list[str] | None = None) -> int:
    """Console script ``tv_controller``."""
    without_scipy_linalg()  # numba's BLAS support: the kernels use none
    return run_node("tv_controller", ControllerNode, argv=argv)


if __name__ == "__main__":
    raise SystemExit(main())
