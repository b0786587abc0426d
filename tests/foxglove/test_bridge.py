"""``tv launch --foxglove PORT`` in realtime mode, watched by a real Foxglove WebSocket client.

The client (``websockets``, subprotocol ``foxglove.sdk.v1``, :mod:`.ws_client`) sees every topic
of the graph advertised with its full ``ros2msg`` schema, subscribes to ``/tv/vehicle_state`` and
decodes at least 50 of the raw CDR messages with a decoder built from the advertised schema text
alone (``mcap_ros2``'s dynamic parser, not the generated ROS classes). The server time follows
``/clock``, the node's parameters are readable, and the bridge stops cleanly with the graph. A
port already in use ends the launch with the bridge's one-line error.
"""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from mcap_ros2._dynamic import generate_dynamic

from tv_bag import schema as sch
from tv_common import topics
from tv_foxglove.channels import DIAGNOSTICS, DIAGNOSTICS_TYPE

from .ws_client import FoxgloveClient

pytestmark = pytest.mark.graph

GRAPH = {**topics.TOPIC_TYPES, DIAGNOSTICS: DIAGNOSTICS_TYPE}
STATE = topics.VEHICLE_STATE


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _launch(tmp_path: Path, port: int, duration: float) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "tv_bringup.cli", "launch", "--mode", "realtime",
           "--duration", str(duration), "--foxglove", str(port),
           "--summary-json", str(tmp_path / "summary.json"), "--log-dir", str(tmp_path / "logs"),
           "--timeout", "60"]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def test_live_realtime_run_in_a_foxglove_client(tmp_path: Path) -> None:
    port = _free_port()
    proc = _launch(tmp_path, port, duration=4.0)
    try:
        with FoxgloveClient(f"ws://127.0.0.1:{port}", timeout=30.0) as client:
            assert client.wait_for(lambda g: len(g.channels) >= len(GRAPH), 10.0), \
                client.got.channels
            for topic, tname in GRAPH.items():
                ch = client.channel(topic)
                assert (ch["schemaName"], ch["schemaEncoding"], ch["encoding"]) == \
                    (tname, "ros2msg", "cdr"), topic
                assert ch["schema"] == sch.message_definition(tname), topic
            assert "time" in client.got.server_info["capabilities"]
            client.subscribe(STATE)
            client.get_parameters()
            assert client.wait_for(lambda g: len(client.payloads(STATE)) >= 50
                                   and len(g.times) >= 50, 30.0), \
                f"{len(client.payloads(STATE))} states, {len(client.got.times)} times received"
            assert client.got.parameters is not None
            params = {p["name"]: p["value"] for p in client.got.parameters}
            assert (params["port"], params["host"]) == (port, "127.0.0.1")
            decode = generate_dynamic(client.channel(STATE)["schemaName"],
                                      client.channel(STATE)["schema"])[GRAPH[STATE]]
            got = client.payloads(STATE)
            times = list(client.got.times)
    finally:
        out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, out
    msgs = [decode(data) for _, data in got]
    steps = [m.step for m in msgs]
    assert steps == sorted(steps) and len(set(steps)) == len(steps)
    for (log_ns, _), m in zip(got, msgs, strict=True):
        assert m.header.frame_id == "base_link"
        assert 20.0 < m.vx < 30.0 and math.isfinite(m.sideslip) and len(m.wheel_torque) == 4
        stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        assert abs(stamp - m.step * 10_000_000) < 1000  # sim time of step k
        # log time = the last /clock at reception: this step's, or a neighbour's
        assert abs(log_ns - max(stamp, 1)) <= 20_000_000, (m.step, log_ns, stamp)
    assert len(times) >= 50 and times == sorted(times)  # server time driven by /clock
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["completed"] and summary["exit_codes"]["foxglove"] == 0, summary


def test_port_in_use_fails_the_launch_with_one_clear_line(tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        proc = _launch(tmp_path, port, duration=2.0)
        out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1, out
    assert f"port {port} is already in use" in out, out


def test_standalone_bridge_discovers_topics_reports_diagnostics_and_stops_cleanly(
        tmp_path: Path) -> None:
    import rclpy
    from std_msgs.msg import String

    from tv_bringup.supervisor import stop_process

    port = _free_port()
    log = tmp_path / "bridge.log"
    proc = subprocess.Popen(["tv_foxglove", "--ros-args", "-p", f"port:={port}"],
                            stdout=log.open("w"), stderr=subprocess.STDOUT)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("tv_test_extra_publisher", context=context)
    pub = node.create_publisher(String, "/tv/extra", 10)
    try:
        with FoxgloveClient(f"ws://127.0.0.1:{port}", timeout=30.0) as client:
            assert client.wait_for(lambda g: len(g.channels) >= len(GRAPH), 10.0)
            client.subscribe(DIAGNOSTICS)
            # a /tv/* topic outside the contract appears: advertised with its schema
            ok = False
            for i in range(100):
                pub.publish(String(data=f"hello {i}"))
                if client.wait_for(lambda g: any(c["topic"] == "/tv/extra"
                                                 for c in g.channels.values()), 0.1):
                    ok = True
                    break
            assert ok, "/tv/extra was never advertised"
            extra = client.channel("/tv/extra")
            assert (extra["schemaName"], extra["schema"]) == \
                ("std_msgs/msg/String", sch.message_definition("std_msgs/msg/String"))
            client.subscribe("/tv/extra")
            decode_str = generate_dynamic("std_msgs/msg/String", extra["schema"])[
                "std_msgs/msg/String"]

            def got_extra(_g: object) -> bool:
                pub.publish(String(data="after subscribe"))
                return any(decode_str(p[1]).data == "after subscribe"
                           for p in client.payloads("/tv/extra"))

            # a "hello" still on its way when the client subscribed may come first: every
            # payload decodes with the advertised schema, and the new message arrives
            assert client.wait_for(got_extra, 10.0)
            assert all(decode_str(p[1]).data.startswith(("hello ", "after subscribe"))
                       for p in client.payloads("/tv/extra"))
            # the bridge's own counters on /diagnostics, decoded from the advertised schema
            decode = generate_dynamic(DIAGNOSTICS_TYPE, client.channel(DIAGNOSTICS)["schema"])[
                DIAGNOSTICS_TYPE]

            def bridge_status(_g: object) -> dict[str, str] | None:
                for _, data in client.payloads(DIAGNOSTICS):
                    for status in decode(data).status:
                        if status.name == "tv_foxglove":
                            return {kv.key: kv.value for kv in status.values}
                return None

            assert client.wait_for(lambda g: bridge_status(g) is not None, 10.0)
            values = bridge_status(None)
            assert values["url"] == f"ws://127.0.0.1:{port}"
            assert {"received", "forwarded", "dropped_oldest", "queue"} <= set(values)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        code = stop_process(proc, 10.0)
    assert code == 0, log.read_text()
    assert "forwarded" in log.read_text()
