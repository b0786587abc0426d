"""The recorder finalises its file on SIGINT; after a SIGKILL, ``tv bag recover`` completes it
losing at most the chunk that was open."""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from tv_bringup.commands.bench import load_benchmark
from tv_common import topics

pytestmark = pytest.mark.graph  # starts ROS 2 processes: `pytest -m 'not graph'` skips it


def _recorder(out: Path, log: Path, *params: str) -> subprocess.Popen:
    cmd = ["tv_recorder", "--ros-args", "-p", f"output:={out}", "-p",
           f"topics:=['{topics.CG_FORCES}']", "-p", "discover:=false", "-p",
           "parameter_nodes:=['tv_bench_publisher']", "-p", "parameter_timeout:=3.0"]
    for p in params:
        cmd += ["-p", p]
    return subprocess.Popen(cmd, stdout=open(log, "w"), stderr=subprocess.STDOUT,  # noqa: SIM115
                            env=dict(os.environ))


def _publisher(facts: Path, rate: int, seconds: float) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(load_benchmark("record").__file__), "--publisher",
                             str(facts), "--phase", str(seconds), "--rates", str(rate)],
                            env=dict(os.environ), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def _steps(path: Path) -> list[int]:
    with open(path, "rb") as f:
        return [struct.unpack_from("<Q", m.data, load_benchmark("record")._step_offset(m.data))[0]
                for _s, _c, m in make_reader(f).iter_messages(log_time_order=False)]


def test_sigint_mid_run_leaves_a_complete_file(tmp_path: Path) -> None:
    bag = tmp_path / "int.mcap"
    rec = _recorder(bag, tmp_path / "rec.log", "chunk_size:=8192")
    pub = _publisher(tmp_path / "pub.json", 2000, 6.0)
    try:
        deadline = time.monotonic() + 30
        while not bag.exists() or bag.stat().st_size < 30_000:  # recording is under way
            assert time.monotonic() < deadline and pub.poll() is None, pub.stdout.read()
            time.sleep(0.05)
        rec.send_signal(signal.SIGINT)
        assert rec.wait(10) == 0, (tmp_path / "rec.log").read_text()
        assert pub.poll() is None, "the publisher should still be running"
    finally:
        for p in (rec, pub):
            if p.poll() is None:
                p.kill()
                p.wait()
    with open(bag, "rb") as f:
        rd = make_reader(f)
        summary = rd.get_summary()
        assert summary is not None and summary.statistics is not None
        n = sum(1 for _ in rd.iter_messages())
    assert n == summary.statistics.message_count > 100
    assert summary.chunk_indexes and all(c.message_index_offsets for c in summary.chunk_indexes)
    assert bag.read_bytes()[-8:] == b"\x89MCAP0\r\n"
    steps = _steps(bag)
    assert steps == list(range(steps[0], steps[0] + len(steps)))  # no gap up to the signal


def test_sigkill_then_recover_loses_at_most_one_chunk(tmp_path: Path) -> None:
    bag, facts = tmp_path / "kill.mcap", tmp_path / "pub.json"
    rec = _recorder(bag, tmp_path / "rec.log", "chunk_size:=16384", "flush_interval:=0.0")
    pub = _publisher(facts, 1000, 2.0)
    try:
        assert pub.wait(60) == 0, pub.stdout.read()
        time.sleep(0.5)  # the recorder has received everything
        rec.send_signal(signal.SIGKILL)
        rec.wait(10)
    finally:
        if rec.poll() is None:
            rec.kill()
            rec.wait()
    sent = json.loads(facts.read_text())["phases"][0]["sent"]
    from tv_bag.reader import summary_or_none

    assert summary_or_none(bag) is None  # no summary: the kill left it unfinished
    out = tmp_path / "fixed.mcap"
    res = subprocess.run([sys.executable, "-m", "tv_bringup.cli", "bag", "recover", str(bag),
                          "-o", str(out)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stdout + res.stderr
    with open(out, "rb") as f:
        summary = make_reader(f).get_summary()
    steps = _steps(out)
    assert summary.statistics.message_count == len(steps)
    assert steps == list(range(len(steps)))
    per_chunk = 16384 // len(_one_message(out)) + 1  # messages that fit in one open chunk
    assert sent - per_chunk <= len(steps) <= sent
    # several chunks had been written before the kill, and every one of them was kept
    assert _chunks(bag) >= 5


def _chunks(path: Path) -> int:
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    n = 0
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, emit_chunks=True).records:
                n += isinstance(rec, Chunk)
        except Exception:  # noqa: BLE001 - the unfinished tail
            pass
    return n


def _one_message(path: Path) -> bytes:
    with open(path, "rb") as f:
        for _s, _c, m in make_reader(f).iter_messages():
            return m.data + bytes(33)  # + the message record's own fields (MCAP)
    return b""
