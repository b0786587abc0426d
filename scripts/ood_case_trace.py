#!/usr/bin/env python3
"""Where in time a held-out case's max |e_x| falls: the preset's shipped policy as deployed
(both halves of the domain guard, and the sideslip shield where the preset has it) against the
manual weights, on the held-out manoeuvres of `ood_validation.py` that the policy loses (max
|e_x| above manual's), with |e_x|, δ and the applied W_df every ``--every`` control steps.

A diagnostic of the envelope preset's out-of-distribution miss of session 23 (docs/results.md,
"One held-out case is still above manual"); it chooses nothing. Since session 24 the shipped
guard's hold removes that miss; ``--hold 0`` runs the guard as it was then
(docs/study/ood_case_trace_envelope.json).

Usage: ``python scripts/ood_case_trace.py [--controller-params envelope] [--hold N]
[--every 60] [--json P]``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from ood_validation import gentle_held_out_cases, held_out_cases

from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_controller.sideslip_shield import shield_by_default
from tv_rl_tuner.domain_guard import GuardBoxes, guard_as_deployed, guard_path
from tv_rl_tuner.evaluation.handling import run_case, steering_calibration
from tv_rl_tuner.shipped import shipped_policy
from tv_rl_tuner.tuners import DeployedPolicyTuner
from tv_sim.params import load_params


def lost_cases(preset: str, every: int, hold: int | None = None) -> list[dict]:
    """Every held-out case the deployed policy loses on max |e_x|, with its sampled traces
    (``hold``: the guard's, None: its file's)."""
    path = shipped_policy(preset)
    policy = DeployedPolicyTuner.from_checkpoint(path)
    cp, vp = load_controller_params(preset), load_params("paper")
    cal = steering_calibration(vp)
    boxes = GuardBoxes.load(guard_path(path, "vehicle_state"))
    if hold is not None:
        boxes = boxes.with_hold(hold)
    out = []
    for case in held_out_cases(cal) + gentle_held_out_cases(cal):
        plain = ClosedLoop(vp, cp)
        plain.set_sideslip_shield(shield_by_default(preset))
        manual = run_case(case, "manual", plain, vp)
        loop = ClosedLoop(vp, cp)
        loop.set_sideslip_shield(shield_by_default(preset))
        tuned = run_case(case, "DDPG", loop, vp, guard_as_deployed(loop, policy, boxes))
        ratio = tuned.metrics["max_abs_ex"] / manual.metrics["max_abs_ex"]
        if ratio <= 1.0 + 1e-9:
            continue
        t = np.asarray(tuned.trace.t)
        ex = np.abs(np.asarray(tuned.trace.error)[:, 0])
        ex_manual = np.abs(np.asarray(manual.trace.error)[:, 0])
        delta = np.degrees(np.asarray(tuned.trace.delta))
        w = np.asarray(tuned.trace.w_df)
        i, j = int(np.argmax(ex)), int(np.argmax(ex_manual))
        out.append({"case": case.__dict__, "ratio": ratio, "guard_steps": loop.guard_steps,
                    "max_abs_ex": float(ex[i]), "t_max_abs_ex_s": float(t[i]),
                    "manual_max_abs_ex": float(ex_manual[j]),
                    "manual_t_max_abs_ex_s": float(t[j]),
                    "samples": [{"t": float(t[k]), "delta_deg": float(delta[k]),
                                 "abs_ex": float(ex[k]), "manual_abs_ex": float(ex_manual[k]),
                                 "w_df": [float(x) for x in w[k]]}
                                for k in range(0, len(t), every)]})
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--controller-params", default="envelope")
    ap.add_argument("--every", type=int, default=60, help="control steps between samples")
    ap.add_argument("--hold", type=int, default=None, help="the guard's hold (agent periods; "
                    "default: the guard file's)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    if args.every < 1:
        ap.error("--every must be >= 1")
    cases = lost_cases(args.controller_params, args.every, args.hold)
    for c in cases:
        k = c["case"]
        print(f"{k['kind']} μ {k['mu']} {k['v0_kmh']} km/h {k['amplitude_deg']}°: ratio "
              f"{c['ratio']:.3f}, max |e_x| {c['max_abs_ex']:.1f} N at {c['t_max_abs_ex_s']:.2f} s "
              f"(manual {c['manual_max_abs_ex']:.1f} N at {c['manual_t_max_abs_ex_s']:.2f} s), "
              f"{c['guard_steps']} control steps on the guard's manual weights")
        for s in c["samples"]:
            print(f"  t {s['t']:5.2f} s  δ {s['delta_deg']:6.3f}°  |e_x| {s['abs_ex']:6.1f} N  "
                  f"manual {s['manual_abs_ex']:6.1f} N  W_df {np.round(s['w_df']).astype(int)}")
    if not cases:
        print("no held-out case above manual")
    if args.json is not None:
        args.json.write_text(json.dumps({"controller_params": args.controller_params,
                                         "cases": cases}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
