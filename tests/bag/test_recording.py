"""A lockstep run recorded with ``tv launch --record``: the file follows the rosbag2 conventions,
loses nothing, and everything computed from it equals the live run."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from tv_common import topics
from tv_common.units import kmh_to_mps
from tv_rl_tuner.env.spaces import W_MAX, W_MIN

pytestmark = pytest.mark.graph  # starts ROS 2 processes: `pytest -m 'not graph'` skips it

PER_STEP = (topics.CLOCK, topics.DRIVER_INPUT, topics.VEHICLE_STATE, topics.WHEEL_TORQUES,
            topics.CG_FORCES)
METRICS = ("control_steps", "lost_states", "max_abs_ex", "rms_ex", "rms_ey", "rms_emz",
           "max_abs_beta_deg", "terminated", "t_end", "mean_P", "max_abs_ey",
           "rms_yaw_rate_error", "n_steps")
SEP = "\n" + "=" * 80 + "\n"


def _tv(*args: str) -> subprocess.CompletedProcess:
    res = subprocess.run([sys.executable, "-m", "tv_bringup.cli", *args], capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    return res


def test_rosbags_reads_every_message_and_nothing_is_lost(recorded) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    with open(recorded.bag, "rb") as f:
        summary = make_reader(f).get_summary()
    # a typestore that knows the tv types only from the recorded schema text
    store = get_typestore(Stores.EMPTY)
    for sc in summary.schemas.values():
        text = sc.data.decode()
        root, *deps = text.split(SEP)
        types = get_types_from_msg(root, sc.name)
        for dep in deps:
            head, _, body = dep.partition("\n")
            name = head.removeprefix("MSG: ").replace("/", "/msg/", 1)
            types.update(get_types_from_msg(body, name))
        store.register(types)
    counts: dict[str, int] = defaultdict(int)
    steps: dict[str, list[int]] = defaultdict(list)
    log_times: dict[str, list[int]] = defaultdict(list)
    with AnyReader([recorded.bag], default_typestore=store) as rd:
        assert {c.msgtype for c in rd.connections} == set(topics.TOPIC_TYPES.values())
        for conn, t, raw in rd.messages():
            msg = rd.deserialize(raw, conn.msgtype)
            counts[conn.topic] += 1
            log_times[conn.topic].append(t)
            if hasattr(msg, "step"):
                steps[conn.topic].append(int(msg.step))
    final = int(recorded.trace["state_step"][-1])
    assert final == round(3.0 / 0.01)
    for topic in PER_STEP:  # every step 0 … final (the controller answers the final state too)
        assert counts[topic] == final + 1, topic
    for topic in PER_STEP[1:]:
        assert sorted(steps[topic]) == list(range(final + 1)), topic
    assert sorted(steps[topics.W_DF]) == list(range(6)) + [6]  # one per agent period (+ final)
    assert counts["/tv/w_df_applied"] >= 6
    # the live monitor saw the same states
    np.testing.assert_array_equal(recorded.trace["state_step"], np.arange(final + 1))


def test_times_follow_the_conventions(recorded) -> None:
    with open(recorded.bag, "rb") as f:
        rd = make_reader(f)
        header, summary = rd.get_header(), rd.get_summary()
        per: dict[int, list[tuple[int, int]]] = defaultdict(list)
        for _s, ch, m in rd.iter_messages(log_time_order=False):
            per[ch.id].append((m.log_time, m.publish_time))
    assert header.profile == "ros2"
    assert summary.statistics.message_count == sum(len(v) for v in per.values())
    assert summary.chunk_indexes and all(c.compression == "zstd" for c in summary.chunk_indexes)
    assert all(c.message_index_offsets for c in summary.chunk_indexes)
    for cid, rows in per.items():
        lt = np.array([r[0] for r in rows])
        pt = np.array([r[1] for r in rows])
        topic = summary.channels[cid].topic
        assert np.all(lt > 0) and np.all(pt > 0), topic
        assert np.all(np.diff(lt) >= 0), f"log times of {topic} go back"
        # lockstep records sim time: 0 … 3 s, one step per 10 ms
        assert lt.max() <= 3_000_000_000 + 10_000_000, topic
    for ch in summary.channels.values():
        assert ch.message_encoding == "cdr"
        assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
        assert ch.metadata["offered_qos_profiles"].startswith("- history: ")


def test_schemas_are_the_installed_msg_files(recorded) -> None:
    from ament_index_python.packages import get_package_share_directory

    def installed(name: str) -> str:
        pkg, _, typ = name.replace("/msg/", "/").partition("/")
        return (Path(get_package_share_directory(pkg)) / "msg" / f"{typ}.msg").read_text()

    with open(recorded.bag, "rb") as f:
        summary = make_reader(f).get_summary()
    assert sorted(sc.name for sc in summary.schemas.values()) == sorted(
        set(topics.TOPIC_TYPES.values()))
    for sc in summary.schemas.values():
        assert sc.encoding == "ros2msg"
        root, *deps = sc.data.decode().split(SEP)
        assert root == installed(sc.name)
        names = []
        for dep in deps:
            head, _, body = dep.partition("\n")
            assert head.startswith("MSG: ")
            names.append(head[5:])
            assert body == installed(head[5:])
        if sc.name.startswith(("tv_msgs", "rosgraph")):
            expect = ["builtin_interfaces/Time"] if sc.name.startswith("rosgraph") else \
                ["std_msgs/Header", "builtin_interfaces/Time"]
            assert names == expect, sc.name
        else:  # the standard inputs (nav_msgs, sensor_msgs): every nested type once
            assert sorted(names) == sorted(_nested_types(sc.name, installed)), sc.name


PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
              "int32", "uint32", "int64", "uint64", "string", "wstring"}


def _nested_types(name: str, installed: object) -> set[str]:
    """Every message type ``name`` (pkg/msg/Type) contains, from the installed .msg files."""
    pkg = name.split("/")[0]
    out: set[str] = set()
    for line in installed(name).splitlines():
        line = line.split("#")[0].strip()
        if not line or "=" in line.split()[0] or len(line.split()) < 2:
            continue
        typ = line.split()[0].split("[")[0].split("<=")[0]
        if typ in PRIMITIVES:
            continue
        full = "std_msgs/Header" if typ == "Header" else typ if "/" in typ else f"{pkg}/{typ}"
        full = full.replace("/msg/", "/")
        out |= {full} | _nested_types(full.replace("/", "/msg/", 1), installed)
    return out


def test_metadata_holds_parameters_and_the_live_summary(recorded) -> None:
    from tv_bag import reader

    meta = reader.read_metadata(recorded.bag)
    params = reader.recorded_parameters(meta)
    assert params["tv_sim"]["mode"] == "lockstep" and params["tv_sim"]["duration"] == 3.0
    assert params["tv_tuner"]["mode"] == "random" and params["tv_tuner"]["seed"] == 3
    assert params["tv_controller"]["wait_for_weights"] is True
    assert params["tv_recorder"]["output"] == str(recorded.bag)
    summary = reader.recorded_summary(meta)
    for key in METRICS:
        assert summary[key] == recorded.summary[key], key
    assert summary["weights"] == "random" and summary["mode"] == "lockstep"


def test_bag_eval_equals_the_live_summary(recorded, tmp_path: Path) -> None:
    out = tmp_path / "eval.json"
    _tv("bag", "eval", str(recorded.bag), "--json", str(out))
    run = json.loads(out.read_text())["runs"][0]
    for key in METRICS:
        assert run[key] == recorded.summary[key], key
    assert recorded.summary["lost_states"] == 0 and recorded.summary["control_steps"] == 300


def test_bag_info(recorded) -> None:
    text = _tv("bag", "info", str(recorded.bag)).stdout
    assert "Topic: /tv/vehicle_state" in text and "Count: 301" in text
    assert "Serialization Format: cdr" in text and "tv_tuner:" in text
    info = json.loads(_tv("bag", "info", str(recorded.bag), "--json").stdout)
    assert info["duration_s"] == pytest.approx(3.0, abs=0.011)
    rates = {t["topic"]: t["rate_hz"] for t in info["topics"]}
    assert rates[topics.VEHICLE_STATE] == pytest.approx(100.0, rel=0.01)


def test_dataset_equals_in_process_transitions(recorded, tmp_path: Path) -> None:
    from tv_controller.closed_loop import ClosedLoop
    from tv_rl_tuner.env.reward import reward
    from tv_rl_tuner.node import RandomTuner

    out = tmp_path / "data.npz"
    _tv("bag", "dataset", str(recorded.bag), "--out", str(out))
    d = np.load(out)
    n = d["obs"].shape[0]
    assert n == 6 and d["action_constant"].all()
    tuner = RandomTuner(3, (W_MIN, W_MAX))  # what the tuner drew, period by period
    np.testing.assert_array_equal(d["action"], [tuner(np.zeros(9)) for _ in range(n)])
    cl = ClosedLoop()
    obs = cl.reset(0.4, kmh_to_mps(100), "paper", duration=3.0)
    for j in range(n):
        np.testing.assert_allclose(d["obs"][j], obs, rtol=1e-9, atol=1e-6)
        res = cl.run_agent_period(d["action"][j])
        np.testing.assert_allclose(d["next_obs"][j], res.observation, rtol=1e-9, atol=1e-6)
        assert d["reward"][j] == pytest.approx(
            reward(res.mean_sq_error, res.max_abs_error, res.terminated), rel=1e-9, abs=1e-9)
        assert bool(d["terminated"][j]) == bool(res.terminated)
        assert bool(d["truncated"][j]) == bool(res.truncated)
        obs = res.observation
    assert cl.done and d["truncated"][-1]


def test_driver_layout_dataset_equals_in_process_transitions(recorded, tmp_path: Path) -> None:
    """``tv bag dataset --observation-layout driver``: s and s' with the driver's inputs of the
    recorded DriverInputs, as the in-process loop in that layout gives them; ``tv train
    --offline`` on it trains a driver policy by default."""
    from tv_controller.closed_loop import ClosedLoop

    out = tmp_path / "driver.npz"
    _tv("bag", "dataset", str(recorded.bag), "--out", str(out), "--observation-layout",
        "driver")
    d = np.load(out)
    assert str(d["observation_layout"]) == "driver"
    cl = ClosedLoop()
    cl.set_observation_layout("driver")
    obs = cl.reset(0.4, kmh_to_mps(100), "paper", duration=3.0)
    for j in range(d["obs"].shape[0]):
        np.testing.assert_allclose(d["obs"][j], obs, rtol=1e-9, atol=1e-6)
        obs = cl.run_agent_period(d["action"][j]).observation
        np.testing.assert_allclose(d["next_obs"][j], obs, rtol=1e-9, atol=1e-6)
    assert d["obs"][5, 8] == pytest.approx(150.0)  # the torque ramp's rate at 2.5 s
    res = _tv("train", "--offline", str(out), "--updates", "50", "--out",
              str(tmp_path / "off"), "--quiet")
    assert "50 updates" in res.stdout
    cfg = json.loads((tmp_path / "off" / "config.json").read_text())
    assert cfg["observation_layout"] == "driver"


def test_offline_training_from_a_recording_gives_an_evaluable_policy(recorded,
                                                                     tmp_path: Path) -> None:
    """recording → tv bag dataset → tv train --offline → tv eval: the whole offline path."""
    data, out = tmp_path / "data.npz", tmp_path / "ddpg-offline"
    _tv("bag", "dataset", str(recorded.bag), "--out", str(data))
    res = _tv("train", "--offline", str(data), "--updates", "300", "--seed", "1",
              "--out", str(out), "--quiet")
    before, after = (float(v) for v in
                     res.stdout.split("critic TD loss")[1].split("→")[0:2])
    assert after < before, res.stdout
    report = tmp_path / "eval.json"
    _tv("eval", "--policy", str(out / "policy.pt"), "--grid", "tiny", "--json", str(report))
    rows = json.loads(report.read_text())["conditions"]
    assert {r["tuner"] for r in rows} >= {"DDPG", "manual"}
