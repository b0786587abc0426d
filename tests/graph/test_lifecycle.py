"""Start-up and shutdown of the graph: parameter refusal, SIGINT, a dying child."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.graph  # starts ROS 2 processes: `pytest -m 'not graph'` skips it


def _children(pid: int) -> dict[int, str]:
    """Direct child processes of ``pid``: {pid: name of the tv executable it runs}."""
    out = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        for child in (task / "children").read_text().split():
            argv = Path(f"/proc/{child}/cmdline").read_bytes().decode().split("\0")
            names = [a.rsplit("/", 1)[-1] for a in argv[:2]]  # "python3 .../tv_sim" or "tv_sim"
            out[int(child)] = next((n for n in names if n.startswith("tv_")), argv[0])
    return out


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"


def _start_launch(tmp_path: Path, *extra: str) -> tuple[subprocess.Popen, dict[int, str]]:
    cmd = [sys.executable, "-m", "tv_bringup.cli", "launch", "--mode", "realtime",
           "--duration", "120", "--summary-json", str(tmp_path / "summary.json"),
           "--log-dir", str(tmp_path / "logs"), *extra]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    sim_log = tmp_path / "logs" / "sim.log"
    while time.monotonic() < deadline:  # running once the sim reports its scenario
        if sim_log.exists() and "graph ready: running" in sim_log.read_text():
            break
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.1)
    time.sleep(1.0)
    kids = _children(proc.pid)
    assert sorted(kids.values()) == ["tv_controller", "tv_sim", "tv_tuner"]
    return proc, kids


def test_sigint_stops_every_child_cleanly(tmp_path: Path) -> None:
    proc, kids = _start_launch(tmp_path)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    elapsed = time.monotonic() - t0
    assert proc.returncode == 0, err
    assert elapsed < 5.0 + 1.0, f"shutdown took {elapsed:.1f} s"
    assert not any(_alive(pid) for pid in kids)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["exit_codes"] == {"sim": 0, "controller": 0, "tuner": 0}
    assert summary["completed"] is False and summary["stopped"] == "stopped by SIGINT"
    assert "run summary" in out and summary["control_steps"] > 20


def test_a_killed_child_stops_the_graph_and_is_named(tmp_path: Path) -> None:
    proc, kids = _start_launch(tmp_path)
    victim = next(pid for pid, name in kids.items() if name == "tv_controller")
    os.kill(victim, signal.SIGKILL)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode != 0
    assert "controller exited with code -9" in err
    assert not any(_alive(pid) for pid in kids)


@pytest.mark.parametrize(("exe", "param", "words"), [
    ("tv_sim", "mu:=2.0", ["mu", "1.5"]),
    ("tv_sim", "mode:=turbo", ["mode", "lockstep", "realtime"]),
    ("tv_controller", "w_df_timeout:=-1.0", ["w_df_timeout"]),
    ("tv_tuner", "agent_period:=0.0", ["agent_period"]),
])
def test_out_of_range_parameters_are_refused(exe: str, param: str, words: list[str]) -> None:
    res = subprocess.run([exe, "--ros-args", "-p", param], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 2, res.stderr
    first = res.stderr.strip().splitlines()[-1]
    assert first.startswith(f"{exe}:")
    for word in words:
        assert word in first, first


@pytest.mark.parametrize(("extra", "words"), [
    (["--weights", "ga", "--ga", "/no/such/ga.json"], "--ga: /no/such/ga.json: no such file"),
    (["--weights", "ga"], "--weights ga needs --ga"),
    (["--weights", "policy", "--policy", "/no/such.pt"], "--policy: /no/such.pt: no such file"),
])
def test_launch_refuses_missing_inputs_before_starting_nodes(tmp_path: Path, extra: list[str],
                                                             words: str) -> None:
    logs = tmp_path / "logs"
    res = subprocess.run([sys.executable, "-m", "tv_bringup.cli", "launch", "--log-dir",
                          str(logs), *extra], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert words in res.stderr
    assert not logs.exists() or not any(logs.iterdir())  # no node was started
