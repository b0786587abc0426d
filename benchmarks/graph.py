"""``tv bench graph``: timing of the ROS 2 node graph, printed as JSON.

A bare Python 100 Hz sleep loop first measures how late this machine wakes a timer (the floor
under any realtime figure). Then realtime mode at 100 Hz for ``--realtime-s`` seconds: latency
from the sim's ``/tv/vehicle_state`` publish to its receipt of the answering
``/tv/wheel_torques`` (p50, p99, max), missed control deadlines, the tuner's period jitter (as
seen by a subscriber of ``/tv/w_df``) and the CPU share of each node. Lockstep mode: wall time
of one 15 s run and its speed-up over real time. ``--foxglove`` runs both once more with the
``tv_foxglove`` bridge and a WebSocket client subscribed to every topic it serves (the bridge's
cost to the control loop: missed deadlines, latency, lockstep speed, CPU).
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

TICKS = os.sysconf("SC_CLK_TCK")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--realtime-s", type=float, default=60.0,
                        help="simulated (= wall) seconds of the realtime run (default: 60)")
    parser.add_argument("--lockstep-s", type=float, default=15.0,
                        help="simulated seconds of the lockstep run (default: 15)")
    parser.add_argument("--foxglove", action="store_true",
                        help="also run both modes with the tv_foxglove bridge and a client "
                             "subscribed to every topic, and compare")
    parser.add_argument("--json", type=Path, default=None, help="also write the JSON here")


def _cpu_seconds(pid: int) -> float | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / TICKS  # utime + stime


def _start(exe: str, log: Path, params: dict[str, object]) -> subprocess.Popen:
    from tv_bringup.supervisor import param_args

    return subprocess.Popen([exe, "--ros-args", *param_args(params)], stdout=log.open("w"),
                            stderr=subprocess.STDOUT)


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


def run_graph(mode: str, duration: float, workdir: Path, foxglove: bool = False) -> dict:
    """One sim + controller + tuner run (with ``foxglove``: plus the bridge and a client); the
    sim's timing statistics plus CPU and jitter."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from tv_common import topics
    from tv_msgs.msg import ControlWeights

    lockstep = mode == "lockstep"
    tag = f"{mode}-foxglove" if foxglove else mode
    stats_path = workdir / f"{tag}-stats.json"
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
    procs = {
        "controller": _start("tv_controller", workdir / f"{tag}-controller.log",
                             {**common, "wait_for_weights": lockstep}),
        "tuner": _start("tv_tuner", workdir / f"{tag}-tuner.log",
                        {**common, "trigger": "state" if lockstep else "timer"}),
    }
    watcher = None
    if foxglove:  # the bridge subscribes to the state too: the sim waits for it
        port = _free_port()
        procs["foxglove"] = _start("tv_foxglove", workdir / f"{tag}-foxglove.log",
                                   {**common, "port": port})
        watcher = FoxgloveWatcher(f"ws://127.0.0.1:{port}")
    procs["sim"] = _start("tv_sim", workdir / f"{tag}-sim.log",
                          {"mode": mode, "duration": duration, "min_subscribers": 2 + foxglove,
                           "stats_path": str(stats_path)})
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

    for p in procs.values():
        stop_process(p, 10.0)
    if watcher is not None:
        watcher.close()
    stop.set()
    spin.join(2.0)
    node.destroy_node()
    rclpy.try_shutdown(context=context)
    stats = json.loads(stats_path.read_text())
    stats["cpu_percent"] = {n: round(100 * (cpu_last[n] - cpu0[n]) / wall, 1) for n in procs}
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
    return stats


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
            "share_later_than_5ms": float(np.mean(ms > 5.0))}


def main(args: argparse.Namespace) -> int:
    workdir = Path(tempfile.mkdtemp(prefix="tv-bench-graph-"))
    from tv_bringup.supervisor import graph_environment

    os.environ.update(graph_environment())  # LOCALHOST, a fresh domain unless one is set
    env_note = {"ROS_DOMAIN_ID": os.environ["ROS_DOMAIN_ID"], "cpus": os.cpu_count()}
    print(f"tv bench graph: realtime {args.realtime_s} s, then lockstep {args.lockstep_s} s "
          f"(logs in {workdir})", file=sys.stderr)
    baseline = timer_baseline(min(args.realtime_s, 20.0))
    realtime = run_graph("realtime", args.realtime_s, workdir)
    lockstep = run_graph("lockstep", args.lockstep_s, workdir)
    result = {
        "python_100hz_timer_baseline": baseline,
        "realtime": realtime,
        "lockstep": lockstep,
        "targets": {"latency_ms_p50": 1.0, "latency_ms_p99": 3.0, "missed_deadline_share": 0.001,
                    "lockstep_x_real_time": 5.0},
        "met": {
            "latency_p50": realtime["latency_ms_p50"] <= 1.0,
            "latency_p99": realtime["latency_ms_p99"] <= 3.0,
            "missed_deadlines": realtime.get("missed_deadline_share", 1.0) <= 0.001,
            "lockstep_speed": (lockstep["x_real_time"] or 0.0) >= 5.0,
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
    text = json.dumps(result, indent=2)
    print(text)
    if args.json is not None:
        args.json.write_text(text + "\n")
    return 0
