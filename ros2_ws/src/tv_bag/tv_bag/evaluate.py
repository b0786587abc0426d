"""SPEC §7 metrics of a run from its messages: the one function behind the recorder's ``summary``
metadata, ``tv bag eval`` and the live summary of ``tv launch``.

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
#: the metric keys of the summary, in the order ``tv launch`` prints them
SUMMARY_KEYS = ("control_steps", "lost_states", "max_abs_ex", "rms_ex", "rms_ey", "rms_emz",
                "max_abs_beta_deg", "terminated", "t_end", "mean_P", "max_abs_ey",
                "rms_yaw_rate_error", "n_steps")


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


def controller_array_for(vehicle: str = "paper", preset: str = "paper") -> np.ndarray:
    """The controller array ``c`` (τ_r, I_z, …) of the named parameter sets."""
    from tv_controller.params import controller_array, load_controller_params
    from tv_sim.params import load_params

    return controller_array(load_params(vehicle), load_controller_params(preset))


def controller_array_of(controller_parameters: dict) -> np.ndarray:
    """The controller array ``c`` of the ``vehicle`` and ``preset`` parameters a ``tv_controller``
    node ran with (``paper`` where absent)."""
    return controller_array_for(str(controller_parameters.get("vehicle", "paper")),
                                str(controller_parameters.get("preset", "paper")))


def summary_from_arrays(data: dict[str, np.ndarray], c: np.ndarray | None = None) -> dict:
    """``{control_steps, lost_states, <Metrics>}`` exactly as ``tv launch`` computes them."""
    from tv_controller.metrics import metrics_from_arrays

    c = controller_array_for() if c is None else c
    t_end = float(data["t"][-1]) if data["t"].size else float("nan")
    m = metrics_from_arrays(data["error"], data["desired_gz"], data["performance_index"],
                            data["beta"], bool(data["terminated"]), t_end, c)
    steps = data["state_step"]
    lost = int(steps[-1] + 1 - steps.size) if steps.size else 0
    return {"control_steps": int(data["step"].size), "lost_states": lost, **m.to_dict()}


def run_summary(run: RunCollector, c: np.ndarray | None = None) -> dict:
    """Summary of a collected run (see :func:`summary_from_arrays`)."""
    return summary_from_arrays(run.arrays(), c)


def evaluate_file(path: str, c: np.ndarray | None = None) -> dict:
    """Summary of one recording, with the run facts found in its ``parameters`` metadata."""
    from tv_bag import reader

    meta = reader.read_metadata(path)
    params = reader.recorded_parameters(meta)
    if c is None:
        c = controller_array_of(params.get("tv_controller", {}))
    run = reader.read_run(path, full=False)
    out: dict = {"path": str(path), **run_facts(params)}
    out.update(run_summary(run, c))
    return out


def run_facts(params: dict[str, dict]) -> dict:
    """mode / scenario / weights of a run from the recorded node parameters (where present)."""
    facts = {}
    sim, tuner = params.get("tv_sim", {}), params.get("tv_tuner", {})
    if "mode" in sim:
        facts["mode"] = sim["mode"]
    if "scenario" in sim:
        facts["scenario"] = sim["scenario"]
    if "mode" in tuner:
        facts["weights"] = tuner["mode"]
    return facts


def mean_summary(summaries: list[dict]) -> dict:
    """Mean of every numeric metric over runs (``terminated``: the fraction that terminated)."""
    out: dict = {"runs": len(summaries)}
    for key in SUMMARY_KEYS:
        vals = [s[key] for s in summaries if key in s]
        if not vals:
            continue
        arr = np.array(vals, dtype=np.float64)
        out[key] = float(np.mean(arr)) if np.all(np.isfinite(arr)) else float("nan")
    return out

