#!/usr/bin/env python3
"""Shipping rule v2 (docs/study/shipping_worst_ratio_rule.txt): rank candidate policies of one
preset on the two validation sets drawn from the training distribution, never the test table.

Each candidate's policy alone (no shield, no guard) runs the standard validation set (μ U[0.4,
0.6] × v0 U[80, 130] km/h) and the low-μ set (μ U[0.40, 0.45]), 40 conditions with fixed seeds,
next to the manual weights (`sideslip_shield_study.row_counts`). Ranked by (1) wins of the 40 (max
|e_x|, max |β| and RMS e_y each ≤ manual, no spin), most first; (2) the worst max |e_x| ratio to
manual over the 40, lowest first: one large loss now counts against a run, where the rule before
(standard set: wins, then the mean ratio) saw one lost win; (3) the standard set's mean max
|e_x| ratio. For the first ranked, the domain guard as shipped (`calibrate_boxes`' default
margin, both halves): it is adopted iff behind it the policy keeps every one of its wins.
``--standard-inputs`` (rule v3, docs/study/shipping_standard_inputs_rule.txt): each candidate also
runs on `StandardInputLoop` (what the nodes get from a stack's IMU and odometry) against the manual
weights there, and a condition counts as won only if it is won on both inputs; the worst ratio is
then over both. ``--bound-worst`` (rule v4, docs/study/shipping_bounded_worst_rule.txt): a candidate
whose worst ratio exceeds 1 (the target, max |e_x| ≤ manual everywhere) ranks after every one
that keeps it, whatever its wins; ``--rerank JSON`` applies a rule to the scores a ranking already
wrote (they are deterministic) instead of re-running the candidates. v4 also reports the first
ranked of v3 and of v4 on a fresh seeded set (`FRESH`), not chosen on. ``--fresh-ood`` (rule v5,
docs/study/shipping_fresh_ood_rule.txt, needs ``--bound-worst``): every candidate within v4's bound
whose policy file exists also runs a fresh seeded set of out-of-distribution manoeuvres
(`FRESH_OOD`: sine with dwell and step steer on μ and speeds beyond the training's) as deployed,
behind both halves of its domain guard calibrated on each input, on both inputs against manual on
the same inputs; among those, fewer spins where manual completes, then fewer cases above manual's
max |e_x| rank first, then v4's keys.

Usage: ``python scripts/ship_rank.py SWEEP_OR_POLICY… --controller-params paper
[--json docs/study/shipping_paper.json]``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from edge_validation import all_sets, runs_below
from ood_validation import drawn_held_out_cases, ratios_to_manual
from sideslip_shield_study import condition_sets, drawn_set, row_counts
from tqdm import tqdm
from tuner_study import validate_tuner

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_controller.sideslip_shield import shield_by_default
from tv_controller.standard_loop import StandardInputLoop
from tv_rl_tuner.domain_guard import (
    GUARD_INPUTS,
    calibrate_for_policy,
    guard_as_deployed,
)
from tv_rl_tuner.evaluation.evaluate import versus_manual
from tv_rl_tuner.evaluation.handling import run_case, steering_calibration
from tv_rl_tuner.tuners import DeployedPolicyTuner, PolicyTuner
from tv_sim.params import load_params

#: rule v4's bound on the worst max |e_x| ratio to manual: the target itself
WORST_RATIO_BOUND = 1.0
#: rule v4's fresh set (never used before it), reported for the firsts of v3 and v4
FRESH = {"n": 40, "seed": 31_337, "mu_range": (0.40, 0.60), "v0_kmh_range": (80.0, 130.0)}


#: rule v5's fresh out-of-distribution manoeuvres (drawn once, never used before it;
#: `ood_validation.drawn_held_out_cases`)
FRESH_OOD = {"n": 24, "seed": 60_601, "mu_range": (0.30, 1.00), "v0_kmh_range": (60.0, 120.0),
             "swd_factor_range": (1.0, 5.0), "step_fraction_range": (0.4, 1.0),
             "swd_share": 2.0 / 3.0}


def within_bound(row: dict) -> bool:
    """Whether a candidate keeps rule v4's bound: its worst ratio ≤ `WORST_RATIO_BOUND`."""
    return row["worst_ex_ratio"] <= WORST_RATIO_BOUND


def rank_key(row: dict) -> tuple[float, float, float]:
    """Most wins of the 40, then the lowest worst ratio, then the lowest standard mean ratio."""
    return (-row["wins"], row["worst_ex_ratio"], row["validation"]["mean_ex_ratio"])


def rank_key_bounded(row: dict) -> tuple[bool, float, float, float]:
    """Rule v4: the worst ratio within `WORST_RATIO_BOUND` first, then `rank_key`."""
    return (not within_bound(row), *rank_key(row))


def rank_key_unbounded_fallback(row: dict) -> tuple[float, float, float]:
    """Rule v4 when no candidate keeps the bound: the lowest worst ratio, then wins, then mean."""
    return (row["worst_ex_ratio"], -row["wins"], row["validation"]["mean_ex_ratio"])


def rank_key_fresh_ood(row: dict) -> tuple:
    """Rule v5: v4's bound first, then candidates with fresh-OOD scores (a policy file that
    still exists), fewer spins where manual completes, fewer cases above manual, then
    `rank_key`."""
    ood = row.get("fresh_ood")
    return (not within_bound(row), ood is None,
            ood["spins"] if ood else 0, ood["above_manual"] if ood else 0, *rank_key(row))


def rank(rows: list[dict], bound_worst: bool, fresh_ood: bool = False) -> list[dict]:
    """``rows`` ranked by rule v3 (or v2: the same keys), by v4 with ``bound_worst``, by v5
    with ``fresh_ood`` as well (rows carrying `ood_score`'s under ``fresh_ood``)."""
    if not bound_worst:
        return sorted(rows, key=rank_key)
    if any(within_bound(r) for r in rows):
        return sorted(rows, key=rank_key_fresh_ood if fresh_ood else rank_key_bounded)
    return sorted(rows, key=rank_key_unbounded_fallback)


def fresh_ood_cases() -> list:
    """`FRESH_OOD`'s cases (the steering calibration of the paper vehicle)."""
    return drawn_held_out_cases(steering_calibration(load_params("paper")), **FRESH_OOD)


def ood_references(preset: str, cases: list) -> dict[str, list[dict]]:
    """Per input (`GUARD_INPUTS`): the manual weights' metrics on every case."""
    vp, cp = load_params("paper"), load_controller_params(preset)
    loops = {"vehicle_state": ClosedLoop(vp, cp), "standard": StandardInputLoop(vp, cp)}
    return {i: [run_case(c, "manual", loops[i], vp).metrics for c in cases] for i in GUARD_INPUTS}


def ood_score(policy: Path, preset: str, cases: list, manual: dict[str, list[dict]]) -> dict:
    """The policy as deployed on ``cases``: behind both halves of its domain guard (calibrated
    on each input on the run's training distribution, `calibrate_boxes`' defaults) and the
    preset's default sideslip shield, on both inputs; max |e_x| ratios to ``manual``
    (`ood_references`), cases above manual, spins where manual completes."""
    vp, cp = load_params("paper"), load_controller_params(preset)
    tuner = DeployedPolicyTuner.from_checkpoint(policy)
    out: dict = {}
    for inputs in GUARD_INPUTS:
        boxes = calibrate_for_policy(policy, tuner, cp, preset, inputs=inputs)
        loop = StandardInputLoop(vp, cp) if inputs == "standard" else ClosedLoop(vp, cp)
        loop.set_sideslip_shield(shield_by_default(preset))
        guarded = guard_as_deployed(loop, tuner, boxes)
        ratios, spins = ratios_to_manual(cases, manual[inputs], loop, vp, guarded)
        out[inputs] = {"ex_ratios": ratios, "above_manual": sum(x > 1.0 + 1e-9 for x in ratios),
                       "spins": spins, "worst_ex_ratio": max(ratios),
                       "periods_replaced": guarded.replaced, "periods": guarded.periods}
    out["above_manual"] = sum(out[i]["above_manual"] for i in GUARD_INPUTS)
    out["spins"] = sum(out[i]["spins"] for i in GUARD_INPUTS)
    out["worst_ex_ratio"] = max(out[i]["worst_ex_ratio"] for i in GUARD_INPUTS)
    return out


def standard_references(preset: str, sets: dict) -> dict:
    """Per set: a `StandardInputLoop` of ``preset`` (node defaults) and the manual runs on it."""
    out = {}
    for name, conds in sets.items():
        loop = StandardInputLoop(controller_params=load_controller_params(preset))
        out[name] = (loop, [loop.run(c.mu, kmh_to_mps(c.v0_kmh), c.scenario)[1] for c in conds])
    return out


def score(policy: Path, preset: str, sets: dict, standard: dict | None = None) -> dict:
    """The policy alone on every set, and the rule's three keys; with ``standard``
    (`standard_references`) also on standard inputs, a condition then won iff won on both (v3)."""
    tuner = PolicyTuner.from_checkpoint(policy)
    row: dict = {"policy": str(policy)}
    both, worst = 0, []
    for name, conds in sets.items():
        tyre = validate_tuner(tuner, preset, conds)["rows"]
        row[name] = row_counts(tyre)
        worst.append(row[name]["worst_ex_ratio"])
        if standard is not None:
            loop, manual = standard[name]
            std = versus_manual(loop, tuner, conds, manual)
            won = sum(a["win"] and b["win"] for a, b in zip(tyre, std, strict=True))
            row[name]["standard_inputs"] = {**row_counts(std), "wins_on_both": won}
            worst.append(row[name]["standard_inputs"]["worst_ex_ratio"])
            both += won
    row["tyre_force_wins"] = sum(row[name]["wins"] for name in sets)
    row["wins"] = row["tyre_force_wins"] if standard is None else both
    row["worst_ex_ratio"] = max(worst)
    return row


def guard_keeps_wins(policy: Path, preset: str, sets: dict, wins: int) -> dict:
    """Wins (tyre forces) behind the shipped-style domain guard (both halves, calibrated on the
    run's training distribution as `ship_tuner.py` ships it), against ``wins`` without it."""
    cp = load_controller_params(preset)
    tuner = DeployedPolicyTuner.from_checkpoint(policy)
    boxes = calibrate_for_policy(policy, tuner, cp, preset)
    loop = ClosedLoop(controller_params=cp)
    guarded = guard_as_deployed(loop, tuner, boxes)
    per_set = {name: validate_tuner(guarded, preset, conds, loop) for name, conds in sets.items()}
    guarded_wins = sum(v["wins"] for v in per_set.values())
    return {"wins": guarded_wins, "adopted": guarded_wins >= wins,
            "periods_replaced": guarded.replaced, "periods": guarded.periods,
            **{name: {k: v[k] for k in ("wins", "mean_ex_ratio", "worst_ex_ratio")}
               for name, v in per_set.items()}}


#: what each rule ranks by, recorded with the shipped policy (`ship_tuner.py --rank`)
RANKING = {
    "v2": "most wins on the validation sets, then the lowest worst max|e_x| ratio, then the "
          "lowest standard mean ratio",
    "v3": "most wins on the validation sets on tyre forces and standard inputs both, then the "
          "lowest worst max|e_x| ratio over both, then the lowest standard mean ratio",
    "v4": f"worst max|e_x| ratio over the validation sets and both inputs <= {WORST_RATIO_BOUND} "
          "first, then most wins on both inputs, then the lowest worst ratio, then the lowest "
          "standard mean ratio",
    "v5": f"worst max|e_x| ratio over the validation sets and both inputs <= {WORST_RATIO_BOUND} "
          "first, then (among those whose policy file exists) the fewest spins where manual "
          "completes and then the fewest cases above manual's max|e_x| on the fresh "
          "out-of-distribution manoeuvres behind the guard on both inputs, then v4's keys",
    "v6": "v5's keys over the four validation sets (standard, low mu, high mu, low speed: 80 "
          "conditions) instead of the first two",
}
RULES = {"v2": "docs/study/shipping_worst_ratio_rule.txt",
         "v3": "docs/study/shipping_standard_inputs_rule.txt",
         "v4": "docs/study/shipping_bounded_worst_rule.txt",
         "v5": "docs/study/shipping_fresh_ood_rule.txt",
         "v6": "docs/study/shipping_all_sets_rule.txt"}


def fresh_report(policies: list[str], preset: str) -> dict:
    """Each policy on `FRESH`, tyre forces and standard inputs (v3's scores), by policy path."""
    sets = {"fresh_2026": drawn_set(FRESH)}
    standard = standard_references(preset, sets)
    return {p: score(Path(p), preset, sets, standard) for p in dict.fromkeys(policies)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("candidates", type=Path, nargs="*", help="tv sweep folders or policy files")
    ap.add_argument("--controller-params", default="paper", help="the candidates' preset")
    ap.add_argument("--standard-inputs", action="store_true",
                    help="rule v3 (docs/study/shipping_standard_inputs_rule.txt): a condition "
                         "counts as won iff won on tyre forces and on standard inputs")
    ap.add_argument("--bound-worst", action="store_true",
                    help="rule v4 (docs/study/shipping_bounded_worst_rule.txt, needs "
                         "--standard-inputs): candidates whose worst ratio exceeds "
                         f"{WORST_RATIO_BOUND} rank last")
    ap.add_argument("--fresh-ood", action="store_true",
                    help="rule v5 (docs/study/shipping_fresh_ood_rule.txt, needs --bound-worst): "
                         "candidates within the bound are also ranked on the fresh "
                         "out-of-distribution manoeuvres behind their guard")
    ap.add_argument("--all-sets", action="store_true",
                    help="rule v6 (docs/study/shipping_all_sets_rule.txt, needs --fresh-ood to "
                         "rank; scoring alone needs --bound-worst): all four validation sets, "
                         "80 conditions")
    ap.add_argument("--rerank", type=Path, nargs="+", default=None, metavar="JSON",
                    help="rank the scores of earlier --json files (merged; a policy scored in "
                         "two counts once) instead of running candidates")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    if args.bound_worst and not args.standard_inputs:
        ap.error("--bound-worst is rule v4, which scores on both inputs: add --standard-inputs")
    if args.fresh_ood and not args.bound_worst:
        ap.error("--fresh-ood is rule v5, which starts from v4's bound: add --bound-worst")
    if args.all_sets and not args.bound_worst:
        ap.error("--all-sets is rule v6, which starts from v4's bound: add --bound-worst")
    sets = all_sets() if args.all_sets else condition_sets()
    if args.rerank is not None:
        if args.candidates:
            ap.error("give candidates or --rerank, not both")
        scored = []
        for path in args.rerank:
            if not path.is_file():
                ap.error(f"no ranking file {path}")
            earlier = json.loads(path.read_text())
            if earlier.get("standard_inputs") != args.standard_inputs or \
                    earlier.get("controller_params") != args.controller_params:
                ap.error(f"{path} was scored with standard_inputs="
                         f"{earlier.get('standard_inputs')}, controller_params="
                         f"{earlier.get('controller_params')}; rerank it with the same")
            if earlier["sets"] != list(sets):
                ap.error(f"{path} was scored on other sets ({earlier['sets']})")
            seen = {r["policy"] for r in scored}
            scored += [r for r in earlier["ranked"] if r["policy"] not in seen]
    else:
        if not args.candidates:
            ap.error("give candidate folders or policies, or --rerank JSON")
        found = {c: runs_below(c) for c in args.candidates}
        for c, policies in found.items():
            if not policies:
                ap.error(f"no policy file at or below {c}")
        policies = [p for ps in found.values() for p in ps]
        standard = (standard_references(args.controller_params, sets) if args.standard_inputs
                    else None)
        scored = [score(p, args.controller_params, sets, standard)
                  for p in tqdm(policies, desc="candidates", unit="policy")]
    if args.fresh_ood:
        cases = fresh_ood_cases()
        manual = ood_references(args.controller_params, cases)
        within = [r for r in scored if within_bound(r)]
        for r in tqdm(within, desc="fresh OOD", unit="policy"):
            gone = not Path(r["policy"]).is_file()
            r["fresh_ood"] = None if gone else ood_score(Path(r["policy"]),
                                                         args.controller_params, cases, manual)
            if gone:
                tqdm.write(f"{r['policy']}: the policy file is gone, not a v5 candidate")
    rows = rank(scored, args.bound_worst, args.fresh_ood)
    n = sum(len(conds) for conds in sets.values())
    for i, r in enumerate(rows, 1):
        ood = r.get("fresh_ood")
        tail = "" if not ood else (f", fresh OOD {ood['above_manual']}/{2 * len(cases)} above "
                                   f"manual, {ood['spins']} spins, worst "
                                   f"{ood['worst_ex_ratio']:.3f}")
        print(f"{i:2d}. {r['wins']:2d}/{n} wins, worst ratio {r['worst_ex_ratio']:.3f}, "
              f"standard mean {r['validation']['mean_ex_ratio']:.3f}{tail}  {r['policy']}")
    best = rows[0]
    guard = guard_keeps_wins(Path(best["policy"]), args.controller_params, sets,
                             best["tyre_force_wins"])
    print(f"first: {best['policy']}; behind the domain guard {guard['wins']}/{n} wins (of "
          f"{best['tyre_force_wins']} on tyre forces alone) "
          f"({guard['periods_replaced']} of {guard['periods']} periods manual): guard "
          f"{'adopted' if guard['adopted'] else 'not adopted'}")
    rule = "v6" if args.all_sets else "v5" if args.fresh_ood else "v4" if args.bound_worst else \
        "v3" if args.standard_inputs else "v2"
    out = {"rule": RULES[rule], "ranking": RANKING[rule], "standard_inputs": args.standard_inputs,
           "controller_params": args.controller_params, "sets": list(sets), "ranked": rows,
           "first": best["policy"], "guard": guard}
    if args.fresh_ood:
        out["fresh_ood"] = {"set": FRESH_OOD, "cases": [c.__dict__ for c in cases]}
    if args.bound_worst and not args.fresh_ood and not args.all_sets:
        v3_first = rank(rows, bound_worst=False)[0]["policy"]
        out["fresh"] = {"set": FRESH, "v3_first": v3_first, "v4_first": best["policy"],
                        "scores": fresh_report([v3_first, best["policy"]],
                                               args.controller_params)}
        for name, key in (("v3", "v3_first"), ("v4", "v4_first")):
            r = out["fresh"]["scores"][out["fresh"][key]]
            print(f"fresh set, {name}'s first: {r['wins']}/{FRESH['n']} wins on both inputs, "
                  f"worst ratio {r['worst_ex_ratio']:.3f}, mean ratio tyre forces "
                  f"{r['fresh_2026']['mean_ex_ratio']:.3f}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=1) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
