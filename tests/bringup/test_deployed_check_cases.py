"""`scripts/deployed_check.py` launches each held-out manoeuvre with ``tv launch`` options: the
sim node must then run the manoeuvre, μ, speed and duration that `handling.run_case` runs
in-process (`ood_validation`'s cases), or the graph measurement would be of another case. The
options go through tv launch's own parser and `build_children` to the sim node's parameters,
and `scenario_from_parameters` builds what the node runs. No ROS."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from tv_bringup.commands.launch import add_arguments
from tv_bringup.supervisor import build_children
from tv_rl_tuner.evaluation.handling import Case, _manoeuvre, steering_calibration
from tv_sim.manoeuvres import scenario_from_parameters
from tv_sim.params import load_params

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))

from deployed_check import launch_options  # noqa: E402  (a script module)
from ood_validation import gentle_held_out_cases, held_out_cases  # noqa: E402
from ship_rank import fresh_ood_cases  # noqa: E402


def test_launched_cases_are_the_in_process_cases() -> None:
    vp = load_params("paper")
    cal = steering_calibration(vp)
    cases = held_out_cases(cal) + gentle_held_out_cases(cal) + fresh_ood_cases() + [
        Case("paper", 0.45, 110.0), Case("ood", 0.3, 80.0)]
    t = np.linspace(0.0, 5.0, 501)
    for case in cases:
        parser = argparse.ArgumentParser()
        add_arguments(parser)
        args = parser.parse_args(["--weights", "manual", *launch_options(case, vp.steering_ratio)])
        sim = next(c for c in build_children(args, Path("/tmp")) if c.name == "sim")
        scenario = scenario_from_parameters(sim.parameters)
        man, duration = _manoeuvre(case, vp)
        assert scenario.mu == case.mu and scenario.v0_kmh == case.v0_kmh, case
        if duration is not None:
            assert scenario.duration == duration, case
            np.testing.assert_array_equal(scenario.manoeuvre.sample(t)[0], man.sample(t)[0])
            np.testing.assert_array_equal(scenario.manoeuvre.sample(t)[1], man.sample(t)[1])
        else:  # the scenario presets: their own manoeuvre and duration
            assert scenario.name == case.kind
        assert np.ptp(scenario.manoeuvre.sample(t)[0]) > 0.0  # the driver steers
