"""Replaying a recording into a fresh controller reproduces the recorded torques."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from tv_bringup.supervisor import stop_process
from tv_common import topics

pytestmark = pytest.mark.graph  # starts ROS 2 processes: `pytest -m 'not graph'` skips it


class Collector:
    """A test node (own rclpy context) that keeps every /tv/wheel_torques by step."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from tv_msgs.msg import WheelTorques

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("test_torque_collector", context=self.ctx)
        self.torques: dict[int, np.ndarray] = {}
        self.node.create_subscription(
            WheelTorques, topics.WHEEL_TORQUES,
            lambda m: self.torques.__setitem__(int(m.step), np.array(m.torque)),
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        import rclpy

        self._stop.set()
        self._thread.join(2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def test_replay_into_fresh_controller_reproduces_torques(recorded, tmp_path) -> None:
    from tv_bag import reader

    recorded_torques = {k: np.array(v[0]) for k, v in reader.read_run(recorded.bag).torques.items()}
    collector = Collector()
    log = open(tmp_path / "controller.log", "w")  # noqa: SIM115
    ctrl = subprocess.Popen(["tv_controller", "--ros-args", "-p", "wait_for_weights:=true",
                             "-p", "preset:=paper"],  # the recording's preset
                            stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ))
    try:
        deadline = time.monotonic() + 30
        while collector.node.count_publishers(topics.WHEEL_TORQUES) < 1:
            assert time.monotonic() < deadline, "the controller did not come up"
            time.sleep(0.05)
        play = subprocess.run(
            [sys.executable, "-m", "tv_bringup.cli", "bag", "play", str(recorded.bag),
             "--rate", "0.5", "--topics", topics.VEHICLE_STATE, topics.DRIVER_INPUT, topics.W_DF,
             "--wait-subscribers", "1", "--answer-topic", topics.WHEEL_TORQUES],
            capture_output=True, text=True, timeout=60)
        assert play.returncode == 0, play.stdout + play.stderr
        deadline = time.monotonic() + 5
        while len(collector.torques) < len(recorded_torques) and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        stop_process(ctrl, 10.0)
        log.close()
        collector.close()
    got = collector.torques
    assert sorted(got) == sorted(recorded_torques), (tmp_path / "controller.log").read_text()
    worst = max(float(np.max(np.abs(got[k] - recorded_torques[k]))) for k in got)
    assert worst <= 1e-9
