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
