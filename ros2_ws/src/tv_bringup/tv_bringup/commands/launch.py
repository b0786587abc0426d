"""``tv launch``: start the node graph as separate OS processes, run one scenario, print metrics.

It starts ``tv_sim``, ``tv_controller``, ``tv_tuner`` (and ``tv_recorder`` with ``--record``)
with their YAML parameter files plus command-line overrides (`tv_bringup.supervisor`), watches
them with an in-process monitor node that collects the run's per-step data
(`tv_bringup.monitor`), and stops every child cleanly at the end of the scenario, on
SIGINT/SIGTERM, or when any child dies. The metrics are those of a recording
(`tv_bag.evaluate.summary_from_arrays`), computed with the vehicle and controller parameter sets
the controller node was started with.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from tv_bringup.monitor import Monitor
from tv_bringup.supervisor import (
    Child,
    StopSignals,
    build_children,
    graph_environment,
    shutdown_failures,
    stop_all,
    watch,
)

MODES = ("lockstep", "realtime")
WEIGHTS = ("manual", "ga", "policy", "random")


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
    parser.add_argument("--foxglove", type=_port, nargs="?", const=8765, default=None,
                        metavar="PORT", help="also start the Foxglove bridge (tv_foxglove): watch "
                        "live at ws://HOST:PORT (default port 8765), layout docs/foxglove/tv.json")
    parser.add_argument("--foxglove-host", default="127.0.0.1", metavar="HOST",
                        help="address the bridge listens on (default: %(default)s; 0.0.0.0: "
                             "every interface)")
    parser.add_argument("--summary-json", type=Path, default=None, metavar="PATH",
                        help="write the run's metrics as JSON")
    parser.add_argument("--trace", type=Path, default=None, metavar="PATH.npz",
                        help="write the per-step data the monitor received (for analysis/tests)")
    parser.add_argument("--log-dir", type=Path, default=None,
                        help="where each node's output goes (default: a temporary folder)")
    parser.add_argument("--timeout", type=float, default=600.0, metavar="S",
                        help="wall-clock limit of the whole run (default: %(default)s)")
    parser.add_argument("--verbose", action="store_true", help="echo the nodes' output")


def _port(text: str) -> int:
    """A TCP port number for ``--foxglove``."""
    port = int(text)
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"port {port} is not in 0..65535")
    return port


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
        from tv_rl_tuner.shipped import SHIPPED_POLICY

        path = args.policy or SHIPPED_POLICY
        if not Path(path).is_file():
            return f"policy checkpoint not found: {path} (train one with 'tv train')"
    return None


def summarise(data: dict[str, np.ndarray], args: argparse.Namespace, wall: float,
              children: list[Child]) -> dict:
    """Metrics of SPEC.md §7 from the monitor's arrays, plus run facts. The metrics are
    `tv_bag.evaluate.summary_from_arrays` with the controller array of the vehicle and preset
    the controller node was started with (as ``tv bag eval`` takes them from a recording)."""
    from tv_bag.evaluate import controller_array_of, summary_from_arrays

    controller = next(child for child in children if child.name == "controller")
    m = summary_from_arrays({**data, "desired_gz": data["desired"][:, 2]},
                            controller_array_of(controller.parameters))
    return {"mode": args.mode, "scenario": args.scenario, "weights": args.weights,
            "control_steps": m.pop("control_steps"), "lost_states": m.pop("lost_states"),
            "wall_s": round(wall, 3), **m}


UNITS = {"wall_s": "s", "max_abs_ex": "N", "rms_ex": "N", "rms_ey": "N", "rms_emz": "N m",
         "max_abs_beta_deg": "deg", "t_end": "s", "max_abs_ey": "N", "rms_yaw_rate_error": "rad/s"}


def print_summary(summary: dict) -> None:
    """Human-readable metrics table (SI; β in degrees)."""
    print("\nrun summary")
    for key, value in summary.items():
        text = f"{value:.4g}" if isinstance(value, float) else str(value)
        print(f"  {key:<20} {text} {UNITS.get(key, '')}".rstrip())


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
    signals = StopSignals()
    monitor = Monitor()
    print(f"tv launch: {args.mode} {args.scenario}, weights {args.weights}, "
          f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, logs in {log_dir}", file=sys.stderr)
    if args.foxglove is not None:
        print(f"tv launch: Foxglove WebSocket on ws://{args.foxglove_host}:{args.foxglove}",
              file=sys.stderr)
    failed, wall, exit_codes, data = run_graph(children, env, monitor, signals, args.timeout)
    report_failures(failed, children, args.verbose)
    if args.trace is not None:
        np.savez(args.trace, **data)
    if data["state_step"].size:
        summary = summarise(data, args, wall, children)
    else:
        print("tv launch: no state was received", file=sys.stderr)
        summary = {"mode": args.mode, "scenario": args.scenario, "weights": args.weights,
                   "control_steps": 0, "wall_s": round(wall, 3)}
        failed = failed or ([] if signals.reason else ["no state was received"])
    summary["completed"] = not failed and not signals.reason
    summary["exit_codes"] = exit_codes
    if signals.reason:
        summary["stopped"] = signals.reason
    print_summary(summary)
    if args.summary_json is not None:
        args.summary_json.parent.mkdir(parents=True, exist_ok=True)
        args.summary_json.write_text(json.dumps(summary, indent=2) + "\n")
    return 1 if failed else 0


def run_graph(children: list[Child], env: dict[str, str], monitor: Monitor,
              signals: StopSignals, timeout: float
              ) -> tuple[list[str], float, dict[str, int | None], dict[str, np.ndarray]]:
    """Start the children, watch them until the scenario ends (then let the monitor settle),
    stop them all and close the monitor. Returns the failures, the wall time, the exit codes and
    the monitor's arrays."""
    t0 = time.monotonic()
    failed: list[str] = []
    try:
        for child in children:
            child.start(env)
        failed += watch(children, signals.event, timeout, t0)
        if not failed and not signals.reason:
            monitor.settle()
    finally:
        codes = stop_all(children)
        if not failed and not signals.reason:
            failed += shutdown_failures(codes)
        wall = time.monotonic() - t0
        exit_codes = {child.name: child.poll() for child in children}
        data = monitor.arrays()
        monitor.close()
    return failed, wall, exit_codes, data


def report_failures(failed: list[str], children: list[Child], verbose: bool) -> None:
    """Each failure on stderr with the last lines of the failed node's log (all logs with
    ``verbose``)."""
    for message in failed:
        print(f"tv launch: {message}", file=sys.stderr)
        for child in children:
            if message.startswith(child.name):
                print(f"--- last lines of {child.log_path}:\n{child.tail()}", file=sys.stderr)
    if verbose:
        for child in children:
            print(f"--- {child.name} ({child.log_path})\n{child.tail(200)}", file=sys.stderr)
