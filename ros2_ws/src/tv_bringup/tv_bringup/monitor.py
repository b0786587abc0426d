"""The launcher's in-process monitor node: what the graph publishes, per control step.

`Monitor.arrays` gives the run's per-step arrays with the keys of
`tv_bag.evaluate.RunCollector.arrays` (``full``) except ``desired_gz`` (the third column of
``desired``); ``tv launch --trace`` saves them.
"""

from __future__ import annotations

import threading
import time

import numpy as np


class Monitor:
    """In-process node that records, per control step, what the graph publishes.

    It subscribes to ``/tv/vehicle_state`` only once the controller's and the tuner's
    publishers have matched its other subscriptions: the sim starts on its subscriber count, so
    no C.G. force or command of the first steps can be missed.
    """

    def __init__(self) -> None:
        import rclpy
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from tv_common import topics
        from tv_msgs.msg import CgForces, ControlWeights, VehicleState, WheelTorques

        rclpy.init()
        self.node = rclpy.create_node("tv_launch_monitor")
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.states: dict[int, VehicleState] = {}
        self.forces: dict[int, CgForces] = {}
        self.torques: dict[int, WheelTorques] = {}
        self.weights: list[ControlWeights] = []
        self._lock = threading.Lock()
        sub = self.node.create_subscription
        wq = topics.qos_for(topics.W_DF)
        wq.depth = 100
        self._upstream = [
            sub(CgForces, topics.CG_FORCES, lambda m: self._put(self.forces, m), deep),
            sub(WheelTorques, topics.WHEEL_TORQUES, lambda m: self._put(self.torques, m), deep),
            sub(ControlWeights, topics.W_DF, self.weights.append, wq),
        ]

        def subscribe_state_when_matched() -> None:
            if all(s.get_publisher_count() > 0 for s in self._upstream):
                sub(VehicleState, topics.VEHICLE_STATE, lambda m: self._put(self.states, m), deep)
                self._gate.cancel()

        self._gate = self.node.create_timer(0.02, subscribe_state_when_matched)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _put(self, store: dict, msg: object) -> None:
        with self._lock:
            store[msg.step] = msg

    def _spin(self) -> None:
        from tv_common.ros_params import make_executor

        executor = make_executor()
        executor.add_node(self.node)
        while not self._stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    def last_step(self) -> int:
        with self._lock:
            return max(self.states, default=-1)

    def settle(self, timeout: float = 2.0) -> None:
        """Wait until the C.G. forces of every state arrived (or ``timeout`` s)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if self.states and set(self.states) <= set(self.forces):
                    return
            time.sleep(0.02)

    def close(self) -> None:
        import rclpy

        self._stop.set()
        self._thread.join(2.0)
        self.node.destroy_node()
        rclpy.try_shutdown()

    def arrays(self) -> dict[str, np.ndarray]:
        """Per-step arrays: every state received, and the forces of the control steps run.

        The last state is the final one (end of the scenario or |β| > 8°); the control steps are
        those before it, as in the in-process closed loop.
        """
        with self._lock:
            states = [self.states[k] for k in sorted(self.states)]
            final = states[-1].step if states else -1
            control = sorted(k for k in self.forces if k < final)
            forces = [self.forces[k] for k in control]
        names = ("vx", "vy", "yaw", "yaw_rate", "x", "y")
        return {
            "state_step": np.array([s.step for s in states], dtype=np.int64),
            "t": np.array([s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec for s in states]),
            "state": np.array([[getattr(s, f) for f in names] for s in states]).reshape(-1, 6),
            "wheel_torque": np.array([s.wheel_torque for s in states]).reshape(-1, 4),
            "beta": np.array([s.sideslip for s in states]),
            "terminated": np.array(bool(states) and states[-1].terminated),
            "step": np.array(control, dtype=np.int64),
            "desired": np.array([f.desired for f in forces]).reshape(-1, 3),
            "actual": np.array([f.actual for f in forces]).reshape(-1, 3),
            "error": np.array([f.error for f in forces]).reshape(-1, 3),
            "performance_index": np.array([f.performance_index for f in forces]),
            "w_df": np.array([f.w_df for f in forces]).reshape(-1, 4),
        }
