"""``tv_sim`` node: integrates the plant, plays the manoeuvre, owns ``/clock``.

Every control step k it publishes ``/tv/driver_input`` and ``/tv/vehicle_state`` for sim time
t_k = k·dt_control (and ``/clock``; with ``publish_standard`` also the standard inputs
``/tv/imu`` and ``/tv/odom`` a vehicle stack would publish), then advances the plant over one
control period with the ``/tv/wheel_torques`` command answering step k:

- **lockstep**: it waits (wall clock, ``lockstep_timeout``) for that command, so runs are
  deterministic and as fast as the graph answers;
- **realtime**: a wall-clock timer advances every control period; a command that has not
  arrived by then is a missed deadline (counted) and the last command is held.

A command older than ``command_timeout`` (sim time) is ramped out: the correction fades to zero
over ``correction_ramp_time`` and only the driver torque remains (:mod:`tv_sim.command_hold`).
The node exits 0 at the end of the scenario or once |β| > 8°.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from tv_common import topics
from tv_common.frames import yaw_to_quaternion
from tv_common.jit import without_scipy_linalg
from tv_common.ros_params import Param, declare, run_node
from tv_msgs.msg import DriverInput, VehicleState, WheelTorques
from tv_sim.command_hold import CommandHold
from tv_sim.imu import cg_accelerations
from tv_sim.integrate import advance_nb
from tv_sim.manoeuvres import SCENARIOS, scenario_from_parameters
from tv_sim.params import SimConfig, load_params
from tv_sim.vehicle import S_TACT, is_terminated_nb, sideslip_nb, tyre_forces_nb

PARAMS = [
    Param("mode", "lockstep", "timing of the graph", choices=("lockstep", "realtime")),
    Param("scenario", "paper", "scenario preset (manoeuvre, mu, v0, duration)",
          choices=tuple(SCENARIOS)),
    Param("manoeuvre", "", "override the scenario's manoeuvre: paper, step_steer, "
          "sine_with_dwell, constant, csv (empty: the scenario's)"),
    Param("manoeuvre_csv", "", "CSV file (t, delta, tff_fl, tff_fr, tff_rl, tff_rr) for "
          "manoeuvre:=csv"),
    Param("manoeuvre_args", "", "parameters of the manoeuvre, 'KEY=VALUE;KEY=VALUE' (e.g. "
          "'amplitude_deg=180;t0=1.0'; tv launch --manoeuvre-arg)"),
    Param("mu", 0.0, "road friction; 0 = the scenario's [-]", 0.0, 1.5),
    Param("v0_kmh", 0.0, "initial speed; 0 = the scenario's [km/h]", 0.0, 400.0),
    Param("duration", 0.0, "simulated time; 0 = the scenario's [s]", 0.0, 3600.0),
    Param("vehicle", "paper", "vehicle parameter set name or YAML path"),
    Param("dt_physics", 1e-3, "RK4 physics step [s]", 1e-5, 1e-2),
    Param("dt_control", 1e-2, "control period: state/command rate [s]", 1e-4, 0.1),
    Param("command_timeout", 0.05, "hold the last correction this long [s]", 0.0, 10.0),
    Param("correction_ramp_time", 0.2, "then ramp the correction to zero over [s]", 0.0, 10.0),
    Param("lockstep_timeout", 0.5, "lockstep: wall time to wait for a command [s]", 0.001, 60.0),
    Param("min_subscribers", 1, "wait for this many /tv/vehicle_state subscribers", 0, 100),
    Param("start_timeout", 30.0, "give up waiting for subscribers after [s] (wall)", 0.0, 3600.0),
    Param("min_odom_subscribers", 0, "wait for this many /tv/odom subscribers (controller and "
          "tuner on standard inputs)", 0, 100),
    Param("publish_standard", True, "publish the standard inputs /tv/odom (nav_msgs/Odometry) "
          "and /tv/imu (sensor_msgs/Imu) every step"),
    Param("min_command_publishers", 1, "wait for this many /tv/wheel_torques publishers (the "
          "controller; 0: run without one)", 0, 100),
    Param("start_delay", 0.0, "extra settle time once the graph is ready, before step 0 [s] "
          "(wall)", 0.0, 60.0),
    Param("publish_clock", True, "publish /clock (sim time)"),
    Param("wait_for_acks", True, "lockstep: each state reaches every reliable subscriber before "
          "the next is published (no subscriber can fall behind and lose samples)"),
    Param("linger", 0.5, "keep the node alive this long after the last step [s] (wall)",
          0.0, 60.0),
    Param("stats_path", "", "write timing statistics (latency, missed deadlines) as JSON here"),
]


class SimNode(Node):
    """Thin adapter between the plant core and the topics of SPEC.md §2."""

    def __init__(self) -> None:
        super().__init__("tv_sim")
        cfg = declare(self, PARAMS)
        self.cfg = cfg
        scenario = scenario_from_parameters(cfg)  # the launcher runs the same one in-process
        self.manoeuvre = scenario.manoeuvre
        self.scenario = scenario
        self.timing = SimConfig(dt_physics=cfg["dt_physics"], dt_control=cfg["dt_control"])
        self.n_sub = round(self.timing.dt_control / self.timing.dt_physics)
        self.n_steps = round(scenario.duration / self.timing.dt_control)
        vehicle = load_params(cfg["vehicle"])
        self.p = vehicle.as_array()
        self.mu = scenario.mu
        self.x = scenario.initial_state()
        self.k = 0
        self.hold = CommandHold(t_max=vehicle.t_max, timeout=cfg["command_timeout"],
                                ramp_time=cfg["correction_ramp_time"])
        self.command: np.ndarray | None = None  # torque answering step k
        self.delta = 0.0
        self.tff = np.zeros(4)
        self.fx = np.zeros(4)
        self.fy = np.zeros(4)
        self.terminated = False
        # compile / load the numba kernels before the graph starts
        x = self.x.copy()
        tyre_forces_nb(x, 0.0, self.mu, self.p, self.fx, self.fy)
        advance_nb(x, 0.0, np.zeros(4), self.mu, self.p, self.timing.dt_physics, 1)
        self.missed_deadlines = 0
        self.fallback_steps = 0
        self.controller_present = True
        self._published_at = 0.0  # wall time of the last VehicleState publish [s]
        self.latencies: list[float] = []  # state publish -> command receipt [s] (wall)
        self.missed_steps: list[int] = []  # realtime: steps whose command came too late
        # realtime, per step: (k, state published, deadline, sim awake at it, command received)
        # on time.monotonic (one clock for every process: tv bench graph joins the nodes' logs)
        self.step_log: list[tuple[int, float, float, float, float]] = []
        self._command_at = math.nan
        self._ack_timeout = Duration(seconds=cfg["lockstep_timeout"])
        qos = {t: topics.qos_for(t, self.timing.dt_control) for t in topics.TOPIC_TYPES}
        self.pub_state = self.create_publisher(VehicleState, topics.VEHICLE_STATE,
                                               qos[topics.VEHICLE_STATE])
        self.pub_input = self.create_publisher(DriverInput, topics.DRIVER_INPUT,
                                               qos[topics.DRIVER_INPUT])
        self.pub_clock = self.create_publisher(Clock, topics.CLOCK, qos[topics.CLOCK])
        self.pub_imu = self.create_publisher(Imu, topics.IMU, qos[topics.IMU])
        self.pub_odom = self.create_publisher(Odometry, topics.ODOM, qos[topics.ODOM])
        self.inbox = topics.Inbox(topics.WHEEL_TORQUES, WheelTorques, self._validate_cmd,
                                  self._on_command, self.get_logger().warning)
        self.sub_cmd = self.create_subscription(WheelTorques, topics.WHEEL_TORQUES, self.inbox,
                                                qos[topics.WHEEL_TORQUES], raw=True)
        self.get_logger().info(
            f"{cfg['mode']} {scenario.name}: mu {self.mu}, v0 {scenario.v0_kmh} km/h, "
            f"{scenario.duration} s, {self.n_steps} control steps of {self.timing.dt_control} s")

    # ------------------------------------------------------------------ messages in
    @staticmethod
    def _validate_cmd(msg: WheelTorques) -> None:
        topics.check_array(msg, "torque", 4)
        topics.check_array(msg, "correction", 4)

    def _on_command(self, msg: WheelTorques) -> None:
        if msg.step != self.k:  # late answer to an earlier step: superseded
            return
        self.command = np.array(msg.torque, dtype=np.float64)
        self.hold.receive(self.t, np.array(msg.correction, dtype=np.float64))
        self._command_at = time.monotonic()
        self.latencies.append(self._command_at - self._published_at)

    # ------------------------------------------------------------------ the step
    @property
    def t(self) -> float:
        """Sim time of the current step [s]."""
        return self.k * self.timing.dt_control

    def publish_step(self) -> None:
        """Sample the driver and the tyres at t_k and publish input, state and clock."""
        self.delta, tff = self.manoeuvre(self.t)
        self.tff = np.ascontiguousarray(tff, dtype=np.float64)
        tyre_forces_nb(self.x, self.delta, self.mu, self.p, self.fx, self.fy)
        self.terminated = bool(is_terminated_nb(self.x))
        self.command = None
        if self.cfg["publish_clock"]:
            clock = Clock()
            topics.seconds_to_stamp(self.t, clock.clock)
            self.pub_clock.publish(clock)
        di = DriverInput(step=self.k, steering_angle=self.delta, drive_torque=self.tff)
        topics.seconds_to_stamp(self.t, di.header.stamp)
        di.header.frame_id = "base_link"
        self.pub_input.publish(di)
        x = self.x
        st = VehicleState(
            step=self.k, vx=x[0], vy=x[1], yaw=x[2], yaw_rate=x[3], x=x[4], y=x[5],
            sideslip=float(sideslip_nb(x)), steering_angle=self.delta, tire_fx=self.fx.copy(),
            tire_fy=self.fy.copy(), wheel_torque=x[S_TACT:S_TACT + 4].copy(), mu=self.mu,
            terminated=self.terminated)
        st.header.stamp = di.header.stamp
        st.header.frame_id = "base_link"
        self._published_at = time.monotonic()
        self.pub_state.publish(st)
        if self.cfg["publish_standard"]:
            self.publish_standard(di.header.stamp)

    def publish_standard(self, stamp: object) -> None:
        """The standard inputs of step k, stamped like its VehicleState: ``/tv/imu`` (base_link:
        a_x, a_y of the tyre forces / m, a_z = +g, angular velocity z = r, orientation from ψ),
        then ``/tv/odom`` (pose in odom: X, Y, ψ; twist in base_link: vx, vy, r) — the odometry
        last, as the nodes on standard inputs answer it (`tv_sim.imu`, docs/design.md).

        Each is built and published only while it has a matched subscriber: building the two
        messages costs ~100 µs a step, a third of the sim's step in lockstep, for topics no
        one reads on the default inputs (a stack's nodes subscribe, and on standard inputs
        the graph waits for them, `graph_waits_for`)."""
        want_imu = self.pub_imu.get_subscription_count() > 0
        want_odom = self.pub_odom.get_subscription_count() > 0
        if not (want_imu or want_odom):
            return
        x = self.x
        q = yaw_to_quaternion(float(x[2]))
        if want_imu:
            imu = Imu()
            imu.header.stamp = stamp
            imu.header.frame_id = topics.BASE_FRAME
            o = imu.orientation
            o.x, o.y, o.z, o.w = q
            a = imu.linear_acceleration
            a.x, a.y, a.z = cg_accelerations(self.fx, self.fy, self.delta, self.p)
            imu.angular_velocity.z = float(x[3])
            self.pub_imu.publish(imu)
        if want_odom:
            odom = Odometry()
            odom.header.stamp = stamp
            odom.header.frame_id = topics.ODOM_FRAME
            odom.child_frame_id = topics.BASE_FRAME
            pose = odom.pose.pose
            pose.position.x, pose.position.y = float(x[4]), float(x[5])
            o = pose.orientation
            o.x, o.y, o.z, o.w = q
            tw = odom.twist.twist
            tw.linear.x, tw.linear.y, tw.angular.z = float(x[0]), float(x[1]), float(x[3])
            self.pub_odom.publish(odom)

    def advance(self) -> None:
        """Advance the plant one control period with the command for step k (or the fallback)."""
        if self.command is not None:
            t_cmd = self.command
        else:
            t_cmd = self.hold.held_torque(self.t, self.tff)
            self.fallback_steps += 1
        advance_nb(self.x, self.delta, np.ascontiguousarray(t_cmd), self.mu, self.p,
                   self.timing.dt_physics, self.n_sub)
        self.k += 1

    @property
    def finished(self) -> bool:
        return self.terminated or self.k >= self.n_steps

    # ------------------------------------------------------------------ loops
    def graph_waits_for(self) -> str | None:
        """What step 0 still waits for, or None when the graph is ready (matched endpoints):

        - ``min_subscribers`` matched subscriptions of the state, ``min_odom_subscribers`` of
          the odometry (the nodes on standard inputs) and every known IMU subscription matched;
        - ``min_command_publishers`` matched publishers of the command (the controller, which
          subscribes to the state only once its command publisher matched this node's
          subscription, ``wait_for_sim``: so the answer to step 0 cannot be lost);
        - every subscription of the driver input the graph knows, matched (the nodes create
          their state subscription last, and a participant announces its subscriptions in
          order, so a node whose state subscription matched has its input one matched too).
        """
        n_state, need = self.pub_state.get_subscription_count(), self.cfg["min_subscribers"]
        if n_state < need:
            return f"{n_state} of {need} subscribers on {topics.VEHICLE_STATE}"
        n_odom, need = self.pub_odom.get_subscription_count(), self.cfg["min_odom_subscribers"]
        if n_odom < need:
            return f"{n_odom} of {need} subscribers on {topics.ODOM}"
        n_imu, known = self.pub_imu.get_subscription_count(), self.count_subscribers(topics.IMU)
        if n_imu < known:  # as the driver input below: created before the odometry's
            return f"{n_imu} of the {known} subscribers on {topics.IMU} matched"
        n_cmd, need = self.sub_cmd.get_publisher_count(), self.cfg["min_command_publishers"]
        if n_cmd < need:
            return f"{n_cmd} of {need} publishers on {topics.WHEEL_TORQUES}"
        n_in, known = self.pub_input.get_subscription_count(), \
            self.count_subscribers(topics.DRIVER_INPUT)
        if n_in < known:
            return f"{n_in} of the {known} subscribers on {topics.DRIVER_INPUT} matched"
        return None

    def wait_for_graph(self, executor: object) -> bool:
        """Wait until the graph is ready (`graph_waits_for`), then ``start_delay``; False on
        timeout or stop."""
        deadline = time.monotonic() + self.cfg["start_timeout"]
        while (waiting := self.graph_waits_for()) is not None:
            if time.monotonic() > deadline or self.stop_requested():
                self.get_logger().error(f"graph not ready after {self.cfg['start_timeout']} s: "
                                        f"{waiting}")
                return False
            executor.spin_once(timeout_sec=0.005)  # matching is no executor event: poll
        end = time.monotonic() + self.cfg["start_delay"]
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
        return True

    def run_lockstep(self, executor: object) -> None:
        """Publish, wait for the answer (or time out), advance; until the scenario ends."""
        while not self.stop_requested():
            self.publish_step()
            if self.finished:
                return
            # without a controller, keep going (at most 10 ms wall per step) but keep listening
            wait = self.cfg["lockstep_timeout"] if self.controller_present else \
                min(self.cfg["lockstep_timeout"], 0.01)
            deadline = time.monotonic() + wait
            while self.command is None and not self.stop_requested():
                remaining = deadline - time.monotonic()
                if remaining <= 0.0:
                    break
                executor.spin_once(timeout_sec=remaining)
            if self.command is None:  # one that arrived as the wait timed out (a spin of
                executor.spin_once(timeout_sec=0.0)  # ~90 µs: only when it is missing)
            if self.command is None:
                if self.controller_present:
                    self.get_logger().warning(f"no command for step {self.k}: holding, then "
                                              "ramping the correction out")
                self.controller_present = False
                self.missed_deadlines += 1
            elif not self.controller_present:
                self.get_logger().info(f"commands are back at step {self.k}")
                self.controller_present = True
            self.advance()

    def run_realtime(self, executor: object) -> None:
        """Advance on a wall-clock grid of dt_control; a missing command is a missed deadline."""
        period = self.timing.dt_control
        self.publish_step()
        next_tick = time.monotonic() + period
        while not self.stop_requested() and not self.finished:
            while not self.stop_requested():
                remaining = next_tick - time.monotonic()
                if remaining <= 0.0:
                    break
                executor.spin_once(timeout_sec=remaining)
            # a command that arrived while this thread was late is in the executor's queue:
            # take it (without this, one late wake-up of the sim counted as the controller's
            # missed deadline, and every step after a stall too)
            for _ in range(8):
                if self.command is not None:
                    break
                executor.spin_once(timeout_sec=0.0)
            woke = time.monotonic()
            if self.command is None:
                self.missed_deadlines += 1
                self.missed_steps.append(self.k)
            self.step_log.append((self.k, self._published_at, next_tick, woke,
                                  self._command_at if self.command is not None else math.nan))
            self.advance()
            self.publish_step()
            next_tick += period
            if next_tick < time.monotonic() - period:  # fell far behind: re-anchor the grid
                next_tick = time.monotonic() + period

    def spin(self, executor: object) -> int:
        if not self.wait_for_graph(executor):
            return 1
        self.started_stepping = time.monotonic()  # step 0 is published now
        self.get_logger().info("graph ready: running")
        t0, cpu0 = self.started_stepping, time.process_time()
        (self.run_lockstep if self.cfg["mode"] == "lockstep" else self.run_realtime)(executor)
        wall = time.monotonic() - t0
        self.run_cpu_s = time.process_time() - cpu0  # this process (all its nodes, composed)
        end = time.monotonic() + self.cfg["linger"]  # let the last messages be delivered
        while time.monotonic() < end and not self.stop_requested():
            executor.spin_once(timeout_sec=0.02)
        rate = self.t / wall if wall > 0 else math.inf
        self.get_logger().info(
            f"done at step {self.k} (t = {self.t:.2f} s, terminated: {self.terminated}) in "
            f"{wall:.2f} s wall ({rate:.1f}x real time); missed deadlines {self.missed_deadlines}"
            f", fallback steps {self.fallback_steps}, rejected commands {self.inbox.rejected}")
        if self.cfg["stats_path"]:
            self.write_stats(wall)
        return 0

    def write_stats(self, wall: float) -> None:
        """Timing statistics of the run as JSON (``stats_path``), for ``tv bench graph``."""
        lat = np.array(self.latencies) * 1e3
        pct = (lambda q: float(np.percentile(lat, q))) if lat.size else (lambda q: float("nan"))
        stats = {"mode": self.cfg["mode"], "steps": self.k, "sim_time_s": self.t,
                 "wall_s": wall, "x_real_time": self.t / wall if wall > 0 else None,
                 "missed_deadlines": self.missed_deadlines, "fallback_steps": self.fallback_steps,
                 "commands": int(lat.size), "latency_ms_p50": pct(50), "latency_ms_p99": pct(99),
                 "latency_ms_max": float(lat.max()) if lat.size else float("nan"),
                 "missed_steps": self.missed_steps[:1000],
                 "step0_monotonic": self.started_stepping, "run_cpu_s": self.run_cpu_s}
        if self.step_log:
            stats["step_log"] = dict(zip(("step", "published", "deadline", "woke", "command"),
                                         map(list, zip(*self.step_log, strict=True)),
                                         strict=True))
        with open(self.cfg["stats_path"], "w") as f:
            json.dump(stats, f, indent=2)


def main(argv: list[str] | None = None) -> int:
    """Console script ``tv_sim``."""
    without_scipy_linalg()  # numba's BLAS support: the kernels use none
    return run_node("tv_sim", SimNode, lambda node, ex: node.spin(ex), argv)


if __name__ == "__main__":
    raise SystemExit(main())
