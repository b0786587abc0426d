#!/usr/bin/env python3
"""The measurement that chose the ``envelope`` preset's guard parameters (docs/design.md).

A grid over the yaw-rate bound factor k, the sideslip-limit gain k_β and the guard start s, each
run on the handling suite's FMVSS 126 and ISO 7401 cases, the out-of-distribution case and the
paper manoeuvre on **validation** conditions (μ 0.42 … 0.68 at 100 km/h, 75 … 125 km/h at μ 0.4 —
disjoint from the paper's 14 evaluation conditions, which are never used to choose). The rule:
among the candidates that meet every target on these cases (issue 11: 1–4, with the lateral
displacement counted where no TV passes, see docs/design.md), those within 1 N of the lowest
mean max |e_x| on the validation conditions count as equal; of these the one closest to the
textbook values (k = 0.85, k_β = 0.02: fewest changed, then the nearest k_β) is chosen.

Every row also reports the stricter reading of the lateral-displacement target (every case where
no TV reaches 1.83 m, passing or not: issue 11's wording), which no candidate of the grid meets;
``--wide`` runs a larger grid (k up to 1.4, k_β up to 0.05, s up to 0.75) to measure what meeting
it would cost (docs/design.md, "What it costs and what it misses"). The rule and the chosen set
are those of the default grid.

Usage: ``python scripts/envelope_study.py [--wide] [--json docs/envelope_study.json]`` (about a
minute; ``--wide`` about four).
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_rl_tuner.evaluation import handling as H
from tv_sim.params import load_params

VALIDATION = ([(mu, 100.0) for mu in (0.42, 0.48, 0.53, 0.58, 0.63, 0.68)]
              + [(0.4, v) for v in (75.0, 85.0, 95.0, 105.0, 115.0, 125.0)])
GRID = {"yaw_bound_factor": (0.85, 1.0), "beta_limit_gain": (0.01, 0.0125, 0.015, 0.02),
        "beta_guard_start": (0.0, 0.25, 0.5)}
WIDE_GRID = {"yaw_bound_factor": (0.85, 1.0, 1.2, 1.4),
             "beta_limit_gain": (0.0125, 0.02, 0.03, 0.05),
             "beta_guard_start": (0.0, 0.25, 0.5, 0.75)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", type=Path, default=None, help="write the study here")
    ap.add_argument("--wide", action="store_true",
                    help="the wider grid (what the strict lateral-displacement reading costs)")
    args = ap.parse_args()
    vp = load_params("paper")
    cal = H.steering_calibration(vp)
    cases = [c for c in H.make_cases(cal) if c.kind != "paper"]
    cases += [H.Case("paper", mu, v) for mu, v in VALIDATION]
    base = load_controller_params("envelope")
    no_tv = ClosedLoop(vp, base, tv_enabled=False)
    ref = {c.key: H.run_case(c, "no_tv", no_tv, vp) for c in cases}
    rows = []
    grid = WIDE_GRID if args.wide else GRID
    combos = list(itertools.product(*grid.values()))
    for values in tqdm(combos, desc="envelope grid", unit="set"):
        kw = dict(zip(grid, values, strict=True))
        loop = ClosedLoop(vp, base.replace(**kw))
        suite = H.HandlingSuite(cal, "candidate", ["no_tv", "candidate"], cases)
        for c in cases:
            suite.results[(c.key, "no_tv")] = ref[c.key]
            suite.results[(c.key, "candidate")] = H.run_case(c, "candidate", loop, vp)
        targets = H.check_targets(suite, "candidate", lateral_where_reference_passes=True)
        strict = H.check_targets(suite, "candidate")[3]  # lateral displacement, passing or not
        ex = [suite.get(c, "candidate").metrics["max_abs_ex"] for c in cases if c.kind == "paper"]
        rows.append({"params": kw, "targets_met": sum(t.passed for t in targets),
                     "targets": [{"name": t.name, "passed": t.passed, "detail": t.detail}
                                 for t in targets],
                     "strict_lateral": {"passed": strict.passed,
                                        "detail": strict.detail.split(":")[0]},
                     "validation_mean_max_abs_ex": float(np.mean(ex))})
    n_targets = len(rows[0]["targets"])
    ok = [r for r in rows if r["targets_met"] == n_targets] or rows
    textbook = {"yaw_bound_factor": 0.85, "beta_limit_gain": 0.02}
    low = min(r["validation_mean_max_abs_ex"] for r in ok)
    equal = [r for r in ok if r["validation_mean_max_abs_ex"] <= low + 1.0]
    best = min(equal, key=lambda r: (sum(r["params"][k] != v for k, v in textbook.items()),
                                     abs(r["params"]["beta_limit_gain"] - 0.02),
                                     r["validation_mean_max_abs_ex"]))
    for r in rows:
        mark = "*" if r is best else " "
        missed = [t["name"] for t in r["targets"] if not t["passed"]]
        print(f"{mark} {r['params']}: {r['targets_met']}/{n_targets} targets, "
              f"mean max|e_x| {r['validation_mean_max_abs_ex']:.1f} N; strict lateral "
              f"{r['strict_lateral']['detail']}" + (f"; missed: {'; '.join(missed)}"
                                                   if missed else ""))
    print(f"chosen: {best['params']}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"validation_conditions": VALIDATION,
                                         "calibration": cal, "grid": grid, "rows": rows,
                                         "chosen": best["params"]}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
