#!/usr/bin/env python3
"""Where trained policies lose on max |β| (or, ``--metric ex``, on max |e_x|), does the objective
prefer the trade? On one validation set (`edge_validation.all_sets`; never the test table), for
every run of a sweep folder and every condition where the policy's max |β| (max |e_x|) is above
the manual run's: the episode's relative objective of the policy's run against the manual run's
(the same condition; lower is better), its three parts (e_x term, β hinge, e_y term), and the
number of periods above manual's max |β| (max |e_x|).

A trade the objective *prefers* (policy objective below manual's) is the objective's doing: its
β hinge is linear, so a small excess costs less than the e_x it buys. One it *rejects* is the
learner's. Also: for a fixed extra cost C per period above manual's peak (``--step``), how many
of the preferred trades it would turn into rejected ones.

Usage: ``python scripts/beta_trades.py SWEEP_FOLDER --controller-params paper
[--metric beta|ex] [--set validation_low_mu] [--step 1 3] [--json P]``
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

from edge_validation import all_sets, runs_below
from tqdm import tqdm

from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_rl_tuner.env.objective import Reference, make_objective, reference_of, trace_periods
from tv_rl_tuner.evaluation.evaluate import run_tuner
from tv_rl_tuner.tuners import ManualTuner, PolicyTuner


def objective_parts(periods, ref: Reference, objective) -> dict:
    """The relative objective's e_x term, β hinge and e_y term summed over an episode's periods
    (`Objective.period_parts`)."""
    sums = {"ex": 0.0, "hinge": 0.0, "ey": 0.0}
    for j, p in enumerate(periods):
        parts = objective.period_parts(p, j, ref)
        for key in sums:
            sums[key] += parts[key]
    return sums


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder", type=Path)
    ap.add_argument("--controller-params", default="paper")
    ap.add_argument("--set", default="validation_low_mu", choices=sorted(all_sets()))
    ap.add_argument("--step", type=float, nargs="*", default=[1.0, 2.0, 3.0, 5.0])
    ap.add_argument("--metric", choices=("beta", "ex"), default="beta",
                    help="the loss looked at: max |β| (default) or max |e_x| above manual's")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    cp = load_controller_params(args.controller_params)
    loop = ClosedLoop(controller_params=cp)
    objective = make_objective("relative")
    conds = all_sets()[args.set]
    manual = []
    for cond in conds:
        _, metrics = run_tuner(loop, ManualTuner(cp.w_df_manual), cond)
        manual.append((reference_of(loop), metrics))
    trades = []
    for policy in tqdm(runs_below(args.folder), unit="run"):
        tuner = PolicyTuner.from_checkpoint(policy)
        for cond, (ref, ref_metrics) in zip(conds, manual, strict=True):
            trace, metrics = run_tuner(loop, tuner, cond)
            dbeta = metrics.max_abs_beta_deg - ref_metrics.max_abs_beta_deg
            ex_ratio = metrics.max_abs_ex / ref_metrics.max_abs_ex
            if (dbeta if args.metric == "beta" else ex_ratio - 1.0) <= 0:
                continue
            periods, _ = trace_periods(trace, loop.steps_per_agent)
            over = [bool(p.max_abs_beta > ref.max_abs_beta) if args.metric == "beta"
                    else bool(p.max_abs_error[0] > ref.max_abs_ex) for p in periods]
            trades.append({"run": str(policy.parent), "mu": cond.mu, "v0_kmh": cond.v0_kmh,
                           "dbeta_deg": dbeta, "ex_ratio": ex_ratio,
                           "objective": objective.episode_objective(periods, ref),
                           "objective_manual": objective.episode_objective(ref.periods, ref),
                           **objective_parts(periods, ref, objective),
                           "periods_over": int(sum(over))})
    preferred = [t for t in trades if t["objective"] < t["objective_manual"]]
    gains = [t["objective_manual"] - t["objective"] for t in preferred]
    out = {"folder": str(args.folder), "set": args.set, "controller_params": args.controller_params,
           "trades": len(trades), "preferred": len(preferred),
           "rejected": len(trades) - len(preferred),
           "metric": args.metric,
           "preferred_dbeta_deg_median": statistics.median(t["dbeta_deg"] for t in preferred)
           if preferred else None,
           "preferred_ex_ratio_median": statistics.median(t["ex_ratio"] for t in preferred)
           if preferred else None,
           "preferred_gain_median": statistics.median(gains) if gains else None,
           "preferred_gain_max": max(gains) if gains else None,
           "turned_by_step": {str(c): sum(g < t["periods_over"] * c
                                          for g, t in zip(gains, preferred, strict=True))
                              for c in args.step},
           "rows": trades}
    what = "max |β|" if args.metric == "beta" else "max |e_x|"
    size = f"+{out['preferred_dbeta_deg_median'] or 0.0:.3f}°" if args.metric == "beta" \
        else f"ratio {out['preferred_ex_ratio_median'] or 0.0:.3f}"
    print(f"{args.set}: {len(trades)} conditions above manual's {what} over the runs; the "
          f"objective prefers {len(preferred)} (median {size}, "
          f"objective gain median {out['preferred_gain_median'] or 0:.2f}, max "
          f"{out['preferred_gain_max'] or 0:.2f}), rejects {out['rejected']}; a step C per "
          f"period over would turn {out['turned_by_step']} of the preferred")
    if args.json is not None:
        args.json.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
