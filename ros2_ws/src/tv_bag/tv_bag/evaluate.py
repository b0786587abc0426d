"""SPEC §7 metrics of a run from its messages: the one function behind the recorder's ``summary``
metadata, ``tv bag eval`` and the live summary of ``tv launch``, on the per-step data of
`tv_bag.collector.RunCollector`.
"""

from __future__ import annotations

import numpy as np

from tv_bag.collector import RunCollector

#: the metric keys of the summary, in the order ``tv launch`` prints them
SUMMARY_KEYS = ("control_steps", "lost_states", "max_abs_ex", "rms_ex", "rms_ey", "rms_emz",
                "max_abs_beta_deg", "terminated", "t_end", "mean_P", "max_abs_ey",
                "rms_yaw_rate_error", "n_steps")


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

