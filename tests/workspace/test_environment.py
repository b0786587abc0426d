"""The environment script and the ``tv`` command work in a brand-new shell."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _fresh_shell(script: str) -> subprocess.CompletedProcess:
    """Run ``script`` in bash with a minimal environment, after sourcing scripts/env.sh."""
    env = {"HOME": os.environ.get("HOME", "/root"), "PATH": "/usr/bin:/bin"}
    return subprocess.run(["bash", "-c", f"source scripts/env.sh && {script}"], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)


def test_env_script_gives_rclpy_messages_and_tv() -> None:
    res = _fresh_shell('python -c "import rclpy, tv_msgs.msg; print(tv_msgs.msg.VehicleState())" '
                       '&& tv --version && tv --help && echo "$ROS_AUTOMATIC_DISCOVERY_RANGE"')
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert lines[0].startswith("tv_msgs.msg.VehicleState(")
    assert lines[1].startswith("tv ")
    for command in ("run", "launch", "train", "ga", "eval", "bag", "bench"):
        assert any(line.split()[:1] == [command] for line in lines), command
    assert lines[-1] == "LOCALHOST"


def test_user_discovery_range_is_kept() -> None:
    env_script = 'echo "$ROS_AUTOMATIC_DISCOVERY_RANGE"'
    res = subprocess.run(["bash", "-c", f"export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET; "
                          f"source scripts/env.sh && {env_script}"], cwd=ROOT,
                         env={"PATH": "/usr/bin:/bin"}, capture_output=True, text=True, timeout=60)
    assert res.stdout.strip() == "SUBNET", res.stderr


def test_unknown_command_fails_with_usage() -> None:
    res = _fresh_shell("tv frobnicate")
    assert res.returncode == 2
    assert "invalid choice: 'frobnicate'" in res.stderr
