"""A lockstep run of the ROS graph (separate processes) equals the in-process closed loop.

The proof that the nodes add nothing and lose nothing: every state and every C.G. error of a 15 s
run agrees to 1e-9 relative (in practice bit for bit), with constant weights and with weights
that change every agent period (the random tuner, seeded), which also checks that the graph
applies new weights at exactly the control step the in-process loop does.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_rl_tuner.env.spaces import W_MAX, W_MIN
from tv_rl_tuner.node import RandomTuner
from tv_rl_tuner.shipped import shipped_policy
from tv_rl_tuner.tuners import DeployedPolicyTuner
from tv_rl_tuner.tuners import schedule as tuner_schedule

from .graph_helpers import assert_graph_equals_trace

pytestmark = pytest.mark.graph  # starts ROS 2 processes: `pytest -m 'not graph'` skips it


def _launch(tmp_path: Path, *extra: str) -> tuple[dict, dict]:
    trace, summary = tmp_path / "trace.npz", tmp_path / "summary.json"
    cmd = [sys.executable, "-m", "tv_bringup.cli", "launch", "--mode", "lockstep",
           "--controller-params", "paper",  # the paper preset (the in-process default)
           "--scenario", "paper", "--mu", "0.4", "--v0", "100", "--trace", str(trace),
           "--summary-json", str(summary), "--log-dir", str(tmp_path / "logs"), *extra]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    return dict(np.load(trace)), json.loads(summary.read_text())


def _assert_same(graph: dict, schedule: object):
    trace, metrics = ClosedLoop().run(mu=0.4, v0=kmh_to_mps(100), scenario="paper", w_df=schedule)
    assert_graph_equals_trace(graph, trace)
    return metrics


@pytest.mark.parametrize("weights", ["manual", "random", "policy"])
def test_lockstep_graph_equals_in_process_loop(tmp_path: Path, weights: str) -> None:
    seed = 7
    graph, summary = _launch(tmp_path, "--weights", weights, "--seed", str(seed),
                             *(["--no-domain-guard"] if weights == "policy" else []))
    if weights == "manual":
        schedule = np.full((30, 4), 100.0)
    elif weights == "random":  # the tuner draws once per agent period, from step 0
        tuner = RandomTuner(seed, (W_MIN, W_MAX))
        schedule = np.array([tuner(np.zeros(9)) for _ in range(30)])
        assert np.ptp(schedule) > 100.0
    else:  # the shipped DDPG actor on the observation the tuner node builds from the topics,
        # run as the node runs it (numpy, no torch; equal to the torch actor to ~1e-7:
        # tests/tv_rl_tuner/test_numpy_actor.py)
        # in the policy's own observation layout (the shipped paper-preset policy reads the
        # driver's inputs since session 13)
        schedule = tuner_schedule(DeployedPolicyTuner.from_checkpoint(shipped_policy("paper")))
    metrics = _assert_same(graph, schedule)
    assert summary["completed"] and summary["lost_states"] == 0
    for key in ("max_abs_ex", "rms_ex", "rms_ey", "rms_emz", "max_abs_beta_deg", "mean_P"):
        assert summary[key] == pytest.approx(getattr(metrics, key), rel=1e-9), key
    assert summary["terminated"] == metrics.terminated


def test_composed_lockstep_graph_equals_in_process_loop(tmp_path: Path) -> None:
    """``tv launch --composed`` (sim, controller and tuner in one process, one executor) runs
    the same nodes: the same trajectory, bit for bit, with weights that change every period."""
    graph, summary = _launch(tmp_path, "--weights", "policy", "--composed", "--no-domain-guard")
    policy = DeployedPolicyTuner.from_checkpoint(shipped_policy("paper"))
    metrics = _assert_same(graph, tuner_schedule(policy))
    assert summary["completed"] and summary["lost_states"] == 0
    assert summary["rms_ey"] == pytest.approx(metrics.rms_ey, rel=1e-9)
    assert set(summary["exit_codes"]) == {"sim", "controller", "tuner"}
