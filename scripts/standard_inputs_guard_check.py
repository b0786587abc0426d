#!/usr/bin/env python3
"""A shipped policy on standard inputs, alone and behind its domain guard (both halves), against
the manual weights on the same inputs: the paper's 13 distinct test conditions, in-process
(`StandardInputLoop`, which the standard-input graph equals bit for bit), the policy behind the
sideslip shield where the preset deploys it so (envelope). Reported, not chosen on.

The guard is the policy's shipped ``.guard.json`` (boxes calibrated on tyre-force runs; with
``--standard-boxes`` calibrated the same way on standard-input runs instead, what ``tv guard
--inputs standard`` writes). Its tuner half (`GuardedTuner`) replaces agent periods, its
controller half (`set_in_period_guard`) control steps: what ``tv launch --inputs standard
--weights policy --domain-guard`` deploys. Then the guard rule on these inputs: the wins (max
|e_x|, max |β|, RMS e_y each ≤ manual's on the same inputs, no spin) on the 40 in-distribution
validation conditions (the standard and the low-μ set), alone and behind the guard.

Usage: ``python scripts/standard_inputs_guard_check.py --controller-params paper
[--policy P.pt] [--json docs/study/standard_inputs_guard_paper.json]``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sideslip_shield_study import condition_sets

from tv_common.units import kmh_to_mps
from tv_controller.params import load_controller_params
from tv_controller.sideslip_shield import shield_flag
from tv_controller.standard_loop import StandardInputLoop
from tv_rl_tuner.domain_guard import (
    GuardBoxes,
    calibrate_for_policy,
    guard_as_deployed,
    guard_path,
)
from tv_rl_tuner.evaluation.evaluate import make_grid, versus_manual
from tv_rl_tuner.shipped import shipped_policy
from tv_rl_tuner.tuners import DeployedPolicyTuner, schedule


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--controller-params", default="paper")
    ap.add_argument("--policy", type=Path, default=None, help="default: the preset's shipped one")
    ap.add_argument("--standard-boxes", action="store_true",
                    help="calibrate the boxes on standard-input runs of the training distribution "
                         "(as tv guard does on tyre forces) instead of the shipped file")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    path = args.policy or shipped_policy(args.controller_params)
    if not args.standard_boxes and not guard_path(path).is_file():
        ap.error(f"no guard file next to {path} ({guard_path(path)}): run tv guard first")
    policy = DeployedPolicyTuner.from_checkpoint(path)
    cp = load_controller_params(args.controller_params)
    if args.standard_boxes:
        boxes = calibrate_for_policy(path, policy, cp, args.controller_params, inputs="standard")
    else:
        boxes = GuardBoxes.load(guard_path(path))
    plain = StandardInputLoop(controller_params=cp)  # the manual weights
    shield = shield_flag(None, args.controller_params)  # the policy as deployed (envelope: on)
    alone_loop = StandardInputLoop(controller_params=cp)
    alone_loop.set_sideslip_shield(shield)
    guarded = StandardInputLoop(controller_params=cp)
    guarded.set_sideslip_shield(shield)
    rows = []
    for cond in make_grid("paper").conditions():
        if cond.scenario != "paper" or any(r["key"] == cond.key for r in rows):
            continue
        v0 = kmh_to_mps(cond.v0_kmh)
        _, manual = plain.run(cond.mu, v0, "paper")
        _, alone = alone_loop.run(cond.mu, v0, "paper", w_df=schedule(policy))
        tuner = guard_as_deployed(guarded, policy, boxes)
        _, behind = guarded.run(cond.mu, v0, "paper", w_df=schedule(tuner))
        rows.append({"key": cond.key, "mu": cond.mu, "v0_kmh": cond.v0_kmh,
                     "manual_max_abs_ex": manual.max_abs_ex, "policy_max_abs_ex": alone.max_abs_ex,
                     "guarded_max_abs_ex": behind.max_abs_ex,
                     "guarded_dbeta_deg": behind.max_abs_beta_deg - manual.max_abs_beta_deg,
                     "periods_replaced": tuner.replaced, "steps_replaced": guarded.guard_steps})
        r = rows[-1]
        print(f"μ {cond.mu:<4} {cond.v0_kmh:5.0f} km/h  max|e_x| manual {manual.max_abs_ex:7.1f}"
              f"  policy {alone.max_abs_ex:7.1f}  guarded {behind.max_abs_ex:7.1f} N "
              f"({r['periods_replaced']} periods, {r['steps_replaced']} steps manual)")
    alone_worse = sum(r["policy_max_abs_ex"] > r["manual_max_abs_ex"] for r in rows)
    guarded_worse = sum(r["guarded_max_abs_ex"] > r["manual_max_abs_ex"] for r in rows)
    print(f"above manual's max|e_x| on standard inputs: policy alone {alone_worse} of {len(rows)},"
          f" behind the guard {guarded_worse} of {len(rows)}")
    # the guard rule, on these inputs: does the guard cost a win on the 40 in-distribution
    # validation conditions (the standard and the low-μ set)?
    validation = {}
    for name, conds in condition_sets().items():
        manual = [plain.run(c.mu, kmh_to_mps(c.v0_kmh), c.scenario)[1] for c in conds]
        tuner = guard_as_deployed(guarded, policy, boxes)
        validation[name] = {
            "wins_alone": sum(r["win"] for r in versus_manual(alone_loop, policy, conds, manual)),
            "wins_guarded": sum(r["win"] for r in versus_manual(guarded, tuner, conds, manual)),
            "periods_replaced": tuner.replaced, "periods": tuner.periods}
    alone = sum(v["wins_alone"] for v in validation.values())
    behind = sum(v["wins_guarded"] for v in validation.values())
    print(f"validation (40 conditions, standard inputs): {alone} wins alone, {behind} behind the "
          f"guard ({sum(v['periods_replaced'] for v in validation.values())} periods manual)")
    if args.json is not None:
        args.json.write_text(json.dumps(
            {"policy": str(path), "controller_params": args.controller_params,
             "sideslip_shield": shield, "validation": validation,
             "boxes": "standard-input runs" if args.standard_boxes else str(guard_path(path)),
             "rows": rows,
             "policy_worse": alone_worse, "guarded_worse": guarded_worse}, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
