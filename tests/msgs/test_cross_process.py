"""Two OS processes exchange tv_msgs/VehicleState at 100 Hz on a private ROS_DOMAIN_ID."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.graph  # starts ROS 2 processes: `pytest -m 'not graph'` skips it

PEER = Path(__file__).with_name("pubsub_peer.py")
N, RATE = 200, 100.0  # 2 s at 100 Hz


def test_vehicle_state_crosses_processes_at_100hz(tmp_path: Path) -> None:
    out = tmp_path / "received.json"
    sub = subprocess.Popen([sys.executable, str(PEER), "sub", str(N), str(out)],
                           stdout=subprocess.PIPE, text=True)
    assert sub.stdout.readline().strip() == "ready"
    pub = subprocess.run([sys.executable, str(PEER), "pub", str(N), str(RATE)], timeout=60)
    assert pub.returncode == 0
    assert sub.wait(timeout=60) == 0
    result = json.loads(out.read_text())
    steps = result["steps"]
    assert result["bad"] == [], "messages arrived with altered content"
    assert len(steps) >= 0.95 * N, f"only {len(steps)}/{N} messages arrived"
    assert len(set(steps)) == len(steps) and all(0 <= s < N for s in steps)
    # every step that did not arrive is a counted gap (lost ones at the very end aside)
    assert result["gaps"] == steps[-1] - steps[0] + 1 - len(steps)
    assert N - len(steps) >= result["gaps"]
