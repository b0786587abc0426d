"""Pure parts of tv_bag (no ROS graph): schemas, writer, QoS text, recovery."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
from mcap.reader import make_reader

from tv_bag import schema as sch
from tv_bag.recover import recover
from tv_bag.writer import BagWriter, cdr_stamp_ns, parse_qos_yaml, qos_profile_yaml

SEP = "\n" + "=" * 80 + "\n"


def test_definition_has_each_dependency_once_depth_first() -> None:
    text = sch.message_definition("tv_msgs/msg/VehicleState")
    parts = text.split(SEP)
    assert parts[0] == sch.msg_file("tv_msgs/msg/VehicleState").read_text()
    assert [p.splitlines()[0] for p in parts[1:]] == ["MSG: std_msgs/Header",
                                                       "MSG: builtin_interfaces/Time"]
    assert parts[1].partition("\n")[2] == sch.msg_file("std_msgs/Header").read_text()
    assert parts[2].partition("\n")[2] == sch.msg_file("builtin_interfaces/Time").read_text()
    root, deps = sch.split_definition(text)
    assert root == parts[0] and set(deps) == {"std_msgs/Header", "builtin_interfaces/Time"}
    clock = sch.message_definition("rosgraph_msgs/msg/Clock")
    assert clock.count("MSG: ") == 1 and "MSG: builtin_interfaces/Time\n" in clock


def test_dependencies_parser() -> None:
    text = "# c\nstd_msgs/Header header\nuint8 A=1\nPoint[] pts  # same package\n" \
           "string<=5 s\nbuiltin_interfaces/msg/Time[3] t\nHeader h2\n"
    assert sch.dependencies(text, "geometry_msgs") == [
        "std_msgs/Header", "geometry_msgs/Point", "builtin_interfaces/Time"]


def test_type_hash_from_installed_description() -> None:
    h = sch.type_hash("tv_msgs/msg/CgForces")
    assert h.startswith("RIHS01_") and len(h) == 7 + 64
    assert sch.type_hash("tv_msgs/msg/DriverInput") != h


def test_qos_yaml_round_trip() -> None:
    from tv_common import topics

    text = qos_profile_yaml([topics.qos_for(topics.VEHICLE_STATE), topics.qos_for(topics.W_DF)])
    entries = parse_qos_yaml(text)
    assert len(entries) == 2
    assert entries[0]["reliability"] == "reliable" and entries[0]["history"] == "keep_last"
    assert entries[0]["deadline"] == {"sec": 0, "nsec": 30_000_000}
    assert entries[1]["durability"] == "transient_local"
    assert entries[1]["deadline"] == {"sec": 0, "nsec": 0}  # unspecified = the default
    assert qos_profile_yaml([]) == "[]"


def test_cdr_stamp() -> None:
    data = b"\x00\x01\x00\x00" + struct.pack("<iI", 3, 250) + b"\x00" * 8
    assert cdr_stamp_ns(data) == 3_000_000_250
    assert cdr_stamp_ns(b"\x00\x01\x00\x00" + b"\x00" * 8) == 0
    assert cdr_stamp_ns(b"\x00") == 0


def _write(path: Path, n: int, chunk_size: int) -> None:
    w = BagWriter(path, chunk_size=chunk_size)
    w.add_channel("/tv/w_df", "tv_msgs/msg/ControlWeights", "[]")
    w.add_metadata("parameters", {"tv_sim": "{}"})
    for i in range(n):
        payload = b"\x00\x01\x00\x00" + struct.pack("<iIQ", i, 0, i) + bytes(100)
        w.write("/tv/w_df", payload, log_time=i + 1, publish_time=i + 1, sequence=i)
    return w


def _steps(path: Path) -> list[int]:
    with open(path, "rb") as f:
        return [struct.unpack_from("<Q", m.data, 12)[0]
                for _s, _c, m in make_reader(f).iter_messages(log_time_order=False)]


def test_truncated_file_is_recovered_losing_at_most_the_cut_chunk(tmp_path: Path) -> None:
    src = tmp_path / "run.mcap"
    w = _write(src, 2000, chunk_size=4096)
    w.finish()
    with open(src, "rb") as f:
        summary = make_reader(f).get_summary()
    per_chunk = max(c.message_end_time - c.message_start_time + 1
                    for c in summary.chunk_indexes)
    # cut the file in the middle of the 10th chunk, as a SIGKILL during a write would
    cut = summary.chunk_indexes[9].chunk_start_offset + 100
    data = src.read_bytes()[:cut]
    killed = tmp_path / "killed.mcap"
    killed.write_bytes(data)
    rep = recover(killed, tmp_path / "fixed.mcap")
    assert not rep.complete and rep.error
    steps = _steps(tmp_path / "fixed.mcap")
    assert steps == list(range(len(steps)))  # a prefix, nothing reordered or duplicated
    assert len(steps) == sum(
        c.message_end_time - c.message_start_time + 1 for c in summary.chunk_indexes[:9])
    assert 2000 - len(steps) <= (len(summary.chunk_indexes) - 9) * per_chunk
    with open(tmp_path / "fixed.mcap", "rb") as f:
        rd = make_reader(f)
        fixed = rd.get_summary()
        assert fixed.statistics.message_count == len(steps)
        assert [m.name for m in rd.iter_metadata()] == ["parameters"]
    assert fixed.channels[1].metadata["topic_type_hash"].startswith("RIHS01_")


def test_recover_of_complete_file_keeps_everything(tmp_path: Path) -> None:
    src = tmp_path / "run.mcap"
    _write(src, 300, chunk_size=4096).finish()
    rep = recover(src, tmp_path / "copy.mcap")
    assert rep.complete and rep.messages == 300
    assert _steps(tmp_path / "copy.mcap") == list(range(300))
    with pytest.raises(ValueError):
        recover(src, src)
