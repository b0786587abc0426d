"""The graph on standard inputs (``tv launch --inputs standard``, lockstep).

A lockstep run where the controller and the tuner read ``/tv/odom`` + ``/tv/imu`` +
``/tv/driver_input`` equals the in-process reference of that graph
(`tv_controller.standard_loop.StandardInputLoop`) to rounding (in practice bit for bit), and
stays within 5 % of the default inputs (the in-process closed loop, which equals the
default-input graph: test_lockstep_equivalence.py) in max |e_x| and max |β|, with the same
termination. Three representative conditions here (the paper's base condition with manual and
policy weights, the OOD spin); all 14 conditions × 2 weights in-process in
tests/tv_rl_tuner/test_standard_inputs_accuracy.py and as graph runs in
scripts/standard_inputs_check.py. The nodes on standard inputs never subscribe to
``/tv/vehicle_state``, and their inputs follow ROS remapping.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_controller.standard_loop import StandardInputLoop
from tv_rl_tuner.shipped import PAPER_REPRODUCTION_POLICY
from tv_rl_tuner.tuners import DeployedPolicyTuner

from .graph_helpers import Collector, assert_graph_equals_trace, stop

pytestmark = pytest.mark.graph  # starts ROS 2 processes: `pytest -m 'not graph'` skips it


def _launch(tmp_path: Path, scenario: str, mu: float, v0: float, weights: str) -> tuple[dict,
                                                                                         dict]:
    trace, summary = tmp_path / "trace.npz", tmp_path / "summary.json"
    cmd = [sys.executable, "-m", "tv_bringup.cli", "launch", "--mode", "lockstep", "--inputs",
           "standard", "--controller-params", "paper", "--scenario", scenario, "--mu", str(mu),
           "--v0", str(v0), "--weights", weights, "--policy", str(PAPER_REPRODUCTION_POLICY),
           "--trace", str(trace),
           "--summary-json", str(summary), "--log-dir", str(tmp_path / "logs")]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    return dict(np.load(trace)), json.loads(summary.read_text())


@pytest.mark.parametrize(("scenario", "mu", "v0", "weights"), [
    ("paper", 0.4, 100.0, "manual"), ("paper", 0.4, 100.0, "policy"), ("ood", 0.3, 80.0, "manual"),
])
def test_standard_graph_equals_its_reference_and_the_default_inputs(
        tmp_path: Path, scenario: str, mu: float, v0: float, weights: str) -> None:
    graph, summary = _launch(tmp_path, scenario, mu, v0, weights)
    schedule = None
    if weights == "policy":  # the node's actor (numpy), on the node's observation
        policy = DeployedPolicyTuner.from_checkpoint(PAPER_REPRODUCTION_POLICY)

        def schedule(_j: int, obs: np.ndarray) -> np.ndarray:
            return policy(obs)
    trace, std = StandardInputLoop().run(mu, kmh_to_mps(v0), scenario, w_df=schedule)
    assert_graph_equals_trace(graph, trace)
    assert summary["completed"] and summary["lost_states"] == 0
    assert summary["max_abs_ex"] == pytest.approx(std.max_abs_ex, rel=1e-9)
    assert summary["terminated"] == std.terminated == (scenario == "ood")
    # against the default inputs (tyre forces, T_act)
    _, ref = ClosedLoop().run(mu, kmh_to_mps(v0), scenario, w_df=schedule)
    assert summary["max_abs_ex"] == pytest.approx(ref.max_abs_ex, rel=0.05)
    assert summary["max_abs_beta_deg"] == pytest.approx(ref.max_abs_beta_deg, rel=0.05)
    assert summary["terminated"] == ref.terminated


def _subscriptions(col: Collector, node: str, timeout: float = 30.0) -> set[str]:
    """Topics ``node`` subscribes to, once its odometry subscription (its last) is known."""
    deadline = time.monotonic() + timeout
    topics: set[str] = set()
    while time.monotonic() < deadline:
        try:
            topics = {t for t, _ in col.node.get_subscriber_names_and_types_by_node(node, "/")}
        except Exception:  # noqa: BLE001 - the node is not discovered yet
            topics = set()
        if any(t.endswith("odom") for t in topics):
            return topics
        time.sleep(0.1)
    return topics


def test_nodes_on_standard_inputs_read_no_state_and_follow_remapping(tmp_path: Path) -> None:
    col = Collector("tv_test_inputs").start()
    remap = ["-r", "/tv/odom:=/stack/odom", "-r", "/tv/imu:=/stack/imu", "-r",
             "/tv/driver_input:=/stack/driver"]
    procs = [subprocess.Popen([exe, "--ros-args", "-p", "inputs:=standard", *remap],
                              stdout=(tmp_path / f"{exe}.log").open("w"),
                              stderr=subprocess.STDOUT) for exe in ("tv_controller", "tv_tuner")]
    try:
        for node in ("tv_controller", "tv_tuner"):
            subs = _subscriptions(col, node)
            assert {"/stack/odom", "/stack/imu", "/stack/driver"} <= subs, (node, subs)
            assert not any(t.startswith("/tv/") and t != "/tv/w_df" for t in subs), (node, subs)
    finally:
        for proc in procs:
            assert stop(proc) == 0
        col.close()


def test_standard_input_guard_file_is_what_the_graph_runs(tmp_path: Path) -> None:
    """``tv launch --controller-params paper --inputs standard --weights policy --domain-guard``
    gives both nodes the policy's ``POLICY.standard.guard.json`` (calibrated on standard inputs)
    rather than its ``POLICY.guard.json``. To tell the two apart, the shipped policy is copied
    with its tyre-force file unchanged and a standard-input file whose boxes are the shipped
    ones narrowed by 30 % of their span on each side: at μ 0.4 / 100 km/h those trip (periods
    go to manual), the tyre-force boxes do not, and the graph equals `StandardInputLoop`
    behind the narrowed boxes."""
    import shutil

    from tv_controller.observation_box import ObservationBox
    from tv_rl_tuner.domain_guard import GuardBoxes, guard_as_deployed, guard_path
    from tv_rl_tuner.shipped import shipped_policy
    from tv_rl_tuner.tuners import schedule

    def narrowed(box: ObservationBox) -> ObservationBox:
        lo, hi = np.asarray(box.low), np.asarray(box.high)
        span = hi - lo
        return ObservationBox(tuple((lo + 0.3 * span).tolist()),
                              tuple((hi - 0.3 * span).tolist()), box.entries)

    shipped = shipped_policy("paper")
    path = tmp_path / "policy.pt"
    shutil.copyfile(shipped, path)
    shutil.copyfile(guard_path(shipped, "vehicle_state"), guard_path(path, "vehicle_state"))
    standard = GuardBoxes.load(guard_path(shipped, "standard"))
    dataclasses.replace(standard, period=narrowed(standard.period),
                        step=narrowed(standard.step)).save(guard_path(path, "standard"))
    trace, summary = tmp_path / "trace.npz", tmp_path / "summary.json"
    cmd = [sys.executable, "-m", "tv_bringup.cli", "launch", "--mode", "lockstep", "--inputs",
           "standard", "--controller-params", "paper", "--weights", "policy", "--domain-guard",
           "--policy", str(path), "--trace", str(trace), "--summary-json", str(summary),
           "--log-dir", str(tmp_path / "logs")]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "calibrated on vehicle_state" not in res.stderr
    policy = DeployedPolicyTuner.from_checkpoint(path)
    cp = load_controller_params("paper")
    runs = {}
    for inputs in ("standard", "vehicle_state"):
        boxes = GuardBoxes.load(guard_path(path, inputs))
        loop = StandardInputLoop(controller_params=cp)
        guard = guard_as_deployed(loop, policy, boxes)
        runs[inputs] = (loop.run(0.4, kmh_to_mps(100.0), "paper", w_df=schedule(guard))[0],
                        guard.replaced)
    assert_graph_equals_trace(dict(np.load(trace)), runs["standard"][0], w_df_rtol=1e-9,
                              w_df_atol=1e-9)
    assert runs["standard"][1] > 0 == runs["vehicle_state"][1]
