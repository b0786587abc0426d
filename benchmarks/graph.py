"""``tv bench graph``: start-up, memory and timing of the ROS 2 node graph, printed as JSON.

- **start-up and memory**: ``tv launch`` (lockstep, paper scenario, shipped policy) run
  ``--launch-runs`` times each as a user runs it: separate processes, ``--composed``, ``--rt``
  and ``--cpu-latency 0``: seconds from the start of the ``tv launch`` process to the receipt of
  step 0, the rate it reports, and each node's peak RSS (its run summary);
- **lockstep**: one 15 s run each (processes, composed, processes with ``--rt``, processes with
  the CPU wake-up latency held at 0 µs): speed-up over real time, CPU per step;
- **realtime** at 100 Hz for ``--realtime-s`` seconds, on the normal scheduler, with ``--rt``
  (SCHED_FIFO, mlockall; `tv_bringup.rt`) and on the normal scheduler with the CPU wake-up latency
  held at 0 µs (``tv launch --cpu-latency 0``, `tv_common.realtime.CpuLatency`): latency from the
  sim's ``/tv/vehicle_state`` publish to its receipt of the answering ``/tv/wheel_torques`` (p50,
  p99, max), missed deadlines and which process made each one late (`tv_bringup.deadlines`, from
  the sim's and the controller's per-step logs), the longest run of consecutive misses, the
  tuner's period jitter, each node's CPU share and peak RSS, and a bare Python 100 Hz timer run
  *at the same time* in a process of its own with the same scheduling (the floor of that very run;
  ratios against it).

``--foxglove`` runs realtime and lockstep once more with the ``tv_foxglove`` bridge and a
WebSocket client subscribed to every topic it serves (the bridge's cost to the control loop).
This machine is shared: compare figures within one run, not across runs.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from tv_bringup.commands.bench import report

TICKS = os.sysconf("SC_CLK_TCK")


#: controller preset of every graph run here: the paper's, on which docs/bench/graph.json and the
#: figures of issue 16 were measured (the commands default to the recommended ``envelope``)
PRESET = "paper"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--realtime-s", type=float, default=60.0,
                        help="simulated (= wall) seconds of the realtime run (default: 60)")
    parser.add_argument("--lockstep-s", type=float, default=15.0,
                        help="simulated seconds of the lockstep run (default: 15)")
    parser.add_argument("--foxglove", action="store_true",
                        help="also run both modes with the tv_foxglove bridge and a client "
                             "subscribed to every topic, and compare")
    parser.add_argument("--sideslip-shield", action="store_true",
                        help="also run both modes with the controller's sideslip shield enabled "
                             "(two model periods at each agent period's first step), and compare")
    parser.add_argument("--launch-runs", type=int, default=3,
                        help="tv launch runs per layout for start-up, rate and RSS (default: 3)")
    parser.add_argument("--rt-priority", type=int, default=80,
                        help="SCHED_FIFO priority of the --rt realtime run (default: 80)")
    parser.add_argument("--rt-cpus", type=_cpus, default=None, metavar="LIST",
                        help="CPUs of the --rt realtime run (default: any)")
    parser.add_argument("--json", type=Path, default=None, help="also write the JSON here")


def _cpus(text: str) -> tuple[int, ...]:
    from tv_common.realtime import parse_cpus

    return parse_cpus(text)


def _cpu_seconds(pid: int) -> float | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / TICKS  # utime + stime


def _start(exe: str, log: Path, params: dict[str, object],
           options: list[str] | tuple[str, ...] = ()) -> subprocess.Popen:
    from tv_bringup.supervisor import param_args

    return subprocess.Popen([exe, *options, "--ros-args", *param_args(params)],
                            stdout=log.open("w"), stderr=subprocess.STDOUT)


class FoxgloveWatcher:
    """A Foxglove WebSocket client in a thread (``websockets``, subprotocol ``foxglove.sdk.v1``)
    that subscribes to every channel the server advertises and counts the messages."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.messages = 0
        self.channels = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        from websockets.exceptions import ConnectionClosed
        from websockets.sync.client import connect

        while not self._stop.is_set():
            try:
                with connect(self.url, subprotocols=["foxglove.sdk.v1"], open_timeout=2.0,
                             max_size=None) as ws:
                    self._serve(ws)
                return
            except (OSError, TimeoutError, ConnectionClosed):
                time.sleep(0.2)

    def _serve(self, ws: object) -> None:
        from websockets.exceptions import ConnectionClosed

        while not self._stop.is_set():
            try:
                frame = ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            except ConnectionClosed:
                return
            if isinstance(frame, bytes):
                self.messages += frame[0] == 0x01  # message data
                continue
            msg = json.loads(frame)
            if msg.get("op") == "advertise":
                subs = [{"id": self.channels + i + 1, "channelId": ch["id"]}
                        for i, ch in enumerate(msg["channels"])]
                self.channels += len(subs)
                ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(3.0)


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _bridge_counts(log: Path) -> dict:
    """'forwarded N of M messages, dropped D' from the bridge's last log line."""
    import re

    m = re.search(r"forwarded (\d+) of (\d+) messages, dropped (\d+)", log.read_text())
    return {} if m is None else {"forwarded": int(m[1]), "received": int(m[2]),
                                 "dropped_oldest": int(m[3])}


def _rt_args(exe: str, rt: object | None) -> list[str]:
    """The ``--rt`` options ``tv launch --rt`` gives ``exe`` (`tv_bringup.rt`), or none."""
    if rt is None:
        return []
    from dataclasses import replace

    from tv_bringup.rt import PRIORITY_OFFSET
    from tv_common.realtime import to_arguments

    if exe not in PRIORITY_OFFSET:
        return []
    return to_arguments(replace(rt, priority=max(1, rt.priority + PRIORITY_OFFSET[exe])))


def _start_timer(seconds: float, out: Path, rt: object | None) -> subprocess.Popen:
    """The bare 100 Hz timer (`timer_baseline`) in its own process, at the same time as a run
    and with the same scheduling as its sim (``rt``): the floor of that very run."""
    from tv_common.realtime import to_arguments

    return subprocess.Popen([sys.executable, __file__, "--timer", str(seconds), "--out",
                             str(out), *to_arguments(rt)])


def run_graph(mode: str, duration: float, workdir: Path, foxglove: bool = False,
              composed: bool = False, rt: object | None = None, shield: bool = False) -> dict:
    """One sim + controller + tuner run (``composed``: one process; ``rt``: `RtConfig` as
    ``tv launch --rt``; with ``foxglove``: plus the bridge and a client; ``shield``: the
    controller's sideslip shield enabled); the sim's timing
    statistics plus CPU, peak RSS, jitter and, in realtime, the bare timer of the same run and
    which process made each missed deadline late (`tv_bringup.deadlines`)."""
    import rclpy
    import yaml
    from rclpy.executors import SingleThreadedExecutor

    from tv_bringup.deadlines import attribute
    from tv_common import topics
    from tv_common.proc_stats import PeakRss
    from tv_msgs.msg import ControlWeights

    lockstep = mode == "lockstep"
    tag = mode + ("-composed" if composed else "") + ("-rt" if rt is not None else "") + \
        ("-foxglove" if foxglove else "") + ("-shield" if shield else "")
    stats_path = workdir / f"{tag}-stats.json"
    ctrl_stats = workdir / f"{tag}-controller-stats.json"
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("tv_bench_graph", context=context)
    arrivals: list[float] = []
    qos = topics.qos_for(topics.W_DF)
    qos.depth = 100
    node.create_subscription(ControlWeights, topics.W_DF,
                             lambda _m: arrivals.append(time.monotonic()), qos)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    stop = threading.Event()

    def spin_until_stopped() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    spin = threading.Thread(target=spin_until_stopped, daemon=True)
    spin.start()
    common = {"use_sim_time": lockstep}
    ctrl_params = {**common, "preset": PRESET, "wait_for_weights": lockstep, "wait_for_sim": True,
                   "stats_path": "" if lockstep else str(ctrl_stats),
                   "sideslip_shield": "enabled" if shield else "disabled"}
    tuner_params = {**common, "preset": PRESET, "trigger": "state" if lockstep else "timer",
                    "mode": "policy"}
    sim_params = {"mode": mode, "duration": duration, "min_subscribers": 2 + foxglove,
                  "stats_path": str(stats_path)}
    procs: dict[str, subprocess.Popen] = {}
    if not composed:
        procs["controller"] = _start("tv_controller", workdir / f"{tag}-controller.log",
                                     ctrl_params, _rt_args("tv_controller", rt))
        procs["tuner"] = _start("tv_tuner", workdir / f"{tag}-tuner.log", tuner_params,
                                _rt_args("tv_tuner", rt))
    watcher = None
    if foxglove:  # the bridge subscribes to the state too: the sim waits for it
        port = _free_port()
        procs["foxglove"] = _start("tv_foxglove", workdir / f"{tag}-foxglove.log",
                                   {**common, "port": port})
        watcher = FoxgloveWatcher(f"ws://127.0.0.1:{port}")
    if composed:  # as tv launch --composed: one parameter file, a section per node
        sections = {"tv_sim": sim_params, "tv_controller": ctrl_params, "tv_tuner": tuner_params}
        params = workdir / f"{tag}-parameters.yaml"
        params.write_text(yaml.safe_dump({k: {"ros__parameters": v} for k, v in
                                          sections.items()}))
        procs["sim"] = subprocess.Popen(
            [sys.executable, "-m", "tv_bringup.composed",
             *_rt_args("tv_bringup.composed", rt), "--ros-args", "--params-file", str(params)],
            stdout=(workdir / f"{tag}-sim.log").open("w"), stderr=subprocess.STDOUT)
    else:
        procs["sim"] = _start("tv_sim", workdir / f"{tag}-sim.log", sim_params,
                              _rt_args("tv_sim", rt))
    memory = PeakRss(lambda: {n: p.pid for n, p in procs.items() if p.returncode is None})
    timer_path = workdir / f"{tag}-timer.json"
    timer = None if lockstep else _start_timer(duration, timer_path, rt)
    cpu0 = {name: _cpu_seconds(p.pid) or 0.0 for name, p in procs.items()}
    cpu_last = dict(cpu0)
    t0 = time.monotonic()
    while procs["sim"].poll() is None:
        for name, p in procs.items():
            value = _cpu_seconds(p.pid)
            if value is not None:
                cpu_last[name] = value
        time.sleep(0.2)
        if time.monotonic() - t0 > duration * 3 + 120:
            break
    wall = time.monotonic() - t0
    from tv_bringup.supervisor import stop_process

    peak_rss = memory.stop()
    for p in procs.values():
        stop_process(p, 10.0)
    if watcher is not None:
        watcher.close()
    stop.set()
    spin.join(2.0)
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    stats = json.loads(stats_path.read_text())
    step_log = stats.pop("step_log", None)
    stats.pop("step0_monotonic", None)
    stats["layout"] = "composed" if composed else "processes"
    stats["rt"] = None if rt is None else {"priority": rt.priority, "mlockall": rt.lock_memory,
                                           "cpus": rt.cpus}
    stats["cpu_percent"] = {n: round(100 * (cpu_last[n] - cpu0[n]) / wall, 1) for n in procs}
    stats["peak_rss_mb"] = peak_rss
    if stats.get("steps"):
        stats["run_cpu_us_per_step_sim_process"] = round(1e6 * stats["run_cpu_s"]
                                                         / stats["steps"], 1)
    if watcher is not None:
        stats["foxglove"] = {"client_channels": watcher.channels,
                             "client_messages": watcher.messages,
                             **_bridge_counts(workdir / f"{tag}-foxglove.log")}
    if not lockstep and len(arrivals) > 2:
        periods = np.diff(arrivals)
        stats["tuner_period_s_median"] = float(np.median(periods))
        stats["tuner_jitter_ms_std"] = float(np.std(periods) * 1e3)
        stats["tuner_jitter_ms_max_abs"] = float(np.max(np.abs(periods - 0.5)) * 1e3)
        stats["missed_deadline_share"] = stats["missed_deadlines"] / max(stats["steps"], 1)
    if step_log is not None:
        controller = json.loads(ctrl_stats.read_text()) if ctrl_stats.is_file() else None
        stats["missed_by"] = attribute(step_log, controller, 0.01)
        stats["missed_steps"] = stats["missed_steps"][:50]
    if timer is not None:
        timer.wait(duration + 60)
        bare = json.loads(timer_path.read_text()) if timer_path.is_file() else {}
        stats["bare_timer_same_run"] = bare
        if bare:
            stats["ratio_to_bare_timer"] = {
                "latency_p99_over_timer_late_p99": round(
                    stats["latency_ms_p99"] / max(bare["late_ms_p99"], 1e-3), 2),
                "missed_share_over_timer_late_10ms_share": round(
                    stats["missed_deadline_share"] / max(bare["share_later_than_10ms"], 1e-9),
                    2) if bare["share_later_than_10ms"] > 0 else None}
    return stats


def launch_runs(n: int, flags: list[str], label: str, workdir: Path) -> dict:
    """``tv launch`` (lockstep, the paper scenario, the shipped policy) with ``flags`` ``n``
    times as a user runs it: start-up from the ``tv launch`` process's start to step 0, the
    rate it reports and each node's peak RSS (its summary JSON); medians over the runs."""
    runs = []
    for i in range(n):
        out = workdir / f"launch-{label}-{i}.json"
        cmd = ["tv", "launch", "--controller-params", PRESET, "--weights", "policy",
               "--summary-json", str(out), "--log-dir",
               str(workdir / f"launch-logs-{label}-{i}"), *flags]
        t0 = time.monotonic()
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        wall = time.monotonic() - t0
        if res.returncode != 0 or not out.is_file():
            runs.append({"error": res.stderr.strip().splitlines()[-1:]})
            continue
        summary = json.loads(out.read_text())
        runs.append({"startup_s": summary.get("startup_s"),
                     "x_real_time": summary.get("x_real_time"),
                     "wall_s": round(wall, 2), "peak_rss_mb": summary.get("peak_rss_mb")})
    good = [r for r in runs if "startup_s" in r]

    def median(key: str) -> float | None:
        values = [r[key] for r in good if r.get(key) is not None]
        return round(float(np.median(values)), 3) if values else None

    rss: dict[str, float] = {}
    for r in good:
        for name, mb in (r["peak_rss_mb"] or {}).items():
            rss[name] = max(rss.get(name, 0.0), mb)
    return {"flags": " ".join(flags), "runs": runs,
            "startup_s_median": median("startup_s"),
            "x_real_time_median": median("x_real_time"), "peak_rss_mb_max": rss}


def timer_baseline(seconds: float, period: float = 0.01) -> dict:
    """How late a bare Python loop wakes on a ``period`` grid on this machine (no ROS at all):
    the floor under the graph's missed deadlines and tail latency (a VM's scheduling jitter)."""
    late = []
    t_next = time.monotonic() + period
    for _ in range(round(seconds / period)):
        while (remaining := t_next - time.monotonic()) > 0:
            time.sleep(remaining)
        late.append(time.monotonic() - t_next)
        t_next += period
    ms = np.array(late) * 1e3
    return {"ticks": int(ms.size), "late_ms_p50": float(np.median(ms)),
            "late_ms_p99": float(np.percentile(ms, 99)), "late_ms_max": float(ms.max()),
            "share_later_than_5ms": float(np.mean(ms > 5.0)),
            "share_later_than_10ms": float(np.mean(ms > 10.0))}


def with_cpu_latency(mode: str, seconds: float, workdir: Path) -> dict:
    """The run of ``mode`` (separate processes, normal scheduler) with the CPU wake-up latency
    held at 0 µs (as ``tv launch --cpu-latency 0``: idle CPUs poll; in realtime its bare timer
    runs under the same limit); ``{"skipped": why}`` where /dev/cpu_dma_latency cannot be held."""
    from tv_common.realtime import CpuLatency

    try:
        with CpuLatency(0):
            return run_graph(mode, seconds, workdir)
    except OSError as exc:
        return {"skipped": str(exc)}


def main(args: argparse.Namespace) -> int:
    from tv_common.realtime import RtConfig

    workdir = Path(tempfile.mkdtemp(prefix="tv-bench-graph-"))
    from tv_bringup.supervisor import graph_environment

    os.environ.update(graph_environment())  # LOCALHOST, a fresh domain unless one is set
    env_note = {"ROS_DOMAIN_ID": os.environ["ROS_DOMAIN_ID"], "cpus": os.cpu_count(),
                "loadavg_at_start": list(os.getloadavg()),
                "note": "a 2-core machine shared with other engineers' tests: realtime figures "
                        "are noisy; compare within one run (ratios to the bare timer)"}
    print(f"tv bench graph: tv launch x{args.launch_runs} (processes, --composed, --rt, "
          f"--cpu-latency 0), lockstep "
          f"{args.lockstep_s} s, realtime {args.realtime_s} s without and with --rt (logs in "
          f"{workdir})", file=sys.stderr)
    rt = RtConfig(priority=args.rt_priority, cpus=args.rt_cpus)
    rt_flags = ["--rt", "--rt-priority", str(rt.priority)] + (
        ["--rt-cpus", ",".join(map(str, rt.cpus))] if rt.cpus else [])
    launch = {"processes": launch_runs(args.launch_runs, [], "processes", workdir),
              "composed": launch_runs(args.launch_runs, ["--composed"], "composed", workdir),
              "processes_rt": launch_runs(args.launch_runs, rt_flags, "processes_rt", workdir),
              "processes_cpu_latency_0": launch_runs(args.launch_runs, ["--cpu-latency", "0"],
                                                     "processes_cpu_latency_0", workdir)}
    lockstep = run_graph("lockstep", args.lockstep_s, workdir)
    lockstep_composed = run_graph("lockstep", args.lockstep_s, workdir, composed=True)
    lockstep_rt = run_graph("lockstep", args.lockstep_s, workdir, rt=rt)
    lockstep_latency = with_cpu_latency("lockstep", args.lockstep_s, workdir)
    realtime = run_graph("realtime", args.realtime_s, workdir)
    realtime_rt = run_graph("realtime", args.realtime_s, workdir, rt=rt)
    realtime_latency = with_cpu_latency("realtime", args.realtime_s, workdir)
    tuner_rss = launch["processes"]["peak_rss_mb_max"].get("tuner")
    result = {
        "startup": {key: {k: v for k, v in run.items() if k != "runs"} | {
            "startup_s": [r.get("startup_s") for r in run["runs"]]} for key, run in
            launch.items()},
        "launch": launch,
        "lockstep": lockstep,
        "lockstep_composed": lockstep_composed,
        "lockstep_rt": lockstep_rt,
        "lockstep_cpu_latency_0": lockstep_latency,
        "realtime": realtime,
        "realtime_rt": realtime_rt,
        "realtime_cpu_latency_0": realtime_latency,
        "rt_effect": {  # [without, with] --rt, each against its own bare timer
            key: [run.get(key) for run in (realtime, realtime_rt)] for key in (
                "missed_deadline_share", "latency_ms_p50", "latency_ms_p99", "latency_ms_max",
                "ratio_to_bare_timer")} | {
            "missed_by_process": [run.get("missed_by", {}).get("by_process")
                                  for run in (realtime, realtime_rt)],
            "longest_missed_run": [run.get("missed_by", {}).get("longest_run")
                                   for run in (realtime, realtime_rt)],
            "bare_timer_late_ms_p99": [run.get("bare_timer_same_run", {}).get("late_ms_p99")
                                       for run in (realtime, realtime_rt)]},
        "targets": {"startup_s": 2.0, "lockstep_x_real_time": 10.0, "tuner_rss_mb": 150.0,
                    "missed_deadline_share": 0.001, "latency_ms_p99": 2.0},
        "met": {
            "startup_processes": (launch["processes"]["startup_s_median"] or 99) <= 2.0,
            "startup_composed": (launch["composed"]["startup_s_median"] or 99) <= 2.0,
            "startup_processes_rt": (launch["processes_rt"]["startup_s_median"] or 99) <= 2.0,
            "lockstep_processes": (lockstep["x_real_time"] or 0.0) >= 10.0,
            "lockstep_composed": (lockstep_composed["x_real_time"] or 0.0) >= 10.0,
            "lockstep_rt": (lockstep_rt["x_real_time"] or 0.0) >= 10.0,
            "lockstep_cpu_latency_0": (lockstep_latency.get("x_real_time") or 0.0) >= 10.0,
            "lockstep_tv_launch": (launch["processes"]["x_real_time_median"] or 0.0) >= 10.0,
            "lockstep_tv_launch_composed":
                (launch["composed"]["x_real_time_median"] or 0.0) >= 10.0,
            "lockstep_tv_launch_rt":
                (launch["processes_rt"]["x_real_time_median"] or 0.0) >= 10.0,
            "lockstep_tv_launch_cpu_latency_0":
                (launch["processes_cpu_latency_0"]["x_real_time_median"] or 0.0) >= 10.0,
            "tuner_rss": tuner_rss is not None and tuner_rss <= 150.0,
            "missed_deadlines": realtime.get("missed_deadline_share", 1.0) <= 0.001,
            "missed_deadlines_rt": realtime_rt.get("missed_deadline_share", 1.0) <= 0.001,
            "latency_p99": realtime["latency_ms_p99"] <= 2.0,
            "latency_p99_rt": realtime_rt["latency_ms_p99"] <= 2.0,
            "latency_p99_cpu_latency_0": realtime_latency.get("latency_ms_p99", 99.0) <= 2.0,
            "missed_deadlines_cpu_latency_0":
                realtime_latency.get("missed_deadline_share", 1.0) <= 0.001,
        },
        "environment": env_note,
    }
    if args.foxglove:
        rt_fx = run_graph("realtime", args.realtime_s, workdir, foxglove=True)
        ls_fx = run_graph("lockstep", args.lockstep_s, workdir, foxglove=True)
        result["realtime_foxglove"] = rt_fx
        result["lockstep_foxglove"] = ls_fx
        result["foxglove_effect"] = {  # [without, with] the bridge and its client
            key: [run.get(key) for run in runs] for key, runs in (
                ("missed_deadlines", (realtime, rt_fx)), ("latency_ms_p50", (realtime, rt_fx)),
                ("latency_ms_p99", (realtime, rt_fx)), ("x_real_time", (lockstep, ls_fx)))}
    if args.sideslip_shield:
        rt_sh = run_graph("realtime", args.realtime_s, workdir, shield=True)
        ls_sh = run_graph("lockstep", args.lockstep_s, workdir, shield=True)
        result["realtime_shield"] = rt_sh
        result["lockstep_shield"] = ls_sh
        result["shield_effect"] = {  # [without, with] the sideslip shield
            key: [run.get(key) for run in runs] for key, runs in (
                ("missed_deadline_share", (realtime, rt_sh)),
                ("latency_ms_p50", (realtime, rt_sh)), ("latency_ms_p99", (realtime, rt_sh)),
                ("latency_ms_max", (realtime, rt_sh)), ("x_real_time", (lockstep, ls_sh)))}
    report(result, args.json)
    return 0


def _timer_process(argv: list[str]) -> None:
    """``python benchmarks/graph.py --timer S --out FILE [--rt ...]``: `timer_baseline` in a
    process of its own (see `_start_timer`)."""
    from tv_common import realtime

    parser = argparse.ArgumentParser()
    parser.add_argument("--timer", type=float, required=True)
    parser.add_argument("--out", type=Path, required=True)
    realtime.add_arguments(parser)
    opts = parser.parse_args(argv)
    config = realtime.from_options(opts)
    if config is not None:
        realtime.apply(config)
    opts.out.write_text(json.dumps(timer_baseline(opts.timer)))


if __name__ == "__main__":
    _timer_process(sys.argv[1:])
