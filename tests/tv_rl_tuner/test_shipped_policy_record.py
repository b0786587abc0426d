"""The shipped paper-preset policy (`tv_rl_tuner/policies/ddpg_paper.pt`) is what its record says:
the line `scripts/ship_rank.py` chose it by (shipping rule v5 or v6: v4's bound, the worst max
|e_x| ratio to manual over the validation conditions the rule reads — two sets for v5, four for
v6 — on tyre forces and on standard inputs, at most 1; then no spin and no case above manual on
the fresh out-of-distribution manoeuvres behind its guard; then the wins on both inputs),
recomputed here from closed-loop runs of the policy and of the manual weights."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_controller.standard_loop import StandardInputLoop
from tv_rl_tuner.domain_guard import GuardBoxes, guard_as_deployed, guard_path
from tv_rl_tuner.evaluation.evaluate import EvalCondition, validation_conditions, versus_manual
from tv_rl_tuner.evaluation.handling import Case, run_case
from tv_rl_tuner.shipped import shipped_policy
from tv_rl_tuner.training.returns import evaluation_conditions
from tv_rl_tuner.tuners import DeployedPolicyTuner, PolicyTuner
from tv_sim.params import load_params

#: rule v5's ranking file: the fresh out-of-distribution cases it drew
FRESH_OOD = Path(__file__).resolve().parents[2] / "docs/study/shipping_paper_fresh_ood.json"


def drawn(seed: int, mu_range: tuple[float, float], v0_range: tuple[float, float]) -> list:
    """A validation set as the rule files define it: 20 draws of (μ, v0 km/h)."""
    return [EvalCondition(mu, v0) for mu, v0 in evaluation_conditions(20, seed, mu_range,
                                                                      v0_range)]


#: the validation sets by the names the ranking records them under (the rule files' seeds)
SETS = {"validation": validation_conditions,
        "validation_low_mu": lambda: drawn(777, (0.40, 0.45), (80.0, 130.0)),
        "validation_high_mu": lambda: drawn(778, (0.60, 0.70), (80.0, 130.0)),
        "validation_low_speed": lambda: drawn(779, (0.40, 0.60), (70.0, 80.0))}


def test_shipped_paper_policy_record_recomputes_on_both_inputs() -> None:
    path = shipped_policy("paper")
    meta = json.loads(path.with_suffix(".json").read_text())
    rank = meta["rank"]
    rule_sets = {"shipping_fresh_ood_rule": ["validation", "validation_low_mu"],
                 "shipping_all_sets_rule": list(SETS)}
    names = next((v for k, v in rule_sets.items() if k in meta["chosen_by"]), None)
    assert names is not None, f"chosen by a rule this test does not know: {meta['chosen_by']}"
    assert rank["place"] == 1
    assert [k for k in SETS if k in rank] == names
    cp = load_controller_params("paper")
    tuner = PolicyTuner.from_checkpoint(path)
    worst, both_wins = [], 0
    for name in names:
        conds = SETS[name]()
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


def test_shipped_paper_policy_fresh_ood_record_recomputes_behind_its_shipped_guard() -> None:
    """Rule v5's out-of-distribution line of the shipped policy on tyre forces: behind both
    halves of the guard file it ships with (the boxes the rule calibrated), its max |e_x| ratio
    to manual on each of the fresh cases, none above manual and no spin where manual completes."""
    path = shipped_policy("paper")
    record = json.loads(path.with_suffix(".json").read_text())["rank"]["fresh_ood"]
    cases = [Case(**c) for c in json.loads(FRESH_OOD.read_text())["fresh_ood"]["cases"]]
    vp, cp = load_params("paper"), load_controller_params("paper")
    loop, plain = ClosedLoop(vp, cp), ClosedLoop(vp, cp)
    guarded = guard_as_deployed(loop, DeployedPolicyTuner.from_checkpoint(path),
                                GuardBoxes.load(guard_path(path)))
    ratios, spins = [], 0
    for case in cases:
        policy, manual = run_case(case, "DDPG", loop, vp, guarded).metrics, \
            run_case(case, "manual", plain, vp).metrics
        ratios.append(policy["max_abs_ex"] / manual["max_abs_ex"])
        spins += int(bool(policy["terminated"]) and not manual["terminated"])
    assert ratios == pytest.approx(record["vehicle_state"]["ex_ratios"], rel=1e-9)
    assert spins == record["vehicle_state"]["spins"] == 0
    assert max(ratios) <= 1.0 + 1e-9 and record["above_manual"] == 0
