"""``tv launch``'s comparison (`tv_bringup.comparison`): the in-process baselines are the same
scenario as the nodes run, the ratios and the table follow, and the run's picture is written."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from tv_bringup import comparison


def _children(sim: dict, ctrl: dict | None = None) -> list[SimpleNamespace]:
    return [SimpleNamespace(name="sim", parameters={"scenario": "paper", **sim}),
            SimpleNamespace(name="controller", parameters=ctrl or {})]


def _monitor_data(trace) -> dict[str, np.ndarray]:
    """What `tv_bringup.monitor.Monitor.arrays` holds for a run equal to ``trace``."""
    k = len(trace)
    return {
        "state_step": np.arange(k + 1), "t": np.append(trace.t, trace.t_end),
        "state": np.vstack([trace.state[:, :6], trace.x_final[:6]]),
        "wheel_torque": np.vstack([trace.torque, trace.torque[-1]]),
        "beta": np.append(trace.beta, math.atan2(trace.x_final[1], trace.x_final[0])),
        "terminated": np.array(trace.terminated), "step": np.arange(k),
        "desired": trace.desired, "actual": trace.actual, "error": trace.error,
        "performance_index": trace.P, "w_df": trace.w_df,
    }


def test_baselines_are_the_sims_scenario_and_ratios_follow(tmp_path: Path) -> None:
    from tv_controller.closed_loop import ClosedLoop
    from tv_controller.params import controller_array, load_controller_params
    from tv_sim.params import load_params

    setup = comparison.prepare(_children({"mu": 0.5, "v0_kmh": 90.0, "duration": 4.0}))
    sc = setup["scenario"]
    assert (sc.name, sc.mu, sc.v0_kmh, sc.duration) == ("paper", 0.5, 90.0, 4.0)
    runs = comparison.run_baselines(setup)
    assert set(runs) == {"manual", "no_tv"}
    _, reference = ClosedLoop().run(0.5, 90.0 / 3.6, "paper", duration=4.0)
    assert runs["manual"][1] == reference.to_dict()  # bit for bit
    _, no_tv = ClosedLoop(tv_enabled=False).run(0.5, 90.0 / 3.6, "paper", duration=4.0)
    assert runs["no_tv"][1] == no_tv.to_dict()

    run = dict(runs["manual"][1])  # a graph run equal to the manual baseline: ratios 1
    doc = comparison.comparison(run, runs, setup)
    assert doc["ratio_to_manual"]["max_abs_ex"] == 1.0
    assert doc["ratio_to_no_tv"]["rms_emz"] == pytest.approx(
        run["rms_emz"] / runs["no_tv"][1]["rms_emz"])
    assert (doc["vehicle"], doc["preset"]) == ("paper", "paper")
    text = comparison.format_comparison(run, doc)
    assert "run/manual" in text and "run/no TV" in text and "max |e_x|" in text
    assert "1.000" in text.splitlines()[3]

    c = controller_array(load_params("paper"), load_controller_params("paper"))
    png = comparison.plot_run(_monitor_data(runs["manual"][0]), c, runs, tmp_path / "run.png",
                              "test")
    assert png.stat().st_size > 20_000


def test_manoeuvre_override_and_bad_parameters() -> None:
    setup = comparison.prepare(_children({"manoeuvre": "step_steer",
                                          "manoeuvre_args": "amplitude_deg=30"}))
    assert setup["scenario"].manoeuvre.sample(np.array([5.0]))[0].item() != 0.0
    with pytest.raises(ValueError, match="nosuch"):
        comparison.prepare(_children({"scenario": "nosuch"}))
    with pytest.raises(ValueError, match="manoeuvre_args needs manoeuvre"):
        comparison.prepare(_children({"manoeuvre_args": "amplitude_deg=30"}))
    with pytest.raises(FileNotFoundError):
        comparison.prepare(_children({}, {"preset": "nosuch"}))
