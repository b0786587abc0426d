#!/usr/bin/env python3
"""The domain guard over seeds (issue 13: "every claim from ≥ 5 seeds"): for each trained run,
its guard boxes (`calibrate_boxes` on the run's training distribution, margin 0.1), then with
and without the guard: max |e_x| ratio to manual on the held-out manoeuvres of
`ood_validation.py`, validation wins (20 conditions of the training distribution), and on the
handling suite the cases where max |e_x| is above manual's and the spins where manual completes.
Prints one line per run and the median [min … max] over runs; ``--json`` writes every number.

Usage: ``python scripts/domain_guard_seeds.py RUN [RUN ...] [--json P]`` (RUN: a ``tv train``
folder with policy.pt and config.json, e.g. the seeds of ``tv sweep``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from ood_validation import held_out_cases
from tqdm import tqdm

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_rl_tuner.domain_guard import calibrate_for_policy, guard_as_deployed
from tv_rl_tuner.evaluation.evaluate import beats_manual, validation_conditions
from tv_rl_tuner.evaluation.handling import run_case, run_suite, steering_calibration
from tv_rl_tuner.tuners import DeployedPolicyTuner, schedule
from tv_sim.params import load_params


def wins(loop: ClosedLoop, policy, conds, manual) -> int:
    """Validation wins of ``policy`` on ``loop`` (`beats_manual`)."""
    return sum(beats_manual(loop.run(c.mu, kmh_to_mps(c.v0_kmh), "paper",
                                     w_df=schedule(policy))[1], m)
               for c, m in zip(conds, manual, strict=True))


def handling_counts(suite, variant: str, preset: str) -> tuple[int, int]:
    """(cases above manual's max |e_x|, spins where manual completes) outside the paper's."""
    worse = spins = 0
    for case in suite.cases:
        if case.kind == "paper":
            continue
        r, m = suite.get(case, variant).metrics, suite.get(case, preset).metrics
        worse += r["max_abs_ex"] > m["max_abs_ex"]
        spins += r["terminated"] and not m["terminated"]
    return worse, spins


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    vp = load_params("paper")
    cal = steering_calibration(vp)
    cases = held_out_cases(cal)
    rows = []
    for run in tqdm(args.runs, desc="runs", unit="run"):
        cfg = json.loads((run / "config.json").read_text())
        preset = str(cfg.get("controller_params") or "paper")
        env = cfg.get("env") or {}
        cp = load_controller_params(preset)
        policy = DeployedPolicyTuner.from_checkpoint(run / "policy.pt")
        boxes = calibrate_for_policy(run / "policy.pt", policy, cp, preset)
        loop, guarded_loop = ClosedLoop(vp, cp), ClosedLoop(vp, cp)
        manual = [run_case(c, "manual", loop, vp).metrics["max_abs_ex"] for c in cases]
        raw = [run_case(c, "ddpg", loop, vp, policy).metrics["max_abs_ex"] / m
               for c, m in zip(cases, manual, strict=True)]
        guard = guard_as_deployed(guarded_loop, policy, boxes)
        held = [run_case(c, "ddpg", guarded_loop, vp, guard).metrics["max_abs_ex"] / m
                for c, m in zip(cases, manual, strict=True)]
        conds = validation_conditions(env.get("mu_range"), env.get("v0_kmh_range"))
        val_manual = [loop.run(c.mu, kmh_to_mps(c.v0_kmh), "paper")[1] for c in conds]
        policy.name = "ddpg"
        alone = run_suite(preset, "paper", policy, calibration=cal)
        behind = run_suite(preset, "paper", policy, calibration=cal, guard=boxes)
        row = {"run": str(run), "controller_params": preset,
               "held_out_ex_ratio": raw, "held_out_ex_ratio_guarded": held,
               "validation_wins": wins(loop, policy, conds, val_manual),
               "validation_wins_guarded": wins(guarded_loop, guard, conds, val_manual),
               "handling_worse": handling_counts(alone, "ddpg", preset)[0],
               "handling_spins": handling_counts(alone, "ddpg", preset)[1],
               "handling_worse_guarded": handling_counts(behind, "ddpg", preset)[0],
               "handling_spins_guarded": handling_counts(behind, "ddpg", preset)[1]}
        rows.append(row)
        tqdm.write(f"{run}: held-out median ratio {np.median(raw):.2f} -> {np.median(held):.3f} "
                   f"(max {max(held):.3f}); validation wins {row['validation_wins']} -> "
                   f"{row['validation_wins_guarded']}/20; handling worse {row['handling_worse']}"
                   f" -> {row['handling_worse_guarded']}/92, spins {row['handling_spins']} -> "
                   f"{row['handling_spins_guarded']}")

    def spread(key: str) -> str:
        v = [float(np.median(r[key])) if isinstance(r[key], list) else r[key] for r in rows]
        return f"{np.median(v):g} [{min(v):g} … {max(v):g}]"

    summary = {k: spread(k) for k in ("held_out_ex_ratio", "held_out_ex_ratio_guarded",
                                      "validation_wins", "validation_wins_guarded",
                                      "handling_worse", "handling_worse_guarded",
                                      "handling_spins", "handling_spins_guarded")}
    print(f"over {len(rows)} runs, median [min … max] (held-out: each run's median ratio):")
    for k, v in summary.items():
        print(f"  {k:<28} {v}")
    if args.json is not None:
        args.json.write_text(json.dumps({"summary": summary, "runs": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
