"""The envelope preset through the ROS graph: controller and tuner nodes take ``preset:=envelope``
(``tv launch --controller-params envelope``) and a lockstep run equals the in-process loop — the
tuner's observation follows the controller's friction estimate step by step — on a manoeuvre
given with ``--manoeuvre-arg``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_rl_tuner.shipped import shipped_policy
from tv_rl_tuner.tuners import DeployedPolicyTuner
from tv_sim.manoeuvres import make_manoeuvre

from .graph_helpers import assert_graph_equals_trace

pytestmark = pytest.mark.graph  # starts ROS 2 processes: `pytest -m 'not graph'` skips it


def test_envelope_lockstep_graph_equals_in_process_loop(tmp_path: Path) -> None:
    trace, summary = tmp_path / "trace.npz", tmp_path / "summary.json"
    cmd = [sys.executable, "-m", "tv_bringup.cli", "launch", "--mode", "lockstep",
           "--scenario", "sine_with_dwell", "--manoeuvre-arg", "amplitude_deg=120",
           "--mu", "0.5", "--v0", "80", "--duration", "5", "--controller-params", "envelope",
           "--weights", "policy", "--trace", str(trace), "--summary-json", str(summary),
           "--log-dir", str(tmp_path / "logs")]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    graph = dict(np.load(trace))
    # the preset's shipped policy, as the tuner node runs it (numpy actor)
    policy = DeployedPolicyTuner.from_checkpoint(shipped_policy("envelope"))
    loop = ClosedLoop(controller_params=load_controller_params("envelope"))
    ref, metrics = loop.run(0.5, kmh_to_mps(80), make_manoeuvre("sine_with_dwell",
                                                                amplitude_deg=120.0),
                            w_df=lambda _j, obs: policy(obs), duration=5.0)
    assert_graph_equals_trace(graph, ref, w_df_rtol=1e-9, w_df_atol=1e-9)
    assert np.ptp(ref.w_df) > 1.0  # the policy changed its weights: the observation mattered
    assert ref.mu_hat.min() < 0.6  # the estimator worked (μ 0.5) in both
    data = json.loads(summary.read_text())
    assert data["max_abs_ex"] == pytest.approx(metrics.max_abs_ex, rel=1e-9)
    assert data["terminated"] is False


def test_domain_guard_lockstep_graph_equals_in_process_loop(tmp_path: Path) -> None:
    """``tv launch --domain-guard``: the tuner node computes the same box as the in-process
    `GuardedTuner` and sends the manual W_df in the same periods (FMVSS 126 at μ 1, which the
    policy never saw): the graph equals the in-process loop and the guard did act."""
    from tv_rl_tuner.domain_guard import GuardedTuner, calibrate_box
    from tv_rl_tuner.tuners import MANUAL_W_DF

    trace, summary = tmp_path / "trace.npz", tmp_path / "summary.json"
    cmd = [sys.executable, "-m", "tv_bringup.cli", "launch", "--mode", "lockstep",
           "--scenario", "sine_with_dwell", "--manoeuvre-arg", "amplitude_deg=93",
           "--mu", "1.0", "--v0", "80", "--duration", "4", "--controller-params", "envelope",
           "--weights", "policy", "--domain-guard", "--trace", str(trace),
           "--summary-json", str(summary), "--log-dir", str(tmp_path / "logs")]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    graph = dict(np.load(trace))
    cp = load_controller_params("envelope")
    policy = DeployedPolicyTuner.from_checkpoint(shipped_policy("envelope"))
    guard = GuardedTuner(policy, calibrate_box(policy, cp))
    loop = ClosedLoop(controller_params=cp)
    ref, _ = loop.run(1.0, kmh_to_mps(80), make_manoeuvre("sine_with_dwell", amplitude_deg=93.0),
                      w_df=lambda _j, obs: guard(obs), duration=4.0)
    assert_graph_equals_trace(graph, ref, w_df_rtol=1e-9, w_df_atol=1e-9)
    assert 0 < guard.replaced < guard.periods
    assert np.any(np.all(ref.w_df == MANUAL_W_DF, axis=1))
