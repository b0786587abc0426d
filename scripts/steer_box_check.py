#!/usr/bin/env python3
"""Should the domain guard's controller box bound the driver's steering too? (issue 13: "no worse
than manual on max |e_x| outside the training distribution"; the rule:
docs/study/steer_box_rule.txt, written before this ran)

Variants of the controller's step box (`domain_guard.calibrate_boxes(steer_box=…)`, 200 greedy
runs of the policy's training distribution, seed 777, margin 0.1): ``none`` (today's: force error,
vx, vy, r, μ̂), ``angle`` (+ the road-wheel angle δ) and ``angle_rate`` (+ δ and its rate). Per
bound is min … max of its own column, so the three are one calibration's projections. The
policy runs as deployed: behind both halves of the guard and, where its preset has it by default
(`envelope`), the sideslip shield. Measured on the standard and low-μ validation sets (wins
against manual, `tuner_study.validate_tuner`) and on the held-out manoeuvres of
`ood_validation.py` (its six and the eight gentle ones): max |e_x| ratio to manual, cases above
manual, spins where manual completes. Never the handling suite, never the test table.
``--inputs standard``: everything on standard inputs (`StandardInputLoop`, what ``tv launch
--inputs standard`` gives the nodes), the boxes calibrated there, manual on the same inputs.

Usage: ``python scripts/steer_box_check.py [POLICY.pt] [--controller-params envelope]
[--inputs standard] [--json P]`` (default POLICY: the preset's shipped policy)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
from pathlib import Path

import numpy as np
from ood_validation import gentle_held_out_cases, held_out_cases, ratios_to_manual
from sideslip_shield_study import condition_sets, row_counts
from tqdm import tqdm

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_controller.observation_box import STEP_BOX_ENTRIES, ObservationBox
from tv_controller.params import load_controller_params
from tv_controller.sideslip_shield import shield_by_default
from tv_controller.standard_loop import StandardInputLoop
from tv_rl_tuner.domain_guard import (
    GUARD_INPUTS,
    GuardBoxes,
    calibrate_for_policy,
    guard_as_deployed,
    guard_path,
)
from tv_rl_tuner.evaluation.evaluate import versus_manual
from tv_rl_tuner.evaluation.handling import run_case, steering_calibration
from tv_rl_tuner.shipped import shipped_policy
from tv_rl_tuner.tuners import DeployedPolicyTuner
from tv_sim.params import load_params


def projected(boxes: GuardBoxes, steer_box: str) -> GuardBoxes:
    """``boxes`` with the controller's box cut to the entries of ``steer_box``."""
    entries = STEP_BOX_ENTRIES[steer_box]
    n = len(entries)
    step = ObservationBox(boxes.step.low[:n], boxes.step.high[:n], entries)
    return dataclasses.replace(boxes, step=step)


def same_boxes(a: GuardBoxes, b: GuardBoxes, rtol: float = 1e-4) -> bool:
    """Whether two guards bound the same entries at the same values (to ``rtol``: a file made on
    another CPU rounds the closed loop's last bits differently)."""
    return all(x.entries == y.entries and np.allclose(x.low, y.low, rtol=rtol, atol=0.0)
               and np.allclose(x.high, y.high, rtol=rtol, atol=0.0)
               for x, y in ((a.period, b.period), (a.step, b.step)))


def measure_deployed(loop: ClosedLoop, vp: object, shield: bool, policy: object,
                     boxes: GuardBoxes, cases: list, manual: list[dict],
                     manual_sets: dict[str, list]) -> dict:
    """``policy`` as deployed on ``loop`` (vehicle ``vp``; both halves of the guard ``boxes``,
    the sideslip shield if ``shield``): its max |e_x| ratios to ``manual`` on the held-out
    ``cases``, cases above manual, median ratio and spins where manual completes, and per
    validation set of `sideslip_shield_study.condition_sets` (manual's metrics
    ``manual_sets``) its counts against manual; ``validation_wins`` their sum."""
    loop.set_sideslip_shield(shield)
    tuner = guard_as_deployed(loop, policy, boxes)
    ratios, spins = ratios_to_manual(cases, manual, loop, vp, tuner)
    row = {"held_out_ex_ratio": ratios,
           "held_out_above_manual": sum(r > 1.0 + 1e-9 for r in ratios),
           "held_out_median_ratio": statistics.median(ratios),
           "held_out_spins_where_manual_completes": spins}
    for set_name, conds in condition_sets().items():
        rows = versus_manual(loop, tuner, conds, manual_sets[set_name])
        row[set_name] = {**row_counts(rows), "spins": sum(r["terminated"] for r in rows)}
    row["validation_wins"] = sum(row[s]["wins"] for s in manual_sets)
    return row


def report(name: str, row: dict, n_cases: int) -> None:
    """One variant's line (and its held-out ratios) under the progress bar."""
    per_set = ", ".join(f"{s} {row[s]['wins']}" for s in condition_sets())
    tqdm.write(f"{name}: held-out above manual {row['held_out_above_manual']}/{n_cases} "
               f"(median ratio {row['held_out_median_ratio']:.4f}, spins "
               f"{row['held_out_spins_where_manual_completes']}), validation wins "
               f"{row['validation_wins']}/40 ({per_set})")
    tqdm.write("  ratios " + " ".join(f"{r:.4f}" for r in row["held_out_ex_ratio"]))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("policy", type=Path, nargs="?", default=None)
    ap.add_argument("--controller-params", default="envelope", help="the policy's preset")
    ap.add_argument("--inputs", choices=GUARD_INPUTS, default="vehicle_state")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    loop_class = StandardInputLoop if args.inputs == "standard" else ClosedLoop
    preset = args.controller_params
    path = args.policy or shipped_policy(preset)
    if not path.is_file():
        ap.error(f"policy not found: {path}")
    policy = DeployedPolicyTuner.from_checkpoint(path)
    cp = load_controller_params(preset)
    shield = shield_by_default(preset)
    full = calibrate_for_policy(path, policy, cp, preset, steer_box="angle_rate",
                                inputs=args.inputs)
    shipped = guard_path(path, args.inputs)
    same = shipped.is_file() and same_boxes(GuardBoxes.load(shipped), full)
    vp = load_params("paper")
    cal = steering_calibration(vp)
    cases = held_out_cases(cal) + gentle_held_out_cases(cal)
    plain = loop_class(vp, cp)
    manual = [run_case(c, "manual", plain, vp).metrics for c in cases]
    sets = condition_sets()
    manual_sets = {name: [plain.run(c.mu, kmh_to_mps(c.v0_kmh), c.scenario)[1] for c in conds]
                   for name, conds in sets.items()}
    out = {"policy": str(path), "controller_params": preset, "inputs": args.inputs,
           "sideslip_shield": shield,
           "shipped_guard_equals_variant_angle_rate": same, "cases": [c.__dict__ for c in cases],
           "step_box": full.step.to_dict(), "variants": []}
    for name in tqdm(STEP_BOX_ENTRIES, desc="variants", unit="variant"):
        boxes = projected(full, name)
        row = {"steer_box": name, "entries": list(boxes.step.entries),
               **measure_deployed(loop_class(vp, cp), vp, shield, policy, boxes, cases,
                                  manual, manual_sets)}
        out["variants"].append(row)
        report(name, row, len(cases))
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
