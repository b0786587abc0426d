"""``tv bench record``: how fast the recorder records, and how big a recording gets.

1. Synthetic load: a publisher process sends ``tv_msgs/CgForces`` on ``/tv/cg_forces`` (the
   contract's reliable QoS) in phases of rising rate, each message numbered in its ``step``
   field; one ``tv_recorder`` records it. Afterwards the recording is read back and, per phase,
   the messages missing from it are counted. The sustained rate is the highest phase rate the
   recorder took without loss (messages/s, and MB/s of CDR payload and of file), the phase after
   it is where loss begins.
2. The default graph: ``tv launch --record`` of the default scenario (lockstep, 15 s): file size
   per simulated second, messages per topic, and loss (every state/input/clock/torque/force of
   every step must be in the file; the recorder's ``summary`` metadata must equal the launcher's
   live summary).

Run as ``tv bench record`` (``tv_bringup.commands.bench``).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tv_bringup.commands.bench import report
from tv_bringup.supervisor import stop_process

DEFAULT_RATES = (1000, 2000, 5000, 10000, 15000, 20000, 30000, 40000)
TARGET_RATE = 10000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``tv bench record``."""
    parser.add_argument("--json", type=Path, default=None, metavar="PATH",
                        help="write the results as JSON")
    parser.add_argument("--rates", type=lambda s: [int(x) for x in s.split(",")],
                        default=list(DEFAULT_RATES), metavar="R1,R2,…",
                        help="synthetic phase rates [msg/s] (default: %(default)s)")
    parser.add_argument("--phase", type=float, default=2.0, metavar="S",
                        help="seconds per phase (default: %(default)s)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="simulated seconds of the graph run (default: the scenario's)")
    parser.add_argument("--no-graph", action="store_true", help="skip the tv launch part")
    parser.add_argument("--no-synthetic", action="store_true", help="skip the synthetic part")
    parser.add_argument("--keep", type=Path, default=None, metavar="DIR",
                        help="keep the recordings and logs here (default: a temporary folder)")


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if "ROS_DOMAIN_ID" not in env:
        env["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 100))
    return env


# ---------------------------------------------------------------------------- publisher process
def publisher(rates: list[int], phase: float, out: Path, wait_subscribers: int = 1) -> int:
    """Publish the phases (run in a child process); write per-phase facts to ``out``."""
    import rclpy
    from rclpy.serialization import serialize_message

    from tv_common import topics
    from tv_msgs.msg import CgForces

    rclpy.init()
    node = rclpy.create_node("tv_bench_publisher")
    pub = node.create_publisher(CgForces, topics.CG_FORCES, topics.qos_for(topics.CG_FORCES))
    deadline = time.monotonic() + 30.0
    while pub.get_subscription_count() < wait_subscribers and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)
    marker = 0x1122334455667788
    msg = CgForces(step=marker, desired=[1.0, 2.0, 3.0], actual=[4.0, 5.0, 6.0],
                   error=[-3.0, -3.0, -3.0], performance_index=7.0, w_df=[100.0] * 4)
    msg.header.frame_id = "base_link"
    template = bytearray(serialize_message(msg))
    at = template.find(struct.pack("<Q", marker))
    seq = 0
    phases = []
    for rate in rates:
        first = seq
        t0 = time.monotonic()
        end = t0 + phase
        while True:
            now = time.monotonic()
            if now >= end:
                break
            due = first + int((now - t0) * rate)
            while seq < due:
                struct.pack_into("<Q", template, at, seq)
                struct.pack_into("<iI", template, 4, seq // 1000, (seq % 1000) * 1_000_000)
                pub.publish(bytes(template))
                seq += 1
            time.sleep(0.0005)
        wall = time.monotonic() - t0
        phases.append({"rate": rate, "first": first, "last": seq - 1, "sent": seq - first,
                       "achieved_rate": (seq - first) / wall})
        time.sleep(0.5)  # let the recorder drain between phases
    out.write_text(json.dumps({"message_bytes": len(template), "phases": phases}))
    time.sleep(1.0)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def synthetic(workdir: Path, rates: list[int], phase: float, env: dict[str, str]) -> dict:
    """Part 1 (see the module docstring)."""
    from tv_bag import reader
    from tv_common import topics

    bag = workdir / "synthetic.mcap"
    facts = workdir / "publisher.json"
    rec = subprocess.Popen(
        ["tv_recorder", "--ros-args", "-p", f"output:={bag}", "-p",
         f"topics:=['{topics.CG_FORCES}']", "-p", "discover:=false", "-p",
         "parameter_nodes:=['tv_bench_publisher']", "-p", "parameter_timeout:=5.0"],
        stdout=open(workdir / "recorder.log", "w"), stderr=subprocess.STDOUT, env=env)  # noqa: SIM115
    t0 = time.monotonic()
    pub = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--publisher",
                          str(facts), "--phase", str(phase), "--rates",
                          ",".join(map(str, rates))], env=env, capture_output=True, text=True,
                         timeout=60 + len(rates) * (phase + 1))
    stop_process(rec, 20.0)
    wall = time.monotonic() - t0
    if pub.returncode != 0:
        raise RuntimeError(f"publisher failed: {pub.stderr[-2000:]}")
    info = json.loads(facts.read_text())
    import numpy as np

    steps = []
    for m in reader.iter_raw(bag, [topics.CG_FORCES]):
        steps.append(struct.unpack_from("<Q", m.data, _step_offset(m.data))[0])
    got = np.unique(np.array(steps, dtype=np.int64))
    size = bag.stat().st_size
    total = sum(p["sent"] for p in info["phases"])
    bytes_per_msg_file = size / max(1, len(steps))
    out_phases = []
    for p in info["phases"]:
        n = int(np.count_nonzero((got >= p["first"]) & (got <= p["last"])))
        out_phases.append({**p, "recorded": n, "lost": p["sent"] - n,
                           "loss_fraction": (p["sent"] - n) / max(1, p["sent"])})
    lossless = [p for p in out_phases if p["lost"] == 0]
    best = max(lossless, key=lambda p: p["achieved_rate"]) if lossless else None
    lossy = [p for p in out_phases if p["lost"] > 0]
    mb = 1e-6 * info["message_bytes"]
    return {
        "message_bytes": info["message_bytes"], "file_bytes": size, "sent": total,
        "recorded": int(got.size), "wall_s": round(wall, 2), "phases": out_phases,
        "max_lossless_msgs_per_s": best["achieved_rate"] if best else 0.0,
        "max_lossless_cdr_mb_per_s": best["achieved_rate"] * mb if best else 0.0,
        "max_lossless_file_mb_per_s": best["achieved_rate"] * bytes_per_msg_file * 1e-6
        if best else 0.0,
        "loss_begins_at_msgs_per_s": min(p["rate"] for p in lossy) if lossy else None,
        "publisher_limited": bool(best and best is out_phases[-1]
                                  and best["achieved_rate"] < 0.95 * best["rate"]),
        "target_msgs_per_s": TARGET_RATE,
        # a lossless phase at the target rate counts when its publisher kept that pace (±1 %)
        "target_met": bool(best and best["rate"] >= TARGET_RATE
                           and best["achieved_rate"] >= 0.99 * best["rate"]),
    }


def _step_offset(data: bytes) -> int:
    """Byte offset of ``step`` in a CgForces CDR message (after the header's frame_id)."""
    (slen,) = struct.unpack_from("<I", data, 12)
    off = 16 + slen
    off += (-(off - 4)) % 8  # uint64 aligned to 8 relative to the encapsulation
    return off


# ---------------------------------------------------------------------------- graph
def graph(workdir: Path, duration: float | None, env: dict[str, str]) -> dict:
    """Part 2 (see the module docstring)."""
    from tv_bag import reader
    from tv_bag.evaluate import SUMMARY_KEYS
    from tv_bag.info import bag_info
    from tv_common import topics

    bag, summary = workdir / "graph.mcap", workdir / "graph_summary.json"
    cmd = [sys.executable, "-m", "tv_bringup.cli", "launch", "--record", str(bag),
           "--summary-json", str(summary), "--log-dir", str(workdir / "graph_logs")]
    if duration is not None:
        cmd += ["--duration", str(duration)]
    t0 = time.monotonic()
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=900)
    wall = time.monotonic() - t0
    if res.returncode != 0:
        raise RuntimeError(f"tv launch failed: {res.stderr[-2000:]}")
    live = json.loads(summary.read_text())
    info = bag_info(bag)
    counts = {t["topic"]: t["count"] for t in info["topics"]}
    run = reader.read_run(bag, full=True)
    final = run.final_step
    expect = final + 1  # every step 0 … final, the controller answers the final state too
    per_step = (topics.VEHICLE_STATE, topics.DRIVER_INPUT, topics.CLOCK, topics.WHEEL_TORQUES,
                topics.CG_FORCES)
    lost = {t: expect - counts.get(t, 0) for t in per_step}
    rec_summary = info["summary"]
    sim_s = float(live.get("t_end", duration or 0.0))
    return {
        "sim_seconds": sim_s, "wall_s": round(wall, 2), "file_bytes": info["size_bytes"],
        "bytes_per_sim_second": info["size_bytes"] / sim_s if sim_s else None,
        "messages": info["messages"], "messages_per_sim_second": info["messages"] / sim_s
        if sim_s else None, "chunks": info["chunks"], "counts": counts, "lost": lost,
        "zero_loss": all(v == 0 for v in lost.values()),
        "recorded_summary_equals_live": all(rec_summary.get(k) == live.get(k)
                                            for k in SUMMARY_KEYS),
    }


def main(args: argparse.Namespace) -> int:
    """Run the benchmark; print (and write) JSON; exit 1 when a target is missed."""
    env = _env()
    work = args.keep or Path(tempfile.mkdtemp(prefix="tv-bench-record-"))
    work.mkdir(parents=True, exist_ok=True)
    result: dict = {"ros_domain_id": env["ROS_DOMAIN_ID"], "workdir": str(work)}
    if not args.no_synthetic:
        result["synthetic"] = synthetic(work, args.rates, args.phase, env)
    if not args.no_graph:
        result["graph"] = graph(work, args.duration, env)
    report(result, args.json)
    ok = result.get("synthetic", {}).get("target_met", True) and \
        result.get("graph", {}).get("zero_loss", True)
    return 0 if ok else 1


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--publisher":
        p = argparse.ArgumentParser()
        p.add_argument("--publisher", type=Path)
        p.add_argument("--phase", type=float, default=2.0)
        p.add_argument("--rates", default=",".join(map(str, DEFAULT_RATES)))
        a = p.parse_args()
        raise SystemExit(publisher([int(x) for x in a.rates.split(",")], a.phase, a.publisher))
    parser = argparse.ArgumentParser(prog="tv bench record")
    add_arguments(parser)
    raise SystemExit(main(parser.parse_args()))
