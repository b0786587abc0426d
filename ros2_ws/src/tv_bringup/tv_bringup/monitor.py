"""The launcher's in-process monitor node: what the graph publishes, per control step.

`Monitor.arrays` gives the run's per-step arrays with the keys of
`tv_bag.collector.RunCollector.arrays` (``full``) except ``desired_gz`` (the third column of
``desired``); ``tv launch --trace`` saves them.
"""

from __future__ import annotations

import threading
import time

import numpy as np


def _stamp(msg: object) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


class Monitor:
    """In-process node that records, per control step, what the graph publishes.

    It subscribes to ``/tv/vehicle_state`` only once the controller's C.G. forces publisher
    has matched its subscription: the sim starts on its subscriber count, so no C.G. force of
    the first steps can be missed.
    """

    def __init__(self, fifo_priority: int | None = None) -> None:
        """``fifo_priority`` (``tv launch --rt``): the monitor's thread, and the DDS threads it
        starts, run under SCHED_FIFO at this priority, so that the receipt times of the states
        (start-up, rate) stay true while FIFO nodes keep the normal processes waiting."""
        self.node = None
        self._fifo_priority = fifo_priority
        self.states: dict[int, object] = {}
        self.forces: dict[int, object] = {}
        # raw CDR as received; decoded after the run (`_decode`): a step costs this process
        # two list appends, not two Python deserialisations on the graph's CPUs
        self._raw: dict[str, list[bytes]] = {"states": [], "forces": []}
        self.first_state_at: float | None = None  # time.monotonic() of the first state's receipt
        self.last_state_at: float | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._ready = threading.Event()
        # rclpy's import, init and node creation (~0.2 s) run in the spin thread, so the
        # launcher starts the nodes meanwhile; the sim waits for this node's subscription
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _setup(self) -> None:
        import rclpy
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rclpy.signals import SignalHandlerOptions

        from tv_common import topics
        from tv_msgs.msg import CgForces, VehicleState

        self._types = {"states": VehicleState, "forces": CgForces}
        # the launcher handles SIGINT/SIGTERM itself and closes this node last
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("tv_launch_monitor")
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        sub = self.node.create_subscription
        forces = sub(CgForces, topics.CG_FORCES, self._raw["forces"].append, deep, raw=True)

        def subscribe_state_when_matched() -> None:
            if forces.get_publisher_count() > 0:  # the controller's forces reach us
                sub(VehicleState, topics.VEHICLE_STATE, self._on_state, deep, raw=True)
                self._gate.cancel()

        self._gate = self.node.create_timer(0.005, subscribe_state_when_matched)

    def _run(self) -> None:
        if self._fifo_priority is not None:
            import os

            try:  # this thread only (Linux: pid 0 is the calling thread); children inherit it
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self._fifo_priority))
            except OSError:
                pass
        try:
            self._setup()
        finally:
            self._ready.set()
        if self.node is not None:
            self._spin()

    def _on_state(self, data: bytes) -> None:
        now = time.monotonic()
        if self.first_state_at is None:
            self.first_state_at = now
        self.last_state_at = now
        self._raw["states"].append(data)

    def _decode(self) -> None:
        """Move the raw messages received so far into ``states``/``forces`` by step."""
        from rclpy.serialization import deserialize_message

        with self._lock:
            for key, store in (("states", self.states), ("forces", self.forces)):
                raw = self._raw[key]
                n = len(raw)  # appends go on in the spin thread: take what is there
                for data in raw[:n]:
                    msg = deserialize_message(data, self._types[key])
                    store[msg.step] = msg
                del raw[:n]

    def timing(self) -> dict[str, float]:
        """When step 0 arrived (``time.monotonic``) and the graph's rate as seen here: sim time
        between the first and the last state over the wall time between their receipts."""
        self._decode()
        with self._lock:
            steps = sorted(self.states)
            if not steps or self.first_state_at is None:
                return {}
            first, last = self.states[steps[0]], self.states[steps[-1]]
        sim = _stamp(last) - _stamp(first)
        wall = (self.last_state_at or 0.0) - self.first_state_at
        out = {"first_state_at": self.first_state_at, "first_step": float(steps[0])}
        if wall > 0.0 and sim > 0.0:
            out["x_real_time"] = sim / wall
        return out

    def _spin(self) -> None:
        from tv_common.ros_params import make_executor

        executor = make_executor()
        executor.add_node(self.node)
        while not self._stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    def last_step(self) -> int:
        self._decode()
        with self._lock:
            return max(self.states, default=-1)

    def settle(self, timeout: float = 2.0) -> None:
        """Wait until the C.G. forces of every state arrived (or ``timeout`` s)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self._decode()
            with self._lock:
                if self.states and set(self.states) <= set(self.forces):
                    return
            time.sleep(0.02)

    def close(self) -> None:
        import rclpy

        self._ready.wait(30.0)
        self._stop.set()
        self._thread.join(2.0)
        if self.node is not None:
            self.node.destroy_node()
        rclpy.try_shutdown()

    def arrays(self) -> dict[str, np.ndarray]:
        """Per-step arrays: every state received, and the forces of the control steps run.

        The last state is the final one (end of the scenario or |β| > 8°); the control steps are
        those before it, as in the in-process closed loop.
        """
        self._decode()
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
