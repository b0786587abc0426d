"""The tuner as a managed node (``lifecycle:=true``) in a realtime graph.

A lifecycle client in the test process drives ``tv_tuner`` through unconfigured → configure →
activate → deactivate → activate → cleanup while the sim and the controller run: the tuner
publishes ``/tv/w_df`` only while active, and the controller applies its policy weights while it
is active and falls back to the manual weights (source ``fallback``) within ``w_df_timeout``
(1.5 s) once it is not, as with a stale tuner.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState

from tv_common import topics
from tv_msgs.msg import ControlWeights, VehicleState
from tv_rl_tuner.tuners import MANUAL_W_DF

from .graph_helpers import Collector, start_node, stop

pytestmark = pytest.mark.graph  # starts ROS 2 processes: `pytest -m 'not graph'` skips it


class Lifecycle:
    """Client of one node's lifecycle services (as a stack's lifecycle manager)."""

    def __init__(self, col: Collector, node: str) -> None:
        self.change = col.node.create_client(ChangeState, f"/{node}/change_state")
        self.get = col.node.create_client(GetState, f"/{node}/get_state")

    def _call(self, client: object, request: object, attempts: int = 1) -> object:
        """``request`` to ``client``'s service, sent up to ``attempts`` times: DDS can drop a
        service's reply when its reply writer has not yet matched a new client's reader
        (ros2/ros2#1253, rmw_fastrtps#390), so a query that is safe to repeat is repeated."""
        assert client.wait_for_service(timeout_sec=30.0), f"{client.srv_name} not offered"
        for _ in range(attempts):
            future = client.call_async(request)
            deadline = time.monotonic() + 10.0
            while not future.done() and time.monotonic() < deadline:
                time.sleep(0.01)
            if future.done():
                return future.result()
            client.remove_pending_request(future)
        raise AssertionError(f"no answer from {client.srv_name}")

    def state(self) -> str:
        # get_state only reads: repeating it after a lost reply cannot change the node
        return self._call(self.get, GetState.Request(), attempts=3).current_state.label

    def transition(self, transition_id: int) -> bool:
        return self._call(self.change, ChangeState.Request(
            transition=Transition(id=transition_id))).success


def _qos(depth: int = 100) -> object:
    qos = topics.qos_for(topics.W_DF)
    qos.depth = depth
    return qos


def test_lifecycle_transitions_gate_the_weights(tmp_path: Path) -> None:
    col = Collector()
    col.subscribe(ControlWeights, topics.W_DF, _qos())
    col.subscribe(ControlWeights, topics.W_DF_APPLIED, _qos())
    col.subscribe(VehicleState, topics.VEHICLE_STATE)
    manager = Lifecycle(col, "tv_tuner")
    col.start()
    procs = {
        "controller": start_node("tv_controller", tmp_path / "controller.log"),
        "tuner": start_node("tv_tuner", tmp_path / "tuner.log", mode="policy", lifecycle=True),
        # the controller and this test subscribe to the state; the tuner, unconfigured, not
        "sim": start_node("tv_sim", tmp_path / "sim.log", mode="realtime", duration=60.0,
                          min_subscribers=2),
    }
    weights, applied = col.got[topics.W_DF], col.got[topics.W_DF_APPLIED]

    def applied_since(t0: float, source: str, timeout: float) -> float | None:
        """Receipt time of the first /tv/w_df_applied with ``source`` after t0, or None."""
        col.wait_for(lambda: any(t > t0 and m.source == source for t, m in applied), timeout)
        return next((t for t, m in applied if t > t0 and m.source == source), None)

    try:
        assert col.wait_for(lambda: len(col.got[topics.VEHICLE_STATE]) > 50, 60.0), "no states"
        assert manager.state() == "unconfigured"
        assert manager.transition(Transition.TRANSITION_CONFIGURE)
        assert manager.state() == "inactive"
        time.sleep(1.5)  # inactive: follows the states, publishes nothing
        assert weights == []
        assert applied and all(m.source == "fallback" for _, m in applied)
        assert all(list(m.w_df) == list(MANUAL_W_DF) for _, m in applied)

        t_on = time.monotonic()
        assert manager.transition(Transition.TRANSITION_ACTIVATE)
        assert manager.state() == "active"
        assert applied_since(t_on, "ddpg", 5.0) is not None, "no policy weights applied"
        assert col.wait_for(lambda: len(weights) >= 3, 5.0)
        assert all(m.source == "ddpg" for _, m in weights)

        t_off = time.monotonic()
        assert manager.transition(Transition.TRANSITION_DEACTIVATE)
        assert manager.state() == "inactive"
        t_fallback = applied_since(t_off, "fallback", 4.0)
        assert t_fallback is not None, "the controller did not fall back"
        assert t_fallback - t_off <= 1.5 + 1.0  # w_df_timeout + an agent period, delivery, load
        time.sleep(1.0)
        late = [t for t, _ in weights if t > t_off + 0.5]  # one in flight at most
        assert late == [], f"{len(late)} /tv/w_df messages while inactive"

        t_on2 = time.monotonic()
        assert manager.transition(Transition.TRANSITION_ACTIVATE)
        assert applied_since(t_on2, "ddpg", 5.0) is not None, "no policy weights again"
        assert any(t > t_on2 for t, _ in weights)

        assert manager.transition(Transition.TRANSITION_DEACTIVATE)
        assert manager.transition(Transition.TRANSITION_CLEANUP)
        assert manager.state() == "unconfigured"
        assert manager.transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
        assert manager.state() == "finalized"
        assert procs["sim"].poll() is None and procs["controller"].poll() is None
    finally:
        for proc in procs.values():
            stop(proc)
        col.close()


def test_failed_configure_leaves_the_tuner_unconfigured(tmp_path: Path) -> None:
    col = Collector("tv_test_manager")
    manager = Lifecycle(col, "tv_tuner")
    col.start()
    log = tmp_path / "tuner.log"
    proc = start_node("tv_tuner", log, mode="policy", lifecycle=True,
                      policy_path=str(tmp_path / "missing.pt"))
    try:
        assert manager.state() == "unconfigured"  # a managed node starts without loading
        assert not manager.transition(Transition.TRANSITION_CONFIGURE)
        assert manager.state() == "unconfigured"
        assert proc.poll() is None
    finally:
        assert stop(proc) == 0
        col.close()
    assert "configure failed" in log.read_text()


def test_unmanaged_tuner_offers_no_lifecycle_services(tmp_path: Path) -> None:
    col = Collector("tv_test_unmanaged")
    col.subscribe(ControlWeights, topics.W_DF, _qos())
    col.start()
    proc = start_node("tv_tuner", tmp_path / "tuner.log", mode="manual")
    try:
        assert col.wait_for(lambda: len(col.got[topics.W_DF]) >= 1, 30.0)  # active at once
        names = {name for name, _ in col.node.get_service_names_and_types()}
        assert "/tv_tuner/get_parameters" in names
        assert not any(n.startswith("/tv_tuner/") and "state" in n for n in names), names
    finally:
        stop(proc)
        col.close()
