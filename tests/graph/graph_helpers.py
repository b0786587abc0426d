"""Start tv nodes as OS processes and collect their topics in the test process."""

from __future__ import annotations

import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy

from tv_bringup.supervisor import param_args, stop_process


def start_node(exe: str, log: Path, **params: object) -> subprocess.Popen:
    """``exe --ros-args -p k:=v ...`` with output to ``log``."""
    return subprocess.Popen([exe, "--ros-args", *param_args(params)], stdout=log.open("w"),
                            stderr=subprocess.STDOUT)


def stop(proc: subprocess.Popen, timeout: float = 5.0) -> int:
    """SIGINT and wait; SIGKILL after ``timeout``. Returns the exit code."""
    return stop_process(proc, timeout)


class Collector:
    """A node in the test process that stores (wall time, message) per subscribed topic."""

    def __init__(self, name: str = "tv_test_collector") -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.got: dict[str, list[tuple[float, object]]] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)

    def subscribe(self, msg_type: type, topic: str, qos: QoSProfile | None = None) -> None:
        qos = qos or QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        store = self.got.setdefault(topic, [])
        self.node.create_subscription(msg_type, topic,
                                      lambda m: store.append((time.monotonic(), m)), qos)

    def start(self) -> Collector:
        self._thread.start()
        return self

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def wait_for(self, pred: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if pred():
                return True
            time.sleep(0.02)
        return pred()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def assert_graph_equals_trace(graph: dict, trace, w_df_rtol: float = 1e-12,
                              w_df_atol: float = 0.0) -> None:
    """A lockstep run's recorded arrays (``tv launch --trace``) equal an in-process trace: every
    state (the final one included) in order, every C.G. error and the W_df applied."""
    states = np.vstack([trace.state[:, :6], trace.x_final[None, :6]])
    assert graph["state"].shape == states.shape, "the graph lost or added steps"
    np.testing.assert_array_equal(graph["state_step"], np.arange(states.shape[0]))
    np.testing.assert_allclose(graph["state"], states, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(graph["error"], trace.error, rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(graph["w_df"], trace.w_df, rtol=w_df_rtol, atol=w_df_atol)
