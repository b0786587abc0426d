"""The shipped paper-preset policy (`tv_rl_tuner/policies/ddpg_paper.pt`) is what its record says:
the line `scripts/ship_rank.py` chose it by (shipping rule v4: the worst max |e_x| ratio to manual
over the 40 in-distribution validation conditions, on tyre forces and on standard inputs, at most
1; then the wins on both inputs), recomputed here from closed-loop runs of the policy and of the
manual weights on both inputs."""

from __future__ import annotations

import json

import pytest

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_controller.standard_loop import StandardInputLoop
from tv_rl_tuner.evaluation.evaluate import EvalCondition, validation_conditions, versus_manual
from tv_rl_tuner.shipped import shipped_policy
from tv_rl_tuner.training.returns import evaluation_conditions
from tv_rl_tuner.tuners import PolicyTuner

#: the low-μ validation set as the rule files define it (20 draws, seed 777)
LOW_MU = [EvalCondition(mu, v0) for mu, v0 in
          evaluation_conditions(20, 777, (0.40, 0.45), (80.0, 130.0))]


def test_shipped_paper_policy_record_recomputes_on_both_inputs() -> None:
    path = shipped_policy("paper")
    meta = json.loads(path.with_suffix(".json").read_text())
    rank = meta["rank"]
    assert "shipping_bounded_worst_rule" in meta["chosen_by"]
    assert rank["place"] == 1
    cp = load_controller_params("paper")
    tuner = PolicyTuner.from_checkpoint(path)
    worst, both_wins = [], 0
    for name, conds in (("validation", validation_conditions()), ("validation_low_mu", LOW_MU)):
        per_inputs = []
        for loop in (ClosedLoop(controller_params=cp), StandardInputLoop(controller_params=cp)):
            manual = [loop.run(c.mu, kmh_to_mps(c.v0_kmh), c.scenario)[1] for c in conds]
            per_inputs.append(versus_manual(loop, tuner, conds, manual))
        tyre, std = per_inputs
        record = rank[name]
        assert sum(r["win"] for r in tyre) == record["wins"]
        assert max(r["ex_ratio"] for r in tyre) == pytest.approx(record["worst_ex_ratio"],
                                                                 rel=1e-9)
        assert max(r["ex_ratio"] for r in std) == pytest.approx(
            record["standard_inputs"]["worst_ex_ratio"], rel=1e-9)
        won = sum(a["win"] and b["win"] for a, b in zip(tyre, std, strict=True))
        assert won == record["standard_inputs"]["wins_on_both"]
        both_wins += won
        worst += [r["ex_ratio"] for r in tyre + std]
    assert both_wins == rank["wins"]
    # the rule's bound: no in-distribution validation condition above manual's max |e_x|
    assert max(worst) == pytest.approx(rank["worst_ex_ratio"], rel=1e-9)
    assert max(worst) <= 1.0
