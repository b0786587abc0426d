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
from tv_rl_tuner.tuners import DeployedPolicyTuner, schedule
from tv_sim.manoeuvres import make_manoeuvre

from .graph_helpers import assert_graph_equals_trace

pytestmark = pytest.mark.graph  # starts ROS 2 processes: `pytest -m 'not graph'` skips it


def test_envelope_lockstep_graph_equals_in_process_loop(tmp_path: Path) -> None:
    trace, summary = tmp_path / "trace.npz", tmp_path / "summary.json"
    cmd = [sys.executable, "-m", "tv_bringup.cli", "launch", "--mode", "lockstep",
           "--scenario", "sine_with_dwell", "--manoeuvre-arg", "amplitude_deg=120",
           "--mu", "0.5", "--v0", "80", "--duration", "5", "--controller-params", "envelope",
           "--weights", "policy", "--no-sideslip-shield", "--no-domain-guard",
           "--trace", str(trace), "--summary-json", str(summary),
           "--log-dir", str(tmp_path / "logs")]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    graph = dict(np.load(trace))
    # the preset's shipped policy, as the tuner node runs it (numpy actor)
    policy = DeployedPolicyTuner.from_checkpoint(shipped_policy("envelope"))
    loop = ClosedLoop(controller_params=load_controller_params("envelope"))
    ref, metrics = loop.run(0.5, kmh_to_mps(80), make_manoeuvre("sine_with_dwell",
                                                                amplitude_deg=120.0),
                            w_df=schedule(policy), duration=5.0)
    assert_graph_equals_trace(graph, ref, w_df_rtol=1e-9, w_df_atol=1e-9)
    assert np.ptp(ref.w_df) > 1.0  # the policy changed its weights: the observation mattered
    assert ref.mu_hat.min() < 0.6  # the estimator worked (μ 0.5) in both
    data = json.loads(summary.read_text())
    assert data["max_abs_ex"] == pytest.approx(metrics.max_abs_ex, rel=1e-9)
    assert data["terminated"] is False


def _launch_guarded(tmp_path: Path, *args: str) -> tuple[dict, dict]:
    """``tv launch --weights policy`` (lockstep, envelope, the shipped policy, which has its
    guard file: behind the guard by default, no ``--domain-guard`` given) with ``args``: the
    recorded arrays and the summary."""
    trace, summary = tmp_path / "trace.npz", tmp_path / "summary.json"
    cmd = [sys.executable, "-m", "tv_bringup.cli", "launch", "--mode", "lockstep", *args,
           "--controller-params", "envelope", "--weights", "policy",
           "--no-sideslip-shield", "--trace", str(trace), "--summary-json", str(summary),
           "--log-dir", str(tmp_path / "logs")]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    return dict(np.load(trace)), json.loads(summary.read_text())


def _guarded(loop_type: type) -> tuple:
    """(loop with the controller's half, the tuner's half, the bare policy) of the shipped
    envelope policy's guard file, in-process."""
    from tv_rl_tuner.domain_guard import GuardBoxes, guard_as_deployed, guard_path

    policy = DeployedPolicyTuner.from_checkpoint(shipped_policy("envelope"))
    boxes = GuardBoxes.load(guard_path(shipped_policy("envelope")))
    loop = loop_type(controller_params=load_controller_params("envelope"))
    return loop, guard_as_deployed(loop, policy, boxes), policy


def test_domain_guard_lockstep_graph_equals_in_process_loop(tmp_path: Path) -> None:
    """``tv launch --domain-guard``: the tuner node and the controller node read the policy's
    guard file (``ddpg_envelope.guard.json``) and send / apply the manual W_df in the same
    periods and control steps as the in-process `GuardedTuner` + `ClosedLoop` with the
    in-period guard (FMVSS 126 at μ 1, which the policy never saw): the graph equals the
    in-process loop and both halves acted."""
    from tv_rl_tuner.tuners import MANUAL_W_DF

    graph, summary = _launch_guarded(tmp_path, "--scenario", "sine_with_dwell",
                                     "--manoeuvre-arg", "amplitude_deg=93", "--mu", "1.0",
                                     "--v0", "80", "--duration", "4")
    loop, guard, _ = _guarded(ClosedLoop)
    ref, _ = loop.run(1.0, kmh_to_mps(80), make_manoeuvre("sine_with_dwell", amplitude_deg=93.0),
                      w_df=lambda _j, obs: guard(obs), duration=4.0)
    assert_graph_equals_trace(graph, ref, w_df_rtol=1e-9, w_df_atol=1e-9)
    assert 0 < guard.replaced < guard.periods
    manual = np.all(ref.w_df == MANUAL_W_DF, axis=1)
    assert loop.guard_steps > 0
    # the controller's half acted inside a period: a period that starts on the policy's
    # weights and ends on the manual ones
    per = manual.reshape(-1, loop.steps_per_agent)
    assert np.any(~per[:, 0] & per[:, -1])
    assert summary["manual_w_df_steps"] == int(manual.sum())  # as tv launch reports it


def test_domain_guard_hold_lockstep_graph_equals_in_process_loop(tmp_path: Path) -> None:
    """The guard file's hold (the envelope preset's, 1 agent period) in the controller node: on
    the held-out step steer at μ 0.9 (16° at the wheel, 100 km/h) the controller half trips at
    the step and the next period stays on manual as well — the graph equals the in-process loop
    with the hold, and that run equals manual's max |e_x|, where the guard without a hold lets
    the policy back one period early and peaks above it (docs/study/guard_hold_rule.txt)."""
    from tv_rl_tuner.domain_guard import default_hold

    graph, _ = _launch_guarded(tmp_path, "--scenario", "step_steer", "--manoeuvre-arg",
                               "amplitude_deg=16", "--mu", "0.9", "--v0", "100", "--duration",
                               "3")
    loop, guard, policy = _guarded(ClosedLoop)
    assert loop.in_period_guard[2] == default_hold("envelope") == 1
    man = make_manoeuvre("step_steer", amplitude_deg=16.0)
    ref, held = loop.run(0.9, kmh_to_mps(100), man, w_df=lambda _j, obs: guard(obs),
                         duration=3.0)
    assert_graph_equals_trace(graph, ref, w_df_rtol=1e-9, w_df_atol=1e-9)
    held_steps = loop.guard_steps
    box, fallback, _ = loop.in_period_guard
    loop.set_in_period_guard(box, fallback, hold=0)
    _, unheld = loop.run(0.9, kmh_to_mps(100), man, w_df=lambda _j, obs: guard(obs),
                         duration=3.0)
    assert held_steps == loop.guard_steps + loop.steps_per_agent
    loop.set_in_period_guard(None)
    _, manual = loop.run(0.9, kmh_to_mps(100), man, duration=3.0)
    assert held.max_abs_ex <= manual.max_abs_ex * (1 + 1e-9) < unheld.max_abs_ex


def test_domain_guard_on_standard_inputs_graph_equals_in_process_loop(tmp_path: Path) -> None:
    """``tv launch --inputs standard --domain-guard``: the controller's half runs on the
    errors it computes from Odometry + IMU, as `StandardInputLoop` with the in-period guard
    does: a step steer at μ 0.5 (held out from training) equals the in-process loop and comes
    back to the manual weights' max |e_x| (the policy alone: ~3× manual's)."""
    from tv_controller.standard_loop import StandardInputLoop

    # explicit: on standard inputs the default is off for this policy (no
    # POLICY.standard.guard.json), and --domain-guard falls back to its POLICY.guard.json
    graph, _ = _launch_guarded(tmp_path, "--domain-guard", "--inputs", "standard",
                               "--scenario", "step_steer", "--manoeuvre-arg", "amplitude_deg=32",
                               "--mu", "0.5", "--v0", "100", "--duration", "3")
    loop, guard, policy = _guarded(StandardInputLoop)
    man = make_manoeuvre("step_steer", amplitude_deg=32.0)
    ref, guarded = loop.run(0.5, kmh_to_mps(100), man, w_df=lambda _j, obs: guard(obs),
                            duration=3.0)
    assert_graph_equals_trace(graph, ref, w_df_rtol=1e-9, w_df_atol=1e-9)
    assert loop.guard_steps > 0
    _, manual = loop.run(0.5, kmh_to_mps(100), man, duration=3.0)
    loop.set_in_period_guard(None)
    _, raw = loop.run(0.5, kmh_to_mps(100), man, w_df=lambda _j, obs: policy(obs), duration=3.0)
    assert raw.max_abs_ex > 1.5 * manual.max_abs_ex
    assert guarded.max_abs_ex <= manual.max_abs_ex * (1 + 1e-9)


@pytest.mark.parametrize("inputs,guarded", [("vehicle_state", False), ("standard", False),
                                            ("vehicle_state", True)])
def test_sideslip_shield_lockstep_graph_equals_in_process_loop(tmp_path: Path, inputs: str,
                                                               guarded: bool) -> None:
    """``tv launch --weights policy`` with the envelope preset runs the controller's sideslip
    shield by default: the node predicts each period from the state it has (the VehicleState;
    on standard inputs the odometry and the wheel model's T̂_act) and its own correction and
    friction estimate, and puts the same periods on the manual W_df as the in-process loop with
    the shield (`ClosedLoop` / `StandardInputLoop`), also behind the domain guard (on by
    default: the shipped policy has its guard file; what `make run` runs), on the paper
    manoeuvre at μ 0.4, where the policy alone exceeds manual's max |β|."""
    from tv_controller.standard_loop import StandardInputLoop
    from tv_rl_tuner.tuners import MANUAL_W_DF

    trace, summary = tmp_path / "trace.npz", tmp_path / "summary.json"
    cmd = [sys.executable, "-m", "tv_bringup.cli", "launch", "--mode", "lockstep",
           "--mu", "0.4", "--v0", "100", "--duration", "6", "--controller-params", "envelope",
           "--weights", "policy", "--inputs", inputs, *([] if guarded else ["--no-domain-guard"]),
           "--trace", str(trace), "--summary-json", str(summary),
           "--log-dir", str(tmp_path / "logs")]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    graph = dict(np.load(trace))
    if guarded:
        loop, tuner, _ = _guarded(ClosedLoop)
    else:
        loop_type = StandardInputLoop if inputs == "standard" else ClosedLoop
        loop = loop_type(controller_params=load_controller_params("envelope"))
        tuner = DeployedPolicyTuner.from_checkpoint(shipped_policy("envelope"))
    loop.set_sideslip_shield()
    ref, _ = loop.run(0.4, kmh_to_mps(100), "paper", w_df=lambda _j, obs: tuner(obs),
                      duration=6.0)
    assert_graph_equals_trace(graph, ref, w_df_rtol=1e-9, w_df_atol=1e-9)
    assert loop.shield_periods > 0  # it acted
    manual = np.all(ref.w_df == MANUAL_W_DF, axis=1)
    assert json.loads(summary.read_text())["manual_w_df_steps"] == int(manual.sum())


@pytest.mark.parametrize("inputs", ["vehicle_state", "standard"])
def test_driver_observation_policy_lockstep_graph_equals_in_process_loop(tmp_path: Path,
                                                                         inputs: str) -> None:
    """A policy of ``tv train --observation driver`` (beyond the paper): the tuner node builds
    δ, T̄_ff and its rate from ``/tv/driver_input`` (on standard inputs from the driver input
    the observer pairs with the odometry) in place of ψ, X, Y, and the lockstep graph equals the
    in-process loop, which feeds the policy the same layout (`tuners.schedule`), behind the
    sideslip shield (the envelope's default), through the driver's first torque ramp."""
    from tv_controller.standard_loop import StandardInputLoop
    from tv_rl_tuner.env.spaces import observation_scale
    from tv_rl_tuner.rl.checkpoint import save_actor
    from tv_rl_tuner.rl.ddpg import DDPGAgent, DDPGConfig

    path = save_actor(tmp_path / "driver.pt", DDPGAgent(DDPGConfig(
        obs_scale=observation_scale("driver"), seed=5)))
    trace, summary = tmp_path / "trace.npz", tmp_path / "summary.json"
    cmd = [sys.executable, "-m", "tv_bringup.cli", "launch", "--mode", "lockstep",
           "--mu", "0.5", "--v0", "100", "--duration", "4", "--controller-params", "envelope",
           "--weights", "policy", "--policy", str(path), "--inputs", inputs,
           "--trace", str(trace), "--summary-json", str(summary),
           "--log-dir", str(tmp_path / "logs")]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    graph = dict(np.load(trace))
    loop_type = StandardInputLoop if inputs == "standard" else ClosedLoop
    loop = loop_type(controller_params=load_controller_params("envelope"))
    loop.set_sideslip_shield()
    tuner = DeployedPolicyTuner.from_checkpoint(path)
    ref, _ = loop.run(0.5, kmh_to_mps(100), "paper", w_df=schedule(tuner), duration=4.0)
    assert_graph_equals_trace(graph, ref, w_df_rtol=1e-9, w_df_atol=1e-9)
    pose, _ = loop.run(0.5, kmh_to_mps(100), "paper", w_df=lambda _j, obs: tuner(obs),
                       duration=4.0)  # the same actor on ψ, X, Y
    assert not np.allclose(pose.w_df, ref.w_df)  # the layout mattered
