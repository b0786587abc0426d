"""The pure parts of tv_foxglove: drop-oldest queue, channel table, log times, parameters, and the
forwarder's WebSocket server driven by a real client (no ROS graph)."""

from __future__ import annotations

import socket
import threading
import time

import pytest
from mcap_ros2._dynamic import generate_dynamic
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock

from tv_bag import schema as sch
from tv_foxglove.channels import (
    DIAGNOSTICS,
    DIAGNOSTICS_TYPE,
    channel_spec,
    channel_table,
    parse_topics,
    wanted,
)
from tv_foxglove.drop_queue import DropOldestQueue
from tv_foxglove.forwarder import (
    BridgeStartError,
    Forwarder,
    LogTime,
    foxglove_parameters,
    server_error_message,
)
from tv_msgs.msg import VehicleState

from .ws_client import FoxgloveClient

GRAPH = {"/tv/vehicle_state": "tv_msgs/msg/VehicleState", "/clock": "rosgraph_msgs/msg/Clock",
         "/tv/w_df_applied": "tv_msgs/msg/ControlWeights", DIAGNOSTICS: DIAGNOSTICS_TYPE}


# ---------------------------------------------------------------------- drop-oldest queue
def test_queue_drops_the_oldest_and_counts() -> None:
    q: DropOldestQueue[int] = DropOldestQueue(3)
    assert [q.put(i) for i in range(5)] == [False, False, False, True, True]
    assert (len(q), q.dropped, q.put_count, q.high_water) == (3, 2, 5, 3)
    assert q.get_batch(10, timeout=0) == [2, 3, 4]
    assert q.get_batch(10, timeout=0.01) == []


def test_queue_producer_never_waits_for_a_stalled_consumer() -> None:
    q: DropOldestQueue[int] = DropOldestQueue(100)
    t0 = time.perf_counter()
    for i in range(100_000):
        q.put(i)
    assert time.perf_counter() - t0 < 2.0
    assert len(q) == 100 and q.dropped == 99_900
    assert q.get_batch(1, timeout=0) == [99_900]


def test_queue_close_wakes_the_consumer_and_keeps_what_is_queued() -> None:
    q: DropOldestQueue[str] = DropOldestQueue(10)
    got: list[list[str]] = []
    t = threading.Thread(target=lambda: got.append(q.get_batch(5, timeout=None)))
    t.start()
    time.sleep(0.05)
    q.close()
    t.join(2.0)
    assert got == [[]]
    q2: DropOldestQueue[str] = DropOldestQueue(10)
    q2.put("a")
    q2.close()
    assert not q2.put("b")
    assert q2.get_batch(5, timeout=None) == ["a"]


def test_queue_capacity_must_be_positive() -> None:
    with pytest.raises(ValueError, match="at least 1"):
        DropOldestQueue(0)


# ---------------------------------------------------------------------- channel table
def test_channel_schema_is_the_recorders_text_with_dependencies() -> None:
    table = channel_table(GRAPH)
    assert [c.topic for c in table] == list(GRAPH)
    for spec in table:
        assert spec.schema == sch.message_definition(spec.type_name)
        assert (spec.schema_encoding, spec.message_encoding) == ("ros2msg", "cdr")
    state = table[0]
    assert state.type_name == "tv_msgs/msg/VehicleState"
    assert "MSG: std_msgs/Header" in state.schema and "MSG: builtin_interfaces/Time" in state.schema
    diag = channel_spec(DIAGNOSTICS, DIAGNOSTICS_TYPE)
    assert "MSG: diagnostic_msgs/DiagnosticStatus" in diag.schema
    assert "MSG: diagnostic_msgs/KeyValue" in diag.schema


def test_parse_topics() -> None:
    resolved, pending = parse_topics(
        ["/tv/vehicle_state", "/x:std_msgs/String", "/tv/new", "", "/tv/new"], GRAPH)
    assert resolved == {"/tv/vehicle_state": "tv_msgs/msg/VehicleState",
                        "/x": "std_msgs/msg/String"}
    assert pending == ["/tv/new"]
    with pytest.raises(ValueError, match="absolute"):
        parse_topics(["tv/vehicle_state"], GRAPH)
    with pytest.raises(ValueError):
        parse_topics(["/a:not/a/b/type"], GRAPH)
    assert wanted("/tv/odom", [], True) and not wanted("/tv/odom", [], False)
    assert wanted("/other", ["/other"], False) and not wanted("/other", [], True)


# ---------------------------------------------------------------------- log time
def _clock(t_ns: int) -> bytes:
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
    return bytes(serialize_message(msg))


def _state(step: int, t_ns: int = 0) -> bytes:
    msg = VehicleState(step=step, vx=27.0 + step, sideslip=0.001 * step)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
    msg.header.frame_id = "base_link"
    return bytes(serialize_message(msg))


def test_log_time_follows_clock_else_stamp_else_wall() -> None:
    lt = LogTime(use_clock=True)
    assert lt.of(_state(0, 0), 123) == 1  # before /clock: stamp 0 -> 1 ns
    assert lt.of(_state(1, 20_000_000), 123) == 20_000_000  # before /clock: the header stamp
    assert lt.on_clock(_clock(30_000_000)) == (30_000_000, False)
    assert lt.of(_state(9, 90_000_000), 123) == 30_000_000  # after: the last /clock
    assert lt.on_clock(_clock(10_000_000)) == (10_000_000, True) and lt.restarts == 1
    wall = LogTime(use_clock=False)
    assert wall.of(_state(1, 20_000_000), 555) == 555


# ---------------------------------------------------------------------- parameters
def test_foxglove_parameters_keep_types() -> None:
    params = foxglove_parameters({"port": 8765, "x": 1.0, "w": [1.0, 2.5], "topics": ["/a"],
                                  "on": True, "host": "127.0.0.1"})
    by_name = {p.name: p for p in params}
    assert [p.name for p in params] == sorted(by_name)
    assert by_name["port"].get_value() == 8765 and by_name["x"].get_value() == 1.0
    assert str(by_name["x"].type).endswith("Float64")
    assert str(by_name["w"].type).endswith("Float64Array")
    assert by_name["topics"].get_value() == ["/a"] and by_name["on"].get_value() is True
    assert [p.name for p in foxglove_parameters({"a": 1, "b": 2}, ["b", "zz"])] == ["b"]


def test_server_errors_are_one_clear_line() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(BridgeStartError, match=f"port {port} is already in use") as exc:
            Forwarder([], "127.0.0.1", port)
        assert "\n" not in str(exc.value)
    with pytest.raises(BridgeStartError, match="not an address of this machine"):
        Forwarder([], "10.255.255.1", 0)
    with pytest.raises(BridgeStartError, match="not a valid address"):
        Forwarder([], "no-such-host.invalid", 0)
    assert "permission denied" in server_error_message("h", 80, OSError("Permission denied"))


# ---------------------------------------------------------------------- the server end to end
def test_forwarder_serves_schemas_raw_cdr_time_and_parameters() -> None:
    fwd = Forwarder(channel_table(GRAPH), "127.0.0.1", 0, queue_size=100,
                    parameters={"port": 0, "queue_size": 100, "host": "127.0.0.1"})
    try:
        with FoxgloveClient(fwd.url) as client:
            assert client.wait_for(lambda g: len(g.channels) == len(GRAPH), 5.0)
            caps = client.got.server_info["capabilities"]
            assert "time" in caps and "parameters" in caps
            for topic, tname in GRAPH.items():
                ch = client.channel(topic)
                assert (ch["schemaName"], ch["schemaEncoding"], ch["encoding"]) == \
                    (tname, "ros2msg", "cdr")
                assert ch["schema"] == sch.message_definition(tname)
            client.subscribe("/tv/vehicle_state")
            client.get_parameters()
            assert client.wait_for(lambda g: g.parameters is not None, 5.0)
            assert {p["name"]: p["value"] for p in client.got.parameters}["queue_size"] == 100
            time.sleep(0.3)  # the subscription reaches the server
            decode = generate_dynamic("tv_msgs/msg/VehicleState",
                                      client.channel("/tv/vehicle_state")["schema"])
            sent = []
            for k in range(20):
                fwd.submit("/clock", _clock(k * 10_000_000))
                data = _state(k, k * 10_000_000)
                sent.append(data)
                fwd.submit("/tv/vehicle_state", data)
            assert client.wait_for(lambda g: len(client.payloads("/tv/vehicle_state")) == 20,
                                   5.0)
            got = client.payloads("/tv/vehicle_state")
            assert [d for _, d in got] == sent  # the bytes unchanged, in order
            assert [t for t, _ in got] == [max(k * 10_000_000, 1) for k in range(20)]
            msgs = [decode["tv_msgs/msg/VehicleState"](d) for _, d in got]
            assert [m.step for m in msgs] == list(range(20))
            assert msgs[5].vx == 32.0 and msgs[5].header.frame_id == "base_link"
            assert client.wait_for(lambda g: 190_000_000 in g.times, 2.0)
        stats = fwd.stats()
        assert stats["forwarded"] == 40 and stats["dropped_oldest"] == 0
    finally:
        fwd.close()


def test_unknown_topics_are_counted_and_late_channels_advertised() -> None:
    fwd = Forwarder([], "127.0.0.1", 0, use_clock=False)
    try:
        fwd.submit("/tv/nothing", b"\x00\x01\x00\x00")
        with FoxgloveClient(fwd.url) as client:
            fwd.add_channel(channel_spec("/tv/w_df_applied", "tv_msgs/msg/ControlWeights"))
            assert client.wait_for(lambda g: len(g.channels) == 1, 5.0)
            assert "time" not in client.got.server_info["capabilities"]
        deadline = time.monotonic() + 2.0
        while fwd.unknown == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert fwd.unknown == 1
    finally:
        fwd.close()
