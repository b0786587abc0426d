#!/usr/bin/env python3
"""Would a domain guard make a policy safe outside its training distribution? (issue 13: "no
worse than manual on max |e_x| outside the training distribution")

The guard (`tv_rl_tuner.domain_guard`): the policy acts only while its observation lies inside the
box of the observations it meets on its own training distribution (per entry e_x, e_y, e_Mz,
vx, vy, r: min … max over greedy runs on ``--calibration`` draws, widened by ``margin`` × the
span); outside, the tuner sends the manual W_df. Its second half, in the controller, does the
same at every control step with the box of the steps the policy meets: from the first step of
an agent period outside it, that period runs on the manual W_df. Measured on the held-out
manoeuvres of `ood_validation.py` (never the handling suite) and the 20 validation conditions
(never the test table), for the tuner's half alone ("period") and both ("period+step"): the max
|e_x| ratio to manual with and without the guard, and the share of agent periods / control steps
it replaced. This measurement chose the default margin (`domain_guard.DEFAULT_MARGIN`) and the
in-period half.

Usage: ``python scripts/domain_guard_check.py POLICY.pt [--controller-params envelope]
[--margins 0,0.1,0.25] [--json P]``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from ood_validation import held_out_cases

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_rl_tuner.domain_guard import (
    GUARDED,
    GuardedTuner,
    calibrate_for_policy,
    guard_as_deployed,
)
from tv_rl_tuner.evaluation.evaluate import beats_manual, validation_conditions
from tv_rl_tuner.evaluation.handling import run_case, steering_calibration
from tv_rl_tuner.tuners import DeployedPolicyTuner, schedule
from tv_sim.params import load_params


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("policy", type=Path)
    ap.add_argument("--margins", default="0,0.1,0.25")
    ap.add_argument("--calibration", type=int, default=200, help="training-distribution runs")
    ap.add_argument("--controller-params", default="envelope", help="the policy's preset")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    policy = DeployedPolicyTuner.from_checkpoint(args.policy)
    cp = load_controller_params(args.controller_params)
    loop = ClosedLoop(controller_params=cp)
    tight = calibrate_for_policy(args.policy, policy, cp, margin=0.0, runs=args.calibration)
    vp = load_params("paper")
    cases = held_out_cases(steering_calibration(vp))
    manual_cases = [run_case(c, "manual", loop, vp).metrics["max_abs_ex"] for c in cases]
    raw_cases = [run_case(c, "DDPG", loop, vp, policy).metrics["max_abs_ex"] for c in cases]
    conds = validation_conditions()
    manual_val = [loop.run(c.mu, kmh_to_mps(c.v0_kmh), "paper")[1] for c in conds]
    out = {"policy": str(args.policy), "controller_params": args.controller_params,
           "entries": list(GUARDED),
           "box_low": list(tight.period.low), "box_high": list(tight.period.high),
           "step_box_low": list(tight.step.low), "step_box_high": list(tight.step.high),
           "held_out_raw_ex_ratio": [r / m for r, m in zip(raw_cases, manual_cases, strict=True)],
           "margins": []}
    for margin in (float(m) for m in args.margins.split(",")):
        boxes = tight.widened(margin)
        for halves in ("period", "period+step"):
            gloop = ClosedLoop(controller_params=cp)
            guard = (guard_as_deployed(gloop, policy, boxes) if halves == "period+step"
                     else GuardedTuner(policy, boxes.period, cp.w_df_manual))
            ratios, steps, n_steps = [], 0, 0
            for c, m in zip(cases, manual_cases, strict=True):
                r = run_case(c, "DDPG", gloop, vp, guard)
                ratios.append(r.metrics["max_abs_ex"] / m)
                steps, n_steps = steps + gloop.guard_steps, n_steps + len(r.trace.data)
            replaced_held_out = guard.replaced / guard.periods
            held_out_steps = steps / n_steps
            guard.periods = guard.replaced = 0
            wins, val_ratio, steps, n_steps = 0, [], 0, 0
            for c, m in zip(conds, manual_val, strict=True):
                tr, r = gloop.run(c.mu, kmh_to_mps(c.v0_kmh), "paper",
                                  w_df=schedule(guard))
                steps, n_steps = steps + gloop.guard_steps, n_steps + len(tr.data)
                val_ratio.append(r.max_abs_ex / m.max_abs_ex)
                wins += beats_manual(r, m)
            row = {"margin": margin, "guard": halves, "held_out_ex_ratio": ratios,
                   "held_out_periods_replaced": replaced_held_out,
                   "held_out_steps_replaced": held_out_steps, "validation_wins": wins,
                   "validation_mean_ex_ratio": float(np.mean(val_ratio)),
                   "validation_periods_replaced": guard.replaced / guard.periods,
                   "validation_steps_replaced": steps / n_steps}
            out["margins"].append(row)
            print(f"margin {margin}, {halves}: held-out max|e_x| ratio "
                  f"{np.round(ratios, 4).tolist()} (unguarded "
                  f"{np.round(out['held_out_raw_ex_ratio'], 3).tolist()}), {replaced_held_out:.0%} "
                  f"of its periods and {held_out_steps:.0%} of its steps manual; validation "
                  f"{wins}/20 wins, mean ratio {np.mean(val_ratio):.3f}, "
                  f"{row['validation_periods_replaced']:.1%} of the periods and "
                  f"{row['validation_steps_replaced']:.1%} of the steps manual")
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
