#!/usr/bin/env python3
"""Trained tuners on validation sets that cover the test table's whole range: the paper's
training distribution and its edges, behind the sideslip shield where the preset has it.

Four sets of 20 conditions each, all from the paper manoeuvre and disjoint from the 14 test
cells (fixed seeds):

- ``validation``: the standard set (`validation_conditions`: μ ~ U[0.4, 0.6], v0 ~ U[80, 130]);
- ``validation_low_mu``: μ ~ U[0.40, 0.45], v0 ~ U[80, 130], seed 777 (`sideslip_shield_study`);
- ``validation_high_mu``: μ ~ U[0.60, 0.70], v0 ~ U[80, 130] km/h, seed 778 — above the paper's
  training range, up to the test table's highest μ;
- ``validation_low_speed``: μ ~ U[0.40, 0.60], v0 ~ U[70, 80] km/h, seed 779 — below the
  paper's training speeds, down to the test table's lowest.

Per run: wins (max |e_x|, max |β| and RMS e_y each ≤ manual, no spin), the three counts, the mean
max |e_x| ratio on each set and the total wins over the sets; per folder the median and spread
over its runs. Used to compare training ranges (``tv train --mu-range/--v0-range``) and shields
on the same footing. Reported afterwards, not chosen on: the test table (`seed_table.targets`).

Usage: ``python scripts/edge_validation.py SWEEP_OR_RUN… --controller-params envelope
[--no-sideslip-shield | --shield-horizon H] [--json docs/study/edge_validation.json]``
(``--shield-horizon 2``/``3``: docs/study/shield_horizon_{2,3}.json, measured, not adopted)
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

from seed_table import policy_targets
from sideslip_shield_study import condition_sets, counts, drawn_set
from tqdm import tqdm

from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_controller.sideslip_shield import shield_flag
from tv_rl_tuner.evaluation.evaluate import EvalCondition
from tv_rl_tuner.tuners import PolicyTuner

EDGES = {"validation_high_mu": {"n": 20, "seed": 778, "mu_range": (0.60, 0.70),
                                "v0_kmh_range": (80.0, 130.0)},
         "validation_low_speed": {"n": 20, "seed": 779, "mu_range": (0.40, 0.60),
                                  "v0_kmh_range": (70.0, 80.0)}}


def all_sets() -> dict[str, list[EvalCondition]]:
    """The standard, low-μ, high-μ and low-speed validation sets (module docstring)."""
    return {**condition_sets(), **{name: drawn_set(spec) for name, spec in EDGES.items()}}


def runs_below(path: Path) -> list[Path]:
    """A policy file, or every policy.pt below a folder."""
    return [path] if path.is_file() else sorted(path.rglob("policy.pt"))


def spread(values: list[float]) -> list[float]:
    return [statistics.median(values), min(values), max(values)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folders", type=Path, nargs="+", help="tv sweep folders or policy files")
    ap.add_argument("--controller-params", default="envelope")
    ap.add_argument("--no-sideslip-shield", dest="shield", action="store_false", default=None,
                    help="the policy alone (default: behind the shield where the preset has it)")
    ap.add_argument("--shield-horizon", type=int, default=1,
                    help="agent periods the shield predicts (SideslipShield.horizon; 1)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    if args.shield_horizon < 1:
        ap.error(f"--shield-horizon must be >= 1, got {args.shield_horizon}")
    cp = load_controller_params(args.controller_params)
    shielded = shield_flag(args.shield, args.controller_params)
    plain = ClosedLoop(controller_params=cp)
    loop = None
    if shielded:
        loop = ClosedLoop(controller_params=cp)
        loop.set_sideslip_shield(horizon=args.shield_horizon)
    policies = {folder: runs_below(folder) for folder in args.folders}
    for folder, found in policies.items():
        if not found:
            ap.error(f"no policy file at or below {folder}")
    sets = all_sets()
    out: dict = {"controller_params": args.controller_params, "sideslip_shield": shielded,
                 "edges": EDGES, "folders": {}}
    if args.shield_horizon != 1:
        out["shield_horizon"] = args.shield_horizon
    for folder, found in policies.items():
        rows = []
        for policy in tqdm(found, desc=str(folder), unit="run"):
            row: dict = {"policy": str(policy)}
            for name, conds in sets.items():
                row[name] = counts(policy, args.controller_params, conds, loop)
            row["total_wins"] = sum(row[name]["wins"] for name in sets)
            row["worst_ex_ratio"] = max(row[name]["worst_ex_ratio"] for name in sets)
            row["test_table"] = policy_targets(PolicyTuner.from_checkpoint(policy), plain,
                                               shielded, args.shield_horizon)
            rows.append(row)
        median = {name: {k: spread([r[name][k] for r in rows])
                         for k in ("wins", "mean_ex_ratio")} for name in sets}
        median["total_wins"] = spread([r["total_wins"] for r in rows])
        median["worst_ex_ratio"] = spread([r["worst_ex_ratio"] for r in rows])
        median["test_table"] = {k: statistics.median(r["test_table"][k] for r in rows)
                                for k in rows[0]["test_table"] if k != "n"}
        out["folders"][str(folder)] = {"median": median, "runs": rows}
        print(f"{folder}: {len(rows)} runs, total wins (of {20 * len(sets)}) median "
              f"{median['total_wins'][0]} [{median['total_wins'][1]} … "
              f"{median['total_wins'][2]}], worst ratio median "
              f"{median['worst_ex_ratio'][0]:.3f}; " + ", ".join(
                  f"{name} {median[name]['wins'][0]} wins, ratio "
                  f"{median[name]['mean_ex_ratio'][0]:.3f}" for name in sets))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
