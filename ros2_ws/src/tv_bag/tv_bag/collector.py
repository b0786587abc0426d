"""Per-step data of one run from its messages (`RunCollector`): what the recorder's summary, ``tv
bag eval``, ``tv bag dataset`` and the reader keep of a run.

:class:`RunCollector` takes decoded messages (rclpy messages in the recorder, ``mcap_ros2``
objects when reading a file: both have the same attributes) and keeps, per control step, what the
metrics and the offline dataset need. :meth:`RunCollector.arrays` builds the same per-step arrays
as ``tv_bringup.monitor.Monitor.arrays``: every state received (the last one is the final state),
and the C.G. forces of the control steps run, i.e. the steps before the final state.
"""

from __future__ import annotations

import numpy as np

from tv_common import topics

STATE_FIELDS = ("vx", "vy", "yaw", "yaw_rate", "x", "y")
#: recorded topics the collector uses
TOPICS = (topics.VEHICLE_STATE, topics.CG_FORCES, topics.DRIVER_INPUT, topics.WHEEL_TORQUES,
          topics.W_DF)
def _stamp(msg: object) -> float:
    st = msg.header.stamp
    return st.sec + 1e-9 * st.nanosec


class RunCollector:
    """Per-step data of one run. ``full=False`` keeps only what the summary needs (the recorder
    keeps a long run's data in memory this way: 64 bytes per control step)."""

    def __init__(self, full: bool = True) -> None:
        self.full = full
        self.states: dict[int, tuple] = {}
        self.forces: dict[int, tuple] = {}
        self.inputs: dict[int, tuple] = {}
        self.torques: dict[int, tuple] = {}
        self.weights: list[tuple] = []

    def add(self, topic: str, msg: object) -> None:
        """Take one decoded message of ``topic`` (other topics are ignored)."""
        if topic == topics.VEHICLE_STATE:
            self.add_state(msg)
        elif topic == topics.CG_FORCES:
            self.add_forces(msg)
        elif self.full and topic == topics.DRIVER_INPUT:
            self.inputs[int(msg.step)] = (float(msg.steering_angle), tuple(msg.drive_torque))
        elif self.full and topic == topics.WHEEL_TORQUES:
            self.torques[int(msg.step)] = (tuple(msg.torque), tuple(msg.correction))
        elif self.full and topic == topics.W_DF:
            self.weights.append((int(msg.step), tuple(msg.w_df), str(msg.source)))

    def add_state(self, msg: object) -> None:
        row: tuple = (_stamp(msg), float(msg.sideslip), bool(msg.terminated))
        if self.full:
            row += (tuple(float(getattr(msg, f)) for f in STATE_FIELDS), tuple(msg.wheel_torque),
                    tuple(msg.tire_fx), tuple(msg.tire_fy), float(msg.steering_angle),
                    float(msg.mu))
        self.states[int(msg.step)] = row

    def add_forces(self, msg: object) -> None:
        row: tuple = (tuple(msg.error), float(msg.desired[2]), float(msg.performance_index))
        if self.full:
            row += (tuple(msg.desired), tuple(msg.actual), tuple(msg.w_df))
        self.forces[int(msg.step)] = row

    # ------------------------------------------------------------------ arrays
    @property
    def final_step(self) -> int:
        return max(self.states, default=-1)

    def control_steps(self) -> list[int]:
        """Steps with C.G. forces before the final state (the control steps run)."""
        final = self.final_step
        return sorted(k for k in self.forces if k < final)

    def arrays(self) -> dict[str, np.ndarray]:
        """Per-step arrays with the keys of ``Monitor.arrays`` (``full``) or the summary's."""
        skeys = sorted(self.states)
        states = [self.states[k] for k in skeys]
        control = self.control_steps()
        forces = [self.forces[k] for k in control]
        out = {
            "state_step": np.array(skeys, dtype=np.int64),
            "t": np.array([s[0] for s in states], dtype=np.float64),
            "beta": np.array([s[1] for s in states], dtype=np.float64),
            "terminated": np.array(bool(states) and states[-1][2]),
            "step": np.array(control, dtype=np.int64),
            "error": np.array([f[0] for f in forces], dtype=np.float64).reshape(-1, 3),
            "desired_gz": np.array([f[1] for f in forces], dtype=np.float64),
            "performance_index": np.array([f[2] for f in forces], dtype=np.float64),
        }
        if self.full:
            out.update({
                "state": np.array([s[3] for s in states], dtype=np.float64).reshape(-1, 6),
                "wheel_torque": np.array([s[4] for s in states], dtype=np.float64).reshape(-1, 4),
                "desired": np.array([f[3] for f in forces], dtype=np.float64).reshape(-1, 3),
                "actual": np.array([f[4] for f in forces], dtype=np.float64).reshape(-1, 3),
                "w_df": np.array([f[5] for f in forces], dtype=np.float64).reshape(-1, 4),
            })
        return out
