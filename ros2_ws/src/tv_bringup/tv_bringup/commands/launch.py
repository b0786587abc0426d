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
import contextlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from tv_bringup.arguments import (
    INPUTS,
    add_controller_params,
    controller_params,
    input_file,
    nonempty,
    output_dir,
    output_file,
    positive_float,
)
from tv_bringup.errors import CliError
from tv_bringup.monitor import Monitor
from tv_bringup.node_params import parameter_type
from tv_bringup.supervisor import (
    Child,
    StopSignals,
    build_children,
    domain_guard_file,
    graph_environment,
    launch_guard,
    launch_policy,
    launch_shield,
    shutdown_failures,
    stop_all,
    watch,
)
from tv_common import realtime
from tv_common.proc_stats import PeakRss, start_monotonic

MODES = ("lockstep", "realtime")
WEIGHTS = ("manual", "ga", "policy", "random")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``tv launch``."""
    parser.add_argument("--mode", choices=MODES, default="lockstep",
                        help="lockstep: deterministic, as fast as the nodes go; realtime: 100 Hz "
                             "wall-clock timer (default: %(default)s)")
    parser.add_argument("--scenario", type=nonempty, default="paper",
                        help="manoeuvre/scenario name: paper, ood, step_steer, sine_with_dwell, "
                             "constant (default: %(default)s)")
    parser.add_argument("--manoeuvre-arg", action="append", default=[], metavar="KEY=VALUE",
                        help="a parameter of the manoeuvre (repeatable), e.g. --scenario "
                        "sine_with_dwell --manoeuvre-arg amplitude_deg=180")
    add_controller_params(parser, "of the controller and the tuner")
    # ranges: the sim node's parameter declarations (0 there means the scenario's value)
    parser.add_argument("--mu", type=parameter_type("tv_sim", "mu", exclusive_low=True),
                        default=None, help="road friction (default: the scenario's, 0.4 for paper)")
    parser.add_argument("--v0", type=parameter_type("tv_sim", "v0_kmh", exclusive_low=True),
                        default=None, metavar="KMH",
                        help="initial speed in km/h (default: the scenario's, 100 for paper)")
    parser.add_argument("--duration", type=parameter_type("tv_sim", "duration",
                                                          exclusive_low=True),
                        default=None, metavar="S",
                        help="simulated seconds (default: the scenario's, 15 for paper)")
    parser.add_argument("--inputs", choices=INPUTS, default="vehicle_state",
                        help="what the controller and the tuner read: vehicle_state (the sim's "
                             "tyre forces) or standard (nav_msgs/Odometry /tv/odom + "
                             "sensor_msgs/Imu /tv/imu + /tv/driver_input, what a vehicle stack "
                             "publishes; docs/design.md) (default: %(default)s)")
    parser.add_argument("--weights", choices=WEIGHTS, default="manual",
                        help="where W_df comes from (default: %(default)s)")
    parser.add_argument("--policy", type=input_file, default=None,
                        help="DDPG checkpoint for --weights policy (default: the shipped policy)")
    parser.add_argument("--domain-guard", action=argparse.BooleanOptionalAction, default=None,
                        help="with --weights policy: the manual W_df in agent periods whose "
                        "observation leaves the box the policy meets on its training "
                        "distribution (tuner), and for the rest of a period from a control step "
                        "outside the box of its steps (controller); the boxes from the "
                        "policy's POLICY.guard.json ('tv guard'); beyond the paper, "
                        "docs/results.md (default: on for --weights policy when the policy has "
                        "a guard file for the inputs in use beside it, as the shipped ones do; "
                        "--no-domain-guard runs the policy alone)")
    parser.add_argument("--sideslip-shield", action=argparse.BooleanOptionalAction,
                        default=None,
                        help="the controller's sideslip shield: a period whose one-period model "
                        "prediction has a larger peak |β| with the tuner's W_df than with the "
                        "manual one runs on the manual W_df (beyond the paper, "
                        "docs/results.md; default: on for --weights policy with the envelope "
                        "preset, else off)")
    parser.add_argument("--ga", type=input_file, default=None,
                        help="tv ga result JSON for --weights ga")
    parser.add_argument("--seed", type=parameter_type("tv_tuner", "seed"), default=0,
                        help="seed for --weights random")
    parser.add_argument("--record", type=output_file, default=None, metavar="RUN.mcap",
                        help="record every /tv topic and /clock to an MCAP file")
    parser.add_argument("--foxglove", type=parameter_type("tv_foxglove", "port"), nargs="?",
                        const=8765, default=None,
                        metavar="PORT", help="also start the Foxglove bridge (tv_foxglove): watch "
                        "live at ws://HOST:PORT (default port 8765), layout docs/foxglove/tv.json")
    parser.add_argument("--foxglove-host", type=nonempty, default="127.0.0.1", metavar="HOST",
                        help="address the bridge listens on (default: %(default)s; 0.0.0.0: "
                             "every interface)")
    parser.add_argument("--summary-json", type=output_file, default=None, metavar="PATH",
                        help="write the run's metrics as JSON (and the run's plot as run.png "
                             "beside it)")
    parser.add_argument("--trace", type=output_file, default=None, metavar="PATH.npz",
                        help="write the per-step data the monitor received (for analysis/tests)")
    parser.add_argument("--log-dir", type=output_dir, default=None,
                        help="where each node's output goes (default: a temporary folder)")
    parser.add_argument("--timeout", type=positive_float, default=600.0, metavar="S",
                        help="wall-clock limit of the whole run (default: %(default)s)")
    parser.add_argument("--composed", action="store_true",
                        help="run the sim, controller and tuner nodes in one process on one "
                             "executor (no cross-process hops per step; the recorder, bridge "
                             "and monitor stay separate processes)")
    realtime.add_arguments(parser)
    parser.add_argument("--cpu-latency", type=int, default=None, metavar="US",
                        help="hold the machine's CPU wake-up latency limit at US µs for the run "
                             "(/dev/cpu_dma_latency, root; 0: idle CPUs poll instead of halting, "
                             "the fastest wake-ups at full CPU use; docs/design.md)")
    parser.add_argument("--verbose", action="store_true",
                        help="echo the nodes' output (and on an error the Python traceback)")


def check_inputs(args: argparse.Namespace) -> str | None:
    """What is wrong with the controller preset and the files the chosen weights need (before
    any process starts; the scenario is checked by `check_graph`, as the sim node will build
    it)."""
    try:
        controller_params(args.controller_params)
    except CliError as exc:
        return str(exc)
    if args.weights == "ga":
        if args.ga is None:
            return "--weights ga needs --ga RESULT.json (from 'tv ga')"
        from tv_rl_tuner.tuners import GAResultError, read_ga_result

        try:
            read_ga_result(args.ga)
        except GAResultError as exc:
            return str(exc)
    if getattr(args, "domain_guard", None) and args.weights != "policy":
        return "--domain-guard applies to --weights policy"
    if args.weights == "policy":
        path = launch_policy(args)
        if not path.is_file():
            return f"policy checkpoint not found: {path} (train one with 'tv train')"
        if launch_guard(args):
            return _check_guard_file(args, path)
    return None


def unguarded_note(args: argparse.Namespace) -> str | None:
    """The line ``tv launch`` prints when ``--weights policy`` runs the policy alone by default
    (no guard file for the inputs beside it, no ``--domain-guard``/``--no-domain-guard``)."""
    if args.weights != "policy" or getattr(args, "domain_guard", None) is not None \
            or launch_guard(args):
        return None
    from tv_rl_tuner.domain_guard import guard_path

    path = launch_policy(args)
    inputs = getattr(args, "inputs", "vehicle_state")
    return (f"tv launch: the policy runs alone: no {guard_path(path, inputs)} beside it "
            f"('tv guard {path} --controller-params {args.controller_params}"
            f"{' --inputs standard' if inputs == 'standard' else ''}' makes one; "
            "--no-domain-guard: the same run without this line)")


def _check_guard_file(args: argparse.Namespace, policy: Path) -> str | None:
    """Why ``--domain-guard`` cannot run ``policy`` (no or a bad guard file), or None: the file
    the nodes will be given (`supervisor.domain_guard_file`)."""
    from tv_rl_tuner.domain_guard import GuardBoxes

    path = domain_guard_file(args)
    make = f"tv guard {policy} --controller-params {args.controller_params}"
    alone = "" if getattr(args, "domain_guard", None) else " (or --no-domain-guard: the " \
        "policy alone)"
    if not path.is_file():
        return f"--domain-guard: no {path} beside the policy: make it with '{make}'"
    try:
        boxes = GuardBoxes.load(path)
    except ValueError as exc:
        return f"--domain-guard: {exc}{alone}"
    if not boxes.made_for(args.controller_params):
        return (f"--domain-guard: {path} was made for controller preset "
                f"{boxes.controller_params!r}, not {args.controller_params!r}: remake it with "
                f"'{make}'{alone}")
    if getattr(args, "inputs", "vehicle_state") != boxes.inputs:
        print(f"tv launch: --domain-guard on {args.inputs} inputs with {path}, calibrated on "
              f"{boxes.inputs} ('{make} --inputs {args.inputs}' makes the matching one; "
              "docs/design.md, 'The domain guard on standard inputs')", file=sys.stderr)
    return None


def check_graph(args: argparse.Namespace) -> dict:
    """Check what the nodes will be started with before any of them is: the scenario (with its
    manoeuvre), the vehicles and the controller preset, as `tv_bringup.comparison.prepare`
    builds them for the in-process baselines (returned), and a policy checkpoint as the tuner
    will load it: readable, of the tuner's sizes and scalings, trained for the preset's W_df
    bounds. `CliError` otherwise."""
    from tv_bringup.comparison import prepare

    try:
        setup = prepare(build_children(args, Path(tempfile.gettempdir())))
    except (ValueError, OSError) as exc:
        raise CliError(str(exc)) from exc
    if args.weights == "policy":  # as the tuner node will load it (numpy, no torch)
        from tv_rl_tuner.rl.numpy_actor import PolicyFileError
        from tv_rl_tuner.tuners import DeployedPolicyTuner

        cp = setup["controller"]
        path = launch_policy(args)
        try:
            DeployedPolicyTuner.from_checkpoint(path, (cp.w_df_min, cp.w_df_max))
        except PolicyFileError as exc:
            raise CliError(f"--policy: {exc}") from exc
    return setup


def compare(summary: dict, data: dict[str, np.ndarray], setup: dict,
            children: list[Child], args: argparse.Namespace) -> dict:
    """Print the run next to the in-process baselines (`tv_bringup.comparison`); with
    ``--summary-json`` also write the run's plot ``run.png`` beside it. The summary entries."""
    from tv_bag.evaluate import controller_array_of
    from tv_bringup import comparison

    baselines = comparison.run_baselines(setup)
    doc = comparison.comparison(summary, baselines, setup)
    print(comparison.format_comparison(summary, doc))
    out = {"comparison": doc}
    if args.summary_json is not None:
        controller = next(child for child in children if child.name == "controller")
        sc = setup["scenario"]
        png = comparison.plot_run(
            data, controller_array_of(controller.parameters), baselines,
            args.summary_json.parent / "run.png",
            f"tv launch: {args.mode} {args.scenario}, μ {sc.mu:g}, {sc.v0_kmh:g} km/h, "
            f"preset {setup['names']['preset']}, weights {args.weights}")
        print(f"plot: {png}")
        out["plot"] = str(png)
    return out


def summarise(data: dict[str, np.ndarray], args: argparse.Namespace, wall: float,
              children: list[Child]) -> dict:
    """Metrics of SPEC.md §7 from the monitor's arrays, plus run facts. The metrics are
    `tv_bag.evaluate.summary_from_arrays` with the controller array of the vehicle and preset
    the controller node was started with (as ``tv bag eval`` takes them from a recording)."""
    from tv_bag.evaluate import controller_array_of, summary_from_arrays

    controller = next(child for child in children if child.name == "controller")
    m = summary_from_arrays({**data, "desired_gz": data["desired"][:, 2]},
                            controller_array_of(controller.parameters))
    out = {"mode": args.mode, "scenario": args.scenario, "weights": args.weights,
           "inputs": getattr(args, "inputs", "vehicle_state"),
           "control_steps": m.pop("control_steps"), "lost_states": m.pop("lost_states"),
           "wall_s": round(wall, 3), **m}
    if launch_guard(args) or launch_shield(args):
        # how much of the run the guard and/or the shield gave to manual
        manual = np.asarray(controller.parameters.get("manual_w_df", [100.0] * 4), dtype=float)
        out["manual_w_df_steps"] = int(np.all(data["w_df"] == manual, axis=1).sum())
    return out


UNITS = {"wall_s": "s", "startup_s": "s", "peak_rss_mb": "MB",
         "max_abs_ex": "N", "rms_ex": "N", "rms_ey": "N", "rms_emz": "N m",
         "max_abs_beta_deg": "deg", "t_end": "s", "max_abs_ey": "N", "rms_yaw_rate_error": "rad/s"}


def print_summary(summary: dict) -> None:
    """Human-readable metrics table (SI; β in degrees)."""
    print("\nrun summary")
    for key, value in summary.items():
        text = f"{value:.4g}" if isinstance(value, float) else str(value)
        print(f"  {key:<20} {text} {UNITS.get(key, '')}".rstrip())


def main(args: argparse.Namespace) -> int:
    """Run the graph; exit 0 when the scenario completed, 1 when a node failed, 2 on bad input."""
    launched_at = start_monotonic() or time.monotonic()  # this process's start: `tv launch`
    problem = check_inputs(args)
    if problem:
        print(f"tv launch: {problem}", file=sys.stderr)
        return 2
    setup = check_graph(args)  # CliError (exit 2, one line) before any process starts
    note = unguarded_note(args)
    if note:
        print(note, file=sys.stderr)
    latency = contextlib.ExitStack()
    if args.cpu_latency is not None:
        try:
            latency.enter_context(realtime.CpuLatency(args.cpu_latency))
        except (OSError, ValueError) as exc:
            raise CliError(f"--cpu-latency: {exc}") from None
    with latency:
        return _run(args, setup, launched_at)


def _run(args: argparse.Namespace, setup: dict, launched_at: float) -> int:
    """`main` once the inputs are checked (and the CPU latency limit, if asked for, held)."""
    log_dir = args.log_dir or Path(tempfile.mkdtemp(prefix="tv-launch-"))
    log_dir.mkdir(parents=True, exist_ok=True)
    if args.record is not None:
        args.record.parent.mkdir(parents=True, exist_ok=True)
    env = graph_environment()
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                                           "FASTRTPS_DEFAULT_PROFILES_FILE")})
    children = build_children(args, log_dir)
    if args.composed:  # sim, controller and tuner in one process (tv_bringup.composed)
        from tv_bringup.composed import compose

        children = compose(children, log_dir)
    if args.rt:  # SCHED_FIFO + mlockall for the control loop's processes (tv_bringup.rt)
        from tv_bringup.rt import with_realtime

        with_realtime(children, realtime.from_options(args))
    signals = StopSignals()
    # with --rt the monitor runs below the nodes but above the normal processes (tv_bringup.rt)
    monitor = Monitor(max(1, args.rt_priority - 30) if args.rt else None)
    print(f"tv launch: {args.mode} {args.scenario}, weights {args.weights}, "
          f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, logs in {log_dir}", file=sys.stderr)
    if args.foxglove is not None:
        print(f"tv launch: Foxglove WebSocket on ws://{args.foxglove_host}:{args.foxglove}",
              file=sys.stderr)
    memory = PeakRss(lambda: {"launcher": os.getpid(), **{
        c.name: c.proc.pid for c in children if c.proc is not None and c.proc.returncode is None}})
    failed, wall, exit_codes, data = run_graph(children, env, monitor, signals, args.timeout)
    peak_rss = memory.stop()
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
    summary.update(timing_summary(monitor.timing(), launched_at))
    summary["peak_rss_mb"] = peak_rss
    if signals.reason:
        summary["stopped"] = signals.reason
    print_summary(summary)
    if summary["completed"]:  # a stopped or failed run is not comparable with whole runs
        summary.update(compare(summary, data, setup, children, args))
    if args.summary_json is not None:
        args.summary_json.parent.mkdir(parents=True, exist_ok=True)
        args.summary_json.write_text(json.dumps(summary, indent=2) + "\n")
    return 1 if failed else 0


def timing_summary(timing: dict[str, float], launched_at: float) -> dict[str, float]:
    """Start-up (from the start of the ``tv launch`` process to the receipt of the first state,
    step 0) and the graph's rate (simulated over wall seconds between the first and the last
    state), as the monitor saw them."""
    out = {}
    if "first_state_at" in timing:
        out["startup_s"] = round(timing["first_state_at"] - launched_at, 3)
    if "x_real_time" in timing:
        out["x_real_time"] = round(timing["x_real_time"], 2)
    return out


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
