"""``tv launch``: start the node graph as separate OS processes, run one scenario, print metrics.

There is no ``ros2 launch`` in the PyPI wheels, so this is the project's own launcher. It starts
``tv_sim``, ``tv_controller``, ``tv_tuner`` (and ``tv_recorder`` with ``--record``) with their
YAML parameter files plus command-line overrides, watches them with an in-process monitor node
that collects the run's per-step data, and stops every child cleanly at the end of the scenario,
on SIGINT/SIGTERM, or when any child dies.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

MODES = ("lockstep", "realtime")
WEIGHTS = ("manual", "ga", "policy", "random")
STOP_TIMEOUT = 5.0  # s a child gets to exit after SIGINT before SIGKILL


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``tv launch``."""
    parser.add_argument("--mode", choices=MODES, default="lockstep",
                        help="lockstep: deterministic, as fast as the nodes go; realtime: 100 Hz "
                             "wall-clock timer (default: %(default)s)")
    parser.add_argument("--scenario", default="paper",
                        help="manoeuvre/scenario name: paper, ood, step_steer, sine_with_dwell, "
                             "constant (default: %(default)s)")
    parser.add_argument("--mu", type=float, default=None,
                        help="road friction (default: the scenario's, 0.4 for paper)")
    parser.add_argument("--v0", type=float, default=None, metavar="KMH",
                        help="initial speed in km/h (default: the scenario's, 100 for paper)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="simulated seconds (default: the scenario's, 15 for paper)")
    parser.add_argument("--weights", choices=WEIGHTS, default="manual",
                        help="where W_df comes from (default: %(default)s)")
    parser.add_argument("--policy", type=Path, default=None,
                        help="DDPG checkpoint for --weights policy (default: the shipped policy)")
    parser.add_argument("--ga", type=Path, default=None, help="tv ga result JSON for --weights ga")
    parser.add_argument("--seed", type=int, default=0, help="seed for --weights random")
    parser.add_argument("--record", type=Path, default=None, metavar="RUN.mcap",
                        help="record every /tv topic and /clock to an MCAP file")
    parser.add_argument("--summary-json", type=Path, default=None, metavar="PATH",
                        help="write the run's metrics as JSON")
    parser.add_argument("--trace", type=Path, default=None, metavar="PATH.npz",
                        help="write the per-step data the monitor received (for analysis/tests)")
    parser.add_argument("--log-dir", type=Path, default=None,
                        help="where each node's output goes (default: a temporary folder)")
    parser.add_argument("--timeout", type=float, default=600.0, metavar="S",
                        help="wall-clock limit of the whole run (default: %(default)s)")
    parser.add_argument("--verbose", action="store_true", help="echo the nodes' output")


def stop_process(proc: subprocess.Popen, timeout: float = STOP_TIMEOUT) -> int:
    """SIGINT a node process, wait ``timeout`` s, then SIGKILL; return its exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def param_args(params: dict[str, object]) -> list[str]:
    """``-p key:=value`` arguments (booleans as ``true``/``false``) for ``--ros-args``."""
    out: list[str] = []
    for key, value in params.items():
        if isinstance(value, bool):
            value = "true" if value else "false"
        out += ["-p", f"{key}:={value}"]
    return out


@dataclass
class Child:
    """One node process of the graph."""

    name: str
    cmd: list[str]
    log_path: Path
    proc: subprocess.Popen | None = None
    _log: object = field(default=None, repr=False)

    def start(self, env: dict[str, str]) -> None:
        self._log = open(self.log_path, "w")  # noqa: SIM115 - closed in stop()
        # own session: a terminal Ctrl-C reaches only the launcher, which stops children in order
        self.proc = subprocess.Popen(self.cmd, stdout=self._log, stderr=subprocess.STDOUT, env=env,
                                     start_new_session=True)

    def poll(self) -> int | None:
        return None if self.proc is None else self.proc.poll()

    def stop(self, timeout: float = STOP_TIMEOUT) -> int | None:
        """SIGINT, wait ``timeout`` s, then SIGKILL; return the exit code."""
        code = None if self.proc is None else stop_process(self.proc, timeout)
        if self._log is not None:
            self._log.close()
            self._log = None
        return code

    def tail(self, n: int = 15) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""


def graph_environment() -> dict[str, str]:
    """Environment of the children: localhost discovery, a fresh domain unless the user set one."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if "ROS_DOMAIN_ID" not in env:
        env["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 100))
    return env


def _config(package: str, name: str) -> str:
    from ament_index_python.packages import get_package_share_directory

    return str(Path(get_package_share_directory(package), "config", name))


def build_children(args: argparse.Namespace, log_dir: Path) -> list[Child]:
    """Commands of the graph's processes for ``args``."""
    lockstep = args.mode == "lockstep"
    sim_params: dict[str, object] = {"mode": args.mode, "scenario": args.scenario,
                                     "min_subscribers": 3 + (args.record is not None)}
    for key, value in (("mu", args.mu), ("v0_kmh", args.v0), ("duration", args.duration)):
        if value is not None:
            sim_params[key] = float(value)
    common = {"use_sim_time": lockstep}
    tuner_params: dict[str, object] = {**common, "mode": args.weights, "trigger":
                                       "state" if lockstep else "timer", "seed": args.seed}
    if args.policy is not None:
        tuner_params["policy_path"] = str(args.policy.resolve())
    if args.ga is not None:
        tuner_params["ga_path"] = str(args.ga.resolve())
    ctrl_params = {**common, "wait_for_weights": lockstep}
    specs = [
        ("sim", "tv_sim", "tv_sim", "sim.yaml", sim_params),
        ("controller", "tv_controller", "tv_controller", "controller.yaml", ctrl_params),
        ("tuner", "tv_tuner", "tv_rl_tuner", "tuner.yaml", tuner_params),
    ]
    if args.record is not None:
        specs.append(("recorder", "tv_recorder", "tv_bag", "recorder.yaml",
                      {**common, "output": str(args.record.resolve())}))
    children = []
    for name, exe, package, config, params in specs:
        cmd = [exe, "--ros-args", "--params-file", _config(package, config), *param_args(params)]
        children.append(Child(name, cmd, log_dir / f"{name}.log"))
    return children


class Monitor:
    """In-process node that records, per control step, what the graph publishes.

    It subscribes to ``/tv/vehicle_state`` only once the controller's and the tuner's
    publishers have matched its other subscriptions: the sim starts on its subscriber count, so
    no C.G. force or command of the first steps can be missed.
    """

    def __init__(self) -> None:
        import rclpy
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from tv_common import topics
        from tv_msgs.msg import CgForces, ControlWeights, VehicleState, WheelTorques

        rclpy.init()
        self.node = rclpy.create_node("tv_launch_monitor")
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.states: dict[int, VehicleState] = {}
        self.forces: dict[int, CgForces] = {}
        self.torques: dict[int, WheelTorques] = {}
        self.weights: list[ControlWeights] = []
        self._lock = threading.Lock()
        sub = self.node.create_subscription
        wq = topics.qos_for(topics.W_DF)
        wq.depth = 100
        self._upstream = [
            sub(CgForces, topics.CG_FORCES, lambda m: self._put(self.forces, m), deep),
            sub(WheelTorques, topics.WHEEL_TORQUES, lambda m: self._put(self.torques, m), deep),
            sub(ControlWeights, topics.W_DF, self.weights.append, wq),
        ]

        def subscribe_state_when_matched() -> None:
            if all(s.get_publisher_count() > 0 for s in self._upstream):
                sub(VehicleState, topics.VEHICLE_STATE, lambda m: self._put(self.states, m), deep)
                self._gate.cancel()

        self._gate = self.node.create_timer(0.02, subscribe_state_when_matched)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _put(self, store: dict, msg: object) -> None:
        with self._lock:
            store[msg.step] = msg

    def _spin(self) -> None:
        from tv_common.ros_params import make_executor

        executor = make_executor()
        executor.add_node(self.node)
        while not self._stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    def last_step(self) -> int:
        with self._lock:
            return max(self.states, default=-1)

    def settle(self, timeout: float = 2.0) -> None:
        """Wait until the C.G. forces of every state arrived (or ``timeout`` s)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if self.states and set(self.states) <= set(self.forces):
                    return
            time.sleep(0.02)

    def close(self) -> None:
        import rclpy

        self._stop.set()
        self._thread.join(2.0)
        self.node.destroy_node()
        rclpy.try_shutdown()

    def arrays(self) -> dict[str, np.ndarray]:
        """Per-step arrays: every state received, and the forces of the control steps run.

        The last state is the final one (end of the scenario or |β| > 8°); the control steps are
        those before it, as in the in-process closed loop.
        """
        with self._lock:
            states = [self.states[k] for k in sorted(self.states)]
            final = states[-1].step if states else -1
            control = sorted(k for k in self.forces if k < final)
            forces = [self.forces[k] for k in control]
        names = ("vx", "vy", "yaw", "yaw_rate", "x", "y")
        return {
            "state_step": np.array([s.step for s in states], dtype=np.int64),
            "t": np.array([s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec for s in states]),
            "state": np.array([[getattr(s, f) for f in names] for s in states]).reshape(-1, 6),
            "wheel_torque": np.array([s.wheel_torque for s in states]).reshape(-1, 4),
            "beta": np.array([s.sideslip for s in states]),
            "terminated": np.array(bool(states) and states[-1].terminated),
            "step": np.array(control, dtype=np.int64),
            "desired": np.array([f.desired for f in forces]).reshape(-1, 3),
            "actual": np.array([f.actual for f in forces]).reshape(-1, 3),
            "error": np.array([f.error for f in forces]).reshape(-1, 3),
            "performance_index": np.array([f.performance_index for f in forces]),
            "w_df": np.array([f.w_df for f in forces]).reshape(-1, 4),
        }


def summarise(data: dict[str, np.ndarray], args: argparse.Namespace, wall: float) -> dict:
    """Metrics of SPEC.md §7 from the monitor's arrays, plus run facts."""
    from tv_controller.metrics import metrics_from_arrays
    from tv_controller.params import controller_array, load_controller_params
    from tv_sim.params import load_params

    c = controller_array(load_params("paper"), load_controller_params("paper"))
    t_end = float(data["t"][-1]) if data["t"].size else float("nan")
    m = metrics_from_arrays(data["error"], data["desired"][:, 2], data["performance_index"],
                            data["beta"], bool(data["terminated"]), t_end, c)
    lost = int(data["state_step"][-1] + 1 - data["state_step"].size) if data["t"].size else 0
    return {"mode": args.mode, "scenario": args.scenario, "weights": args.weights,
            "control_steps": int(data["step"].size), "lost_states": lost,
            "wall_s": round(wall, 3), **m.to_dict()}


UNITS = {"wall_s": "s", "max_abs_ex": "N", "rms_ex": "N", "rms_ey": "N", "rms_emz": "N m",
         "max_abs_beta_deg": "deg", "t_end": "s", "max_abs_ey": "N", "rms_yaw_rate_error": "rad/s"}


def print_summary(summary: dict) -> None:
    """Human-readable metrics table (SI; β in degrees)."""
    print("\nrun summary")
    for key, value in summary.items():
        text = f"{value:.4g}" if isinstance(value, float) else str(value)
        print(f"  {key:<20} {text} {UNITS.get(key, '')}".rstrip())


def check_inputs(args: argparse.Namespace) -> str | None:
    """What is wrong with the files the chosen weights need (before any process starts)."""
    if args.weights == "ga":
        if args.ga is None:
            return "--weights ga needs --ga RESULT.json (from 'tv ga')"
        from tv_rl_tuner.tuners import GAResultError, read_ga_result

        try:
            read_ga_result(args.ga)
        except GAResultError as exc:
            return str(exc)
    if args.weights == "policy":
        from tv_rl_tuner.node import SHIPPED_POLICY

        path = args.policy or SHIPPED_POLICY
        if not Path(path).is_file():
            return f"policy checkpoint not found: {path} (train one with 'tv train')"
    return None


def main(args: argparse.Namespace) -> int:
    """Run the graph; exit 0 when the scenario completed, 1 when a node failed, 2 on bad input."""
    problem = check_inputs(args)
    if problem:
        print(f"tv launch: {problem}", file=sys.stderr)
        return 2
    log_dir = args.log_dir or Path(tempfile.mkdtemp(prefix="tv-launch-"))
    log_dir.mkdir(parents=True, exist_ok=True)
    if args.record is not None:
        args.record.parent.mkdir(parents=True, exist_ok=True)
    env = graph_environment()
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
    children = build_children(args, log_dir)
    stop = threading.Event()
    reason: list[str] = []

    def on_signal(signum: int, _frame: object) -> None:
        reason.append(f"stopped by {signal.Signals(signum).name}")
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    monitor = Monitor()
    print(f"tv launch: {args.mode} {args.scenario}, weights {args.weights}, "
          f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, logs in {log_dir}", file=sys.stderr)
    t0 = time.monotonic()
    failed: list[str] = []
    try:
        for child in children:
            child.start(env)
        sim = children[0]
        while not stop.is_set():
            code = sim.poll()
            if code is not None:
                if code != 0:
                    failed.append(f"sim exited with code {code}")
                break
            for child in children[1:]:
                code = child.poll()
                if code is not None:
                    failed.append(f"{child.name} exited with code {code}")
            if failed:
                break
            if time.monotonic() - t0 > args.timeout:
                failed.append(f"timeout after {args.timeout:.0f} s")
                break
            stop.wait(0.05)
        if not failed and not reason:
            monitor.settle()
    finally:
        # stop order: the tuner and controller first, the recorder last so it sees everything
        for child in sorted(children, key=lambda c: c.name == "recorder"):
            code = child.stop()
            if code not in (0, None) and child.name != "sim" and not failed and not reason:
                failed.append(f"{child.name} exited with code {code} on shutdown")
        wall = time.monotonic() - t0
        exit_codes = {child.name: child.poll() for child in children}
        data = monitor.arrays()
        monitor.close()
    for message in failed:
        print(f"tv launch: {message}", file=sys.stderr)
        for child in children:
            if message.startswith(child.name):
                print(f"--- last lines of {child.log_path}:\n{child.tail()}", file=sys.stderr)
    if args.verbose:
        for child in children:
            print(f"--- {child.name} ({child.log_path})\n{child.tail(200)}", file=sys.stderr)
    if args.trace is not None:
        np.savez(args.trace, **data)
    if data["state_step"].size:
        summary = summarise(data, args, wall)
    else:
        print("tv launch: no state was received", file=sys.stderr)
        summary = {"mode": args.mode, "scenario": args.scenario, "weights": args.weights,
                   "control_steps": 0, "wall_s": round(wall, 3)}
        failed = failed or ([] if reason else ["no state was received"])
    summary["completed"] = not failed and not reason
    summary["exit_codes"] = exit_codes
    if reason:
        summary["stopped"] = reason[0]
    print_summary(summary)
    if args.summary_json is not None:
        args.summary_json.parent.mkdir(parents=True, exist_ok=True)
        args.summary_json.write_text(json.dumps(summary, indent=2) + "\n")
    return 1 if failed else 0
