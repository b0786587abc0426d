"""Shared fixture: one lockstep run of the graph recorded with ``tv launch --record``."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

SEED = 3
DURATION = 3.0


@dataclass(frozen=True)
class Recorded:
    bag: Path
    summary: dict
    trace: dict
    dir: Path


@pytest.fixture(scope="session")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Recorded:
    d = tmp_path_factory.mktemp("recorded")
    bag, summary, trace = d / "run.mcap", d / "summary.json", d / "trace.npz"
    cmd = [sys.executable, "-m", "tv_bringup.cli", "launch", "--mode", "lockstep",
           "--controller-params", "paper", "--scenario", "paper", "--mu", "0.4", "--v0", "100",
           "--duration", str(DURATION),
           "--weights", "random", "--seed", str(SEED), "--record", str(bag),
           "--summary-json", str(summary), "--trace", str(trace), "--log-dir", str(d / "logs")]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert res.returncode == 0, res.stdout + res.stderr
    return Recorded(bag, json.loads(summary.read_text()), dict(np.load(trace)), d)
