#!/usr/bin/env python3
"""Should the domain guard's controller half hold the manual weights after it trips? (issue 13:
"no worse than manual on max |e_x| outside the training distribution"; the rule:
docs/study/guard_hold_rule.txt, written before this ran)

Variants: the shipped guard file's boxes with a hold of H agent periods (`GuardBoxes.hold`:
after a period in which the controller half tripped, the next H periods run on the manual W_df
too). The shipped policy runs as deployed: behind both halves of the guard and, where its preset
has it by default (`envelope`), the sideslip shield (`steer_box_check.measure_deployed`).
Measured on the standard and low-μ validation sets (wins against manual) and on the 14 held-out
manoeuvres of `ood_validation.py` (max |e_x| ratio to manual, cases above manual, spins where
manual completes), then decided by the rule (printed and in the JSON). ``--fresh`` measures
shipping rule v5's 24 fresh manoeuvres as well: reported after the decision, never chosen on.

Usage: ``python scripts/guard_hold_check.py [--controller-params envelope] [--holds 0,1,2]
[--inputs standard] [--fresh] [--json P]``
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

from ood_validation import gentle_held_out_cases, held_out_cases, ratios_to_manual
from sideslip_shield_study import condition_sets
from steer_box_check import measure_deployed, report
from tqdm import tqdm

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_controller.sideslip_shield import shield_by_default
from tv_controller.standard_loop import StandardInputLoop
from tv_rl_tuner.domain_guard import (
    GUARD_INPUTS,
    GuardBoxes,
    deployed_guard_path,
    guard_as_deployed,
)
from tv_rl_tuner.evaluation.handling import run_case, steering_calibration
from tv_rl_tuner.shipped import shipped_policy
from tv_rl_tuner.tuners import DeployedPolicyTuner
from tv_sim.params import load_params


def decide(rows: list[dict]) -> int:
    """The rule's choice of hold: among the rows with H > 0 that lose no validation win against
    H = 0, have strictly fewer held-out cases above manual and no more spins, the fewest cases
    above manual, then the lowest median ratio, then the smaller H; none: 0."""
    base = next(r for r in rows if r["hold"] == 0)
    ok = [r for r in rows if r["hold"] > 0
          and r["validation_wins"] >= base["validation_wins"]
          and r["held_out_above_manual"] < base["held_out_above_manual"]
          and r["held_out_spins_where_manual_completes"]
          <= base["held_out_spins_where_manual_completes"]]
    if not ok:
        return 0
    return min(ok, key=lambda r: (r["held_out_above_manual"], r["held_out_median_ratio"],
                                  r["hold"]))["hold"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--controller-params", default="envelope", help="the preset (its shipped "
                    "policy and guard file)")
    ap.add_argument("--holds", default="0,1,2", help="holds to measure (agent periods)")
    ap.add_argument("--inputs", choices=GUARD_INPUTS, default="vehicle_state")
    ap.add_argument("--fresh", action="store_true", help="also the 24 fresh manoeuvres "
                    "(reported, not chosen on)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    holds = [int(h) for h in args.holds.split(",")]
    if 0 not in holds:
        ap.error("--holds must include 0 (the rule compares against it)")
    loop_class = StandardInputLoop if args.inputs == "standard" else ClosedLoop
    preset = args.controller_params
    path = shipped_policy(preset)
    policy = DeployedPolicyTuner.from_checkpoint(path)
    cp = load_controller_params(preset)
    shield = shield_by_default(preset)
    boxes = GuardBoxes.load(deployed_guard_path(path, args.inputs))
    vp = load_params("paper")
    cal = steering_calibration(vp)
    cases = held_out_cases(cal) + gentle_held_out_cases(cal)
    plain = loop_class(vp, cp)
    manual = [run_case(c, "manual", plain, vp).metrics for c in cases]
    manual_sets = {name: [plain.run(c.mu, kmh_to_mps(c.v0_kmh), c.scenario)[1] for c in conds]
                   for name, conds in condition_sets().items()}
    fresh = []
    if args.fresh:
        from ship_rank import fresh_ood_cases
        fresh = fresh_ood_cases()
        manual_fresh = [run_case(c, "manual", plain, vp).metrics for c in fresh]
    rows = []
    for hold in tqdm(holds, desc="holds", unit="hold"):
        held = boxes.with_hold(hold)
        row = {"hold": hold, **measure_deployed(loop_class(vp, cp), vp, shield, policy, held,
                                                cases, manual, manual_sets)}
        if fresh:
            loop = loop_class(vp, cp)
            loop.set_sideslip_shield(shield)
            ratios, spins = ratios_to_manual(fresh, manual_fresh, loop, vp,
                                             guard_as_deployed(loop, policy, held))
            row["fresh"] = {"ex_ratio": ratios, "above_manual": sum(r > 1.0 + 1e-9
                                                                    for r in ratios),
                            "median_ratio": statistics.median(ratios), "worst": max(ratios),
                            "spins_where_manual_completes": spins}
        rows.append(row)
        report(f"hold {hold}", row, len(cases))
        if fresh:
            f = row["fresh"]
            tqdm.write(f"  fresh: above manual {f['above_manual']}/{len(fresh)}, worst "
                       f"{f['worst']:.4f}, spins {f['spins_where_manual_completes']}")
    chosen = decide(rows)
    print(f"rule docs/study/guard_hold_rule.txt: hold {chosen} for {preset}")
    if args.json is not None:
        args.json.write_text(json.dumps(
            {"policy": str(path), "controller_params": preset, "inputs": args.inputs,
             "sideslip_shield": shield, "rule": "docs/study/guard_hold_rule.txt",
             "chosen_hold": chosen, "cases": [c.__dict__ for c in cases],
             "fresh_cases": [c.__dict__ for c in fresh], "variants": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
