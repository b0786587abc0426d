#!/usr/bin/env python3
"""The GA baseline over seeds, chosen on validation conditions as the DDPG policy is.

The shipped DDPG policy of a preset is the validation-best of a seed study
(`scripts/tuner_study.py`); a GA result from one seed is a weaker baseline than that (one GA
seed's W_df can be below or far above manual on e_x: the GA's cost averages 8 conditions, and the
W_df that lowers the mean may lose on others). This script runs ``tv ga`` for every seed
(``tv ga --controller-params PRESET --seed S --out DIR/ga-S.json --quiet``, other options the
defaults; a finished seed is not rerun), runs each result's constant W_df against the manual
W_df on the 20 standard **validation conditions** (training distribution, disjoint from the test
table) and picks the shipped GA result by the rule used for the DDPG policy: the most wins
without a trade (max |e_x|, max |β| and RMS e_y each ≤ manual, no spin), then the lowest mean
max |e_x| ratio. The three edge sets of `edge_validation.py` are reported beside it, not chosen
on. ``--ship`` copies the chosen result to ``tv_rl_tuner/policies/ga_<preset>.json`` with the
validation line that chose it.

``--rule v2`` ranks as the DDPG policy's shipping rule v2 does (docs/study/ga_worst_ratio_rule.txt):
wins on the 40 conditions of the standard and low-μ sets, then the worst max |e_x| ratio.
``--rule v3`` as its rule v4 does (docs/study/ga_bounded_worst_rule.txt): the results whose worst
ratio over those 40 is ≤ 1 first, then v2's keys (none within: the lowest worst ratio first).

Usage: ``python scripts/ga_study.py --controller-params envelope --seeds 0-4 --out runs/ga-envelope
[--json docs/study/ga_envelope.json] [--rule v1|v2|v3] [--ship]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

from edge_validation import all_sets
from tqdm import tqdm
from tuner_study import validate_tuner

from tv_controller.params import load_controller_params
from tv_rl_tuner.evaluation.evaluate import EvalCondition
from tv_rl_tuner.shipped import ga_path
from tv_rl_tuner.training.sweep import parse_seeds
from tv_rl_tuner.tuners import load_ga_result

RULE = ("scripts/ga_study.py: most validation wins without a trade, then the lowest mean "
        "max|e_x| ratio, over the seeds of tv ga (validation conditions only, never the test "
        "table)")
#: ``--rule v2`` (docs/study/ga_worst_ratio_rule.txt): the DDPG policy's shipping rule v2
RULE_V2 = ("scripts/ga_study.py --rule v2 (docs/study/ga_worst_ratio_rule.txt): most wins "
           "without a trade on the standard and low-mu validation sets (40 conditions), then the "
           "lowest worst max|e_x| ratio over them, then the lowest standard mean ratio, over the "
           "seeds of tv ga (validation conditions only, never the test table)")
#: ``--rule v3`` (docs/study/ga_bounded_worst_rule.txt): the DDPG policy's shipping rule v4's bound
RULE_V3 = ("scripts/ga_study.py --rule v3 (docs/study/ga_bounded_worst_rule.txt): worst max|e_x| "
           "ratio over the standard and low-mu validation sets (40 conditions) <= 1 first, then "
           "most wins without a trade over them, then the lowest worst ratio, then the lowest "
           "standard mean ratio, over the seeds of tv ga (validation conditions only, never the "
           "test table)")
RULES = {"v1": RULE, "v2": RULE_V2, "v3": RULE_V3}
INSIDE = ("validation", "validation_low_mu")  # the sets drawn from the training distribution
#: rule v3's bound on the worst max |e_x| ratio to manual: the target itself
WORST_RATIO_BOUND = 1.0


def worst_inside(run: dict) -> float:
    """The worst max |e_x| ratio over the 40 in-distribution conditions."""
    return max(run[n]["worst_ex_ratio"] for n in INSIDE)


def rank_key(run: dict, rule: str) -> tuple[float, ...]:
    """Larger is better: v1 the standard set's wins, then the lower mean ratio; v2 the wins of
    the 40 in-distribution conditions, then the lower worst ratio, then the lower mean ratio;
    v3 v2's keys after the worst ratio within `WORST_RATIO_BOUND` (see `choose` for when no
    run is within)."""
    if rule == "v1":
        return (run["validation"]["wins"], -run["validation"]["mean_ex_ratio"])
    v2 = (sum(run[n]["wins"] for n in INSIDE), -worst_inside(run),
          -run["validation"]["mean_ex_ratio"])
    if rule == "v2":
        return v2
    return (worst_inside(run) <= WORST_RATIO_BOUND, *v2)


def choose(runs: list[dict], rule: str) -> dict:
    """The first ranked of ``runs`` by ``rule``; v3 with no run within the bound: the lowest
    worst ratio, then the most wins, then the lowest standard mean ratio."""
    if rule == "v3" and not any(worst_inside(r) <= WORST_RATIO_BOUND for r in runs):
        return max(runs, key=lambda r: (-worst_inside(r), sum(r[n]["wins"] for n in INSIDE),
                                        -r["validation"]["mean_ex_ratio"]))
    return max(runs, key=lambda r: rank_key(r, rule))


def score(result: Path, preset: str, conds: list[EvalCondition]) -> dict:
    """The GA result's W_df against manual on ``conds`` (`tuner_study.validate_tuner`)."""
    v = validate_tuner(load_ga_result(result), preset, conds)
    rows = v["rows"]
    return {"wins": v["wins"], "n": v["n"],
            "ex_le_manual": sum(r["ex_le_manual"] for r in rows),
            "mean_ex_ratio": v["mean_ex_ratio"],
            "worst_ex_ratio": v["worst_ex_ratio"], "spins": v["spins"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--controller-params", default="envelope")
    ap.add_argument("--seeds", default="0-4", help="GA seeds: 0-4, 0,3,7 (default 0-4)")
    ap.add_argument("--out", type=Path, required=True, help="folder of the tv ga results")
    ap.add_argument("--json", type=Path, default=None, help="write the study here")
    ap.add_argument("--rule", choices=tuple(RULES), default="v1",
                    help="v1: the standard set's wins, then the mean ratio (session 10); v2: "
                         "the 40 in-distribution conditions' wins, then the worst ratio; v3: "
                         "v2 after the worst ratio within 1 (session 16)")
    ap.add_argument("--ship", action="store_true",
                    help="copy the chosen result to tv_rl_tuner/policies/ga_<preset>.json")
    args = ap.parse_args()
    try:
        seeds = parse_seeds(args.seeds)
    except ValueError as exc:
        ap.error(str(exc))
    preset = args.controller_params
    try:
        load_controller_params(preset)
    except (ValueError, FileNotFoundError) as exc:
        ap.error(f"--controller-params: {exc}")
    args.out.mkdir(parents=True, exist_ok=True)
    sets = all_sets()
    runs = []
    for seed in tqdm(seeds, desc=f"GA {preset}", unit="seed"):
        path = args.out / f"ga-{seed}.json"
        if not path.is_file():
            done = subprocess.run(["tv", "ga", "--controller-params", preset, "--seed",
                                   str(seed), "--out", str(path), "--quiet"], stdout=sys.stderr)
            if done.returncode:
                print(f"ga_study: tv ga failed for seed {seed} (exit {done.returncode})",
                      file=sys.stderr)
                return done.returncode
        data = json.loads(path.read_text())
        runs.append({"seed": seed, "result": str(path), "w_df": data["best_w_df"],
                     **{name: score(path, preset, conds) for name, conds in sets.items()}})
    best = choose(runs, args.rule)
    rule = RULES[args.rule]
    for r in runs:
        mark = "*" if r is best else " "
        print(f"{mark} seed {r['seed']}: W_df [{', '.join(f'{w:.0f}' for w in r['w_df'])}]  "
              + ", ".join(f"{name} {r[name]['wins']} wins, ratio {r[name]['mean_ex_ratio']:.3f}"
                          f" (worst {r[name]['worst_ex_ratio']:.3f})" for name in sets))
    median = {name: {k: statistics.median(r[name][k] for r in runs)
                     for k in ("wins", "ex_le_manual", "mean_ex_ratio")} for name in sets}
    study = {"controller_params": preset, "rule": rule, "seeds": seeds, "chosen": best["seed"],
             "median": median, "runs": runs}
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(study, indent=1) + "\n")
        print(f"wrote {args.json}")
    if args.ship:
        data = json.loads(Path(best["result"]).read_text())
        data["chosen_by"] = rule
        data["validation"] = {k: best[k] for k in ("seed", *sets)}
        target = ga_path(preset)
        target.write_text(json.dumps(data, indent=2) + "\n")
        print(f"shipped seed {best['seed']} → {target}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
