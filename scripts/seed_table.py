#!/usr/bin/env python3
"""The issue-13 targets of every seed of a setting on the paper's 14 test conditions (evaluation
only: the settings and the shipped policy were chosen on validation conditions,
scripts/tuner_study.py). Per seed: DDPG max |e_x| ≤ manual (count of 14), mean ratio, max |β| ≤
manual, RMS e_y ≤ manual, wins without a trade (also counted over the 14 cells, μ 0.4 / 100 km/h
twice), DDPG's objective ≤ the GA's (the preset's shipped GA result or ``--ga``), spins where
manual completes, and where max |β| is above manual's by how many degrees; then the median.

Usage: ``python scripts/seed_table.py RUN_DIR [RUN_DIR …] --controller-params NAME [--ga G]
[--json P]``
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_rl_tuner.evaluation.evaluate import evaluate
from tv_rl_tuner.shipped import shipped_ga
from tv_rl_tuner.tuners import ManualTuner, PolicyTuner, load_ga_result


def by_condition(rows: list[dict]) -> dict[tuple, dict[str, dict]]:
    """`tv eval` rows grouped: (μ, v0, scenario) → tuner → row."""
    by: dict[tuple, dict[str, dict]] = {}
    for r in rows:
        by.setdefault((r["mu"], r["v0_kmh"], r["scenario"]), {})[r["tuner"]] = r
    return by


def targets(rows: list[dict]) -> dict:
    """Counts of the targets over the 14 conditions (OOD excluded) from `tv eval` rows."""
    by = by_condition(rows)
    conds = [k for k in by if k[2] == "paper"]
    ex = [by[k]["DDPG"]["max_abs_ex"] / by[k]["manual"]["max_abs_ex"] for k in conds]
    beta = [by[k]["DDPG"]["max_abs_beta_deg"] <= by[k]["manual"]["max_abs_beta_deg"]
            for k in conds]
    ey = [by[k]["DDPG"]["rms_ey"] <= by[k]["manual"]["rms_ey"] for k in conds]
    win = [e <= 1 and b and y for e, b, y in zip(ex, beta, ey, strict=True)]
    spins = sum(by[k]["DDPG"]["terminated"] and not by[k]["manual"]["terminated"] for k in by)
    # the paper's 14 cells: μ 0.4 / 100 km/h is in both of its sweeps, so it counts twice
    cells = [2 if (k[0], k[1]) == (0.4, 100.0) else 1 for k in conds]
    out = {"n": len(conds), "ex_le_manual": sum(e <= 1 for e in ex),
           "mean_ex_ratio": sum(ex) / len(ex), "beta_le_manual": sum(beta),
           "ey_le_manual": sum(ey), "wins": sum(win), "spins_where_manual_completes": spins,
           "wins_of_14": sum(c for c, w in zip(cells, win, strict=True) if w)}
    if all("GA" in by[k] for k in conds):  # the objective target: DDPG's episode cost ≤ GA's
        obj = [by[k]["DDPG"]["objective"] <= by[k]["GA"]["objective"] for k in conds]
        out["objective_le_ga"] = sum(obj)
        out["wins_and_objective"] = sum(w and o for w, o in zip(win, obj, strict=True))
        out["wins_and_objective_of_14"] = sum(
            c for c, w, o in zip(cells, win, obj, strict=True) if w and o)
    return out


def beta_excess(rows: list[dict]) -> dict[str, float]:
    """Where DDPG's max |β| is above manual's on the test table (OOD excluded), from `tv eval`
    rows: ``"μ/v0"`` → the excess in degrees."""
    out = {}
    for (mu, v0, scenario), t in by_condition(rows).items():
        d = t["DDPG"]["max_abs_beta_deg"] - t["manual"]["max_abs_beta_deg"]
        if scenario == "paper" and d > 0:
            out[f"{mu:g}/{v0:g}"] = d
    return out


def policy_rows(tuner, loop: ClosedLoop, shielded: bool = False, shield_horizon: int = 1,
                ga=None) -> list[dict]:
    """The test-table rows of ``tuner``, the manual W_df of ``loop``'s controller preset (and
    ``ga``, a GA tuner, if given): `evaluate` on ``loop``, the tuner behind the sideslip shield
    with ``shield_horizon`` if ``shielded``."""
    tuners = [tuner, ManualTuner(loop.controller_params.w_df_manual)] + ([ga] if ga else [])
    ev = evaluate(tuners, "paper", loop=loop, shielded=[tuner.name] if shielded else [],
                  shield_horizon=shield_horizon)
    return ev.rows()


def policy_targets(tuner, loop: ClosedLoop, shielded: bool = False,
                   shield_horizon: int = 1, ga=None) -> dict:
    """`targets` of ``tuner`` against the manual W_df of ``loop``'s controller preset on the test
    table (`policy_rows`); with ``ga`` (a GA tuner) also the objective ≤ GA counts."""
    return targets(policy_rows(tuner, loop, shielded, shield_horizon, ga))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--controller-params", default="paper")
    ap.add_argument("--ga", type=Path, default=None,
                    help="a GA result for the objective ≤ GA counts (default: the preset's "
                    "shipped one, if any)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    loop = ClosedLoop(controller_params=load_controller_params(args.controller_params))
    ga_file = args.ga or shipped_ga(args.controller_params)
    ga = load_ga_result(ga_file) if ga_file is not None else None
    out = []
    for run in args.runs:
        rows = policy_rows(PolicyTuner.from_checkpoint(run / "policy.pt"), loop, ga=ga)
        t = targets(rows)
        excess = beta_excess(rows)
        out.append({"run": str(run), **t, "beta_above_manual_deg": excess})
        print(f"{run}: e_x ≤ manual {t['ex_le_manual']}/{t['n']}, mean ratio "
              f"{t['mean_ex_ratio']:.3f}, β ≤ manual {t['beta_le_manual']}, RMS e_y ≤ manual "
              f"{t['ey_le_manual']}, wins {t['wins']} ({t['wins_of_14']} of the 14 cells)"
              + (f", objective ≤ GA {t['objective_le_ga']}" if "objective_le_ga" in t else "")
              + f", spins {t['spins_where_manual_completes']}"
              + (f"; β above manual at {', '.join(f'{c} +{d:.3f}°' for c, d in excess.items())}"
                 if excess else ""))
    med = {k: statistics.median(o[k] for o in out) for k in out[0]
           if k not in ("run", "n", "beta_above_manual_deg")}
    print("median over seeds:", {k: round(v, 3) for k, v in med.items()})
    if args.json is not None:
        args.json.write_text(json.dumps({"controller_params": args.controller_params,
                                         "seeds": out, "median": med}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
