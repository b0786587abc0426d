"""The shipped GA results (`tv_rl_tuner/policies/ga_<preset>.json`) are what their record says:
the W_df that `scripts/ga_study.py` chose on the validation conditions, with the validation line
it was chosen by — recomputed here from closed-loop runs of that W_df and of the manual one."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_rl_tuner.evaluation.evaluate import validation_conditions
from tv_rl_tuner.shipped import shipped_ga
from tv_rl_tuner.tuners import load_ga_result


@pytest.mark.parametrize("preset", ["envelope", "paper"])
def test_shipped_ga_validation_record_recomputes(preset: str) -> None:
    path = shipped_ga(preset)
    assert path is not None
    data = json.loads(path.read_text())
    assert data["objective"] == "relative"
    assert data["settings"]["controller_params"] == preset
    assert data["settings"]["seed"] == data["validation"]["seed"]
    w = load_ga_result(path).w_df
    np.testing.assert_array_equal(w, data["best_w_df"])
    loop = ClosedLoop(controller_params=load_controller_params(preset))
    wins, ratios = 0, []
    for cond in validation_conditions():
        v0 = kmh_to_mps(cond.v0_kmh)
        _, ga = loop.run(cond.mu, v0, cond.scenario, w_df=w)
        _, manual = loop.run(cond.mu, v0, cond.scenario)
        ratios.append(ga.max_abs_ex / manual.max_abs_ex)
        # a win without a trade: e_x, β and RMS e_y each ≤ manual, no spin
        wins += bool(ga.max_abs_ex <= manual.max_abs_ex
                     and ga.max_abs_beta_deg <= manual.max_abs_beta_deg
                     and ga.rms_ey <= manual.rms_ey and not ga.terminated)
    record = data["validation"]["validation"]
    assert record["n"] == len(ratios) == 20
    assert wins == record["wins"]
    assert np.mean(ratios) == pytest.approx(record["mean_ex_ratio"], rel=1e-9)
