"""Safety behaviour of the graph (SPEC.md §2) with real node processes in realtime mode.

One 8 s run covers, in order: the tuner stops → the controller falls back to the manual weights
within 1.5 s (source ``fallback``); malformed ``/tv/w_df`` messages (NaN, a 3-element array on
the wire) are rejected and counted while the run continues; the controller is killed → the sim
ramps the correction out (the motors deliver the driver's torque) and keeps running to the end.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import serialize_message

from tv_common import topics
from tv_msgs.msg import CgForces, ControlWeights, DriverInput, VehicleState
from tv_rl_tuner.tuners import MANUAL_W_DF

from .graph_helpers import Collector, start_node, stop

pytestmark = pytest.mark.graph  # starts ROS 2 processes: `pytest -m 'not graph'` skips it

MANUAL = list(MANUAL_W_DF)


def _latest_diag(col: Collector, node: str) -> dict[str, str]:
    for _, msg in reversed(col.got.get("/diagnostics", [])):
        for status in msg.status:
            if status.name == node:
                return {kv.key: kv.value for kv in status.values}
    return {}


def test_fallbacks_and_rejections_in_a_realtime_run(tmp_path: Path) -> None:
    col = Collector()
    for msg_type, topic in ((ControlWeights, "/tv/w_df_applied"), (CgForces, topics.CG_FORCES),
                            (VehicleState, topics.VEHICLE_STATE),
                            (DriverInput, topics.DRIVER_INPUT), (DiagnosticArray, "/diagnostics")):
        qos = topics.qos_for(topics.W_DF) if topic == "/tv/w_df_applied" else None
        if qos is not None:
            qos.depth = 100
        col.subscribe(msg_type, topic, qos)
    injector = col.node.create_publisher(ControlWeights, topics.W_DF, topics.qos_for(topics.W_DF))
    col.start()
    procs = {
        "controller": start_node("tv_controller", tmp_path / "controller.log"),
        "tuner": start_node("tv_tuner", tmp_path / "tuner.log", mode="random", seed=3),
        "sim": start_node("tv_sim", tmp_path / "sim.log", mode="realtime", duration=8.0,
                          min_subscribers=3),
    }
    applied = col.got["/tv/w_df_applied"]
    states = col.got[topics.VEHICLE_STATE]
    try:
        assert col.wait_for(lambda: any(m.source == "random" for _, m in applied), 30.0), \
            "the tuner's weights never reached the controller"
        time.sleep(1.0)
        t_stop = time.monotonic()
        assert stop(procs["tuner"]) == 0
        assert col.wait_for(lambda: any(m.source == "fallback" for t, m in applied
                                        if t > t_stop), 3.0)
        t_fallback = next(t for t, m in applied if t > t_stop and m.source == "fallback")
        assert t_fallback - t_stop <= 1.5 + 0.1  # + one control period and delivery
        fb = next(m for t, m in applied if t > t_stop and m.source == "fallback")
        assert list(fb.w_df) == MANUAL
        time.sleep(0.1)
        assert list(col.got[topics.CG_FORCES][-1][1].w_df) == MANUAL

        # malformed weights: rejected, counted, the run goes on
        good = serialize_message(ControlWeights(w_df=[500.0] * 4, source="ddpg"))
        cut = good.find(np.float64(500.0).tobytes()) + 3 * 8  # 3 values, then nothing
        for bad in (ControlWeights(w_df=[np.nan, 100.0, 100.0, 100.0], source="ddpg"),
                    good[:cut], ControlWeights(w_df=[5000.0] * 4, source="ddpg")):
            injector.publish(bad)
            time.sleep(0.2)  # depth-1 topic: one at a time
        assert col.wait_for(
            lambda: int(_latest_diag(col, "tv_controller").get("rejected_w_df", 0)) >= 3, 3.0), \
            _latest_diag(col, "tv_controller")
        assert procs["controller"].poll() is None
        assert list(col.got[topics.CG_FORCES][-1][1].w_df) == MANUAL

        # controller killed: the sim holds, ramps the correction out and keeps running
        n_before = len(states)
        procs["controller"].send_signal(signal.SIGKILL)
        k_kill = states[-1][1].step
        assert procs["sim"].wait(20.0) == 0
        assert len(states) > n_before + 100
        inputs = {m.step: m for _, m in col.got[topics.DRIVER_INPUT]}
        # 0.05 s hold + 0.2 s ramp + motor lag; the paper torque is constant 150 N m to t = 8 s
        late = [m for _, m in states if k_kill + 60 <= m.step and m.step * 0.01 < 7.9]
        assert len(late) > 50
        for m in late:
            np.testing.assert_allclose(m.wheel_torque, inputs[m.step].drive_torque, atol=0.5)
        assert states[-1][1].step == 800  # it ran to the end of the scenario
    finally:
        for proc in procs.values():
            stop(proc)
        col.close()
