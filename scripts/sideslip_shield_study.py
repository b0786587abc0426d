#!/usr/bin/env python3
"""The sideslip shield (`tv_controller.sideslip_shield`, beyond the paper) with and without, per
policy: what chose it, then what it gives on the test table.

Chosen on validation conditions only: the 20 of `validation_conditions` (the training
distribution) and 20 more from its low-friction edge (μ ~ U[0.40, 0.45], v0 ~ U[80, 130] km/h,
seed 777: the shipped policies' β misses sit at μ 0.4, where the 20 standard ones hold only a
few draws), over the seeds of a `tv sweep` (never the shipped policy's own choice); per policy
and set: wins (max |e_x|, max |β| and RMS e_y each ≤ manual, no spin), the three counts and the
mean max |e_x| ratio to manual. Reported afterwards, not chosen on: the paper's test table
(`scripts/seed_table.py`'s counts over the 13 distinct conditions).

Usage: ``python scripts/sideslip_shield_study.py RUN_DIR|POLICY.pt … --controller-params envelope
[--json docs/study/sideslip_shield.json]``
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import numpy as np
from seed_table import policy_targets
from tqdm import tqdm
from tuner_study import validate

from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_rl_tuner.evaluation.evaluate import EvalCondition, validation_conditions
from tv_rl_tuner.training.returns import evaluation_conditions
from tv_rl_tuner.tuners import PolicyTuner

EDGE = {"n": 20, "seed": 777, "mu_range": (0.40, 0.45), "v0_kmh_range": (80.0, 130.0)}


def drawn_set(spec: dict) -> list[EvalCondition]:
    """The conditions of a set spec like `EDGE` (n, seed, mu_range, v0_kmh_range)."""
    return [EvalCondition(mu, v0) for mu, v0 in evaluation_conditions(
        spec["n"], spec["seed"], spec["mu_range"], spec["v0_kmh_range"])]


def condition_sets() -> dict[str, list[EvalCondition]]:
    return {"validation": validation_conditions(), "validation_low_mu": drawn_set(EDGE)}


def row_counts(rows: list[dict]) -> dict:
    """Wins, max |e_x| / max |β| / RMS e_y ≤ manual, the shield's periods and the mean and worst
    max |e_x| ratio of `evaluate.versus_manual` rows (one per condition)."""
    ratios = [r["ex_ratio"] for r in rows]
    return {"wins": sum(r["win"] for r in rows),
            "ex_le_manual": sum(r["ex_le_manual"] for r in rows),
            "beta_le_manual": sum(r["dbeta_deg"] <= 0 for r in rows),
            "ey_le_manual": sum(r["drms_ey"] <= 0 for r in rows),
            "shield_periods": sum(r["shield_periods"] for r in rows),
            "mean_ex_ratio": float(np.mean(ratios)), "worst_ex_ratio": float(max(ratios))}


def counts(policy: Path, preset: str, conds: list[EvalCondition],
           loop: ClosedLoop | None) -> dict:
    """`row_counts` of the policy against manual on ``conds`` (`tuner_study.validate`; the
    policy on ``loop``, None: without the shield)."""
    return row_counts(validate(policy, preset, conds, loop)["rows"])


def policy_file(path: Path) -> Path:
    return path / "policy.pt" if path.is_dir() else path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("policies", type=Path, nargs="+", help="tv train folders or policy files")
    ap.add_argument("--controller-params", default="envelope")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    cp = load_controller_params(args.controller_params)
    plain = ClosedLoop(controller_params=cp)
    shielded = ClosedLoop(controller_params=cp)
    shielded.set_sideslip_shield()
    sets = condition_sets()
    runs = []
    for path in tqdm(args.policies, desc="policies", unit="policy"):
        tuner = PolicyTuner.from_checkpoint(policy_file(path))
        row: dict = {"policy": str(path)}
        for name, conds in sets.items():
            row[name] = {label: counts(policy_file(path), args.controller_params, conds, loop)
                         for label, loop in (("none", None), ("shield", shielded))}
        row["test_table"] = {}
        for label, shielded in (("none", False), ("shield", True)):
            row["test_table"][label] = policy_targets(tuner, plain, shielded)
        runs.append(row)
    summary = {}
    for part in (*sets, "test_table"):
        summary[part] = {}
        for label in ("none", "shield"):
            keys = [k for k in runs[0][part][label] if k != "n"]
            summary[part][label] = {k: statistics.median(r[part][label][k] for r in runs)
                                    for k in keys}
            print(f"{part:18s} {label:6s} median over {len(runs)}: "
                  + ", ".join(f"{k} {v:.4g}" for k, v in summary[part][label].items()))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"controller_params": args.controller_params,
                                         "low_mu_validation": EDGE, "median": summary,
                                         "runs": runs}, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
