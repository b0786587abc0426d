#!/usr/bin/env python3
"""Validation of trained tuners against the manual tuning (issue 13): the measurement that chooses
the learner settings and the shipped policy — never the paper's 14 test conditions.

For every run folder of one or more ``tv sweep`` outputs (or ``tv train`` folders), the policy
runs with the controller preset it was trained with on the **validation conditions** — the
``tv bench train`` evaluation conditions (10 draws from the training distribution, seed 12345)
plus 10 more (seed 54321), all disjoint from the test table — next to the manual weights. Per
condition: the ratios to manual of max |e_x|, the change of max |β| (°) and of RMS e_y (N), and a
"win without a trade" when max |e_x| ≤ manual, max |β| ≤ manual and RMS e_y ≤ manual.

Per setting (over seeds): median and spread (min … max) of the wins and of the mean e_x ratio.
The shipped policy of a preset is the run with the most wins, then the lowest mean e_x ratio,
among the runs with the observation ``--ship-observation PRESET=OBS`` asks for (the shipped
``envelope`` policy is deployed next to vehicle stacks, so it must not depend on where a stack's
odometry frame starts: ``envelope=no_pose``; with the paper's observation an odom origin 200 m
away made its max |e_x| 2.4× manual on these validation conditions, scripts/odom_frame_check.py).

``--mu-range``/``--v0-range`` draw the 20 validation conditions (same seeds) from a wider
training distribution instead (``tv train --mu-range --v0-range``): the comparison of training
ranges, docs/study/validation_wide.json, validates every run on the wider range.

Usage of record (docs/study/validation.json): ``python scripts/tuner_study.py SWEEPS…
--ship-observation envelope=no_pose --json docs/study/validation.json``.

Usage: ``python scripts/tuner_study.py runs/sweep-envelope runs/sweep-paper --json out.json``
"""

from __future__ import annotations

import argparse
import functools
import json
import statistics
from pathlib import Path

import numpy as np
from tqdm import tqdm

from tv_bringup.arguments import range_arg
from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_rl_tuner.env.environment import MU_RANGE, V0_KMH_RANGE
from tv_rl_tuner.env.objective import RELATIVE_TERMS
from tv_rl_tuner.env.spaces import OBSERVATIONS, observation_name
from tv_rl_tuner.evaluation.evaluate import EvalCondition, validation_conditions, versus_manual
from tv_rl_tuner.rl.ddpg import DDPGConfig
from tv_rl_tuner.tuners import PolicyTuner, Tuner


@functools.cache
def preset_loop(preset: str) -> ClosedLoop:
    """One closed loop per controller preset (a run resets it)."""
    return ClosedLoop(controller_params=load_controller_params(preset))


@functools.cache
def manual_metrics(preset: str, cond: EvalCondition):
    """The manual run of ``cond`` with ``preset``: the same for every policy, so run once."""
    return preset_loop(preset).run(cond.mu, kmh_to_mps(cond.v0_kmh), cond.scenario)[1]


def validate(policy_path: Path, preset: str, conditions: list[EvalCondition],
             loop: ClosedLoop | None = None) -> dict:
    """The policy against manual on ``conditions`` with controller preset ``preset``; the
    policy's runs on ``loop`` if given (e.g. behind the sideslip shield), else the preset's."""
    return validate_tuner(PolicyTuner.from_checkpoint(policy_path), preset, conditions, loop)


def validate_tuner(tuner: Tuner, preset: str, conditions: list[EvalCondition],
                   loop: ClosedLoop | None = None) -> dict:
    """`validate` for any tuner (e.g. a GA result's constant W_df, `scripts/ga_study.py`)."""
    loop = loop or preset_loop(preset)
    rows = versus_manual(loop, tuner, conditions,
                         [manual_metrics(preset, cond) for cond in conditions])
    return {"wins": sum(r["win"] for r in rows), "n": len(rows),
            "mean_ex_ratio": float(np.mean([r["ex_ratio"] for r in rows])),
            "worst_ex_ratio": float(max(r["ex_ratio"] for r in rows)),
            "worst_dbeta_deg": float(max(r["dbeta_deg"] for r in rows)),
            "worst_drms_ey": float(max(r["drms_ey"] for r in rows)),
            "spins": sum(r["terminated"] for r in rows), "rows": rows}


def runs_of(folder: Path) -> list[Path]:
    """Every trained run below ``folder`` (a folder holding policy.pt and config.json)."""
    return sorted(p.parent for p in folder.rglob("policy.pt")
                  if (p.parent / "config.json").is_file())


def preset_observation(text: str) -> tuple[str, str]:
    """``--ship-observation PRESET=OBS`` → (preset, observation variant)."""
    preset, sep, observation = text.partition("=")
    if not sep or not preset or observation not in OBSERVATIONS:
        raise argparse.ArgumentTypeError(
            f"expected PRESET=OBS with OBS one of {', '.join(OBSERVATIONS)}, got {text!r}")
    return preset, observation


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folders", type=Path, nargs="+", help="tv sweep / tv train output folders")
    ap.add_argument("--json", type=Path, default=None, help="write the study here")
    ap.add_argument("--ship-observation", action="append", default=[], metavar="PRESET=OBS",
                    type=preset_observation,
                    help="pick the shipped policy of PRESET among runs with observation OBS "
                         "(repeatable; default: any observation)")
    ap.add_argument("--mu-range", type=range_arg, default=None, metavar="LO,HI",
                    help="draw the validation conditions from this μ range, as tv train's "
                         "(default: the paper's training distribution, 0.4,0.6)")
    ap.add_argument("--v0-range", type=range_arg, default=None, metavar="LO,HI",
                    help="… and this v0 range in km/h (default 80,130)")
    args = ap.parse_args()
    conditions = validation_conditions(args.mu_range, args.v0_range)
    runs = [r for f in args.folders for r in runs_of(f)]
    if not runs:
        ap.error("no trained runs (policy.pt + config.json) below the given folders")
    results = []
    for run in tqdm(runs, desc="validation", unit="run"):
        cfg = json.loads((run / "config.json").read_text())
        preset = str(cfg.get("controller_params") or "paper")
        objective = str((cfg.get("env") or {}).get("objective") or "paper")
        terms = (cfg.get("env") or {}).get("objective_terms")  # absent before the option:
        if terms is None and objective == "relative":  # those runs had the default terms
            terms = list(RELATIVE_TERMS)
        setting = {"controller_params": preset, "objective": objective,
                   "objective_terms": terms if objective == "relative" else None,
                   "action_cost": (cfg.get("env") or {}).get("action_cost", 0.0),
                   "reward_scale": cfg["ddpg"]["reward_scale"],
                   "noise_sigma": cfg["ddpg"]["noise_sigma"],
                   "noise_sigma_decay": cfg["ddpg"]["noise_sigma_decay"],
                   "gamma": cfg["ddpg"].get("gamma", DDPGConfig.gamma),
                   "initial_action": cfg["ddpg"].get("initial_action"),
                   "observation": observation_name(cfg["ddpg"]["obs_scale"]) or "custom",
                   "mu_range": (cfg.get("env") or {}).get("mu_range", list(MU_RANGE)),
                   "v0_kmh_range": (cfg.get("env") or {}).get("v0_kmh_range",
                                                              list(V0_KMH_RANGE))}
        v = validate(run / "policy.pt", preset, conditions)
        results.append({"run": str(run), "seed": cfg.get("seed"), "setting": setting, **v})
    groups: dict[str, list[dict]] = {}
    for r in results:
        groups.setdefault(json.dumps(r["setting"], sort_keys=True), []).append(r)
    summary = []
    for key, rs in groups.items():
        wins = [r["wins"] for r in rs]
        ratio = [r["mean_ex_ratio"] for r in rs]
        summary.append({"setting": json.loads(key), "n_seeds": len(rs),
                        "wins_median": statistics.median(wins), "wins_min": min(wins),
                        "wins_max": max(wins), "mean_ex_ratio_median": statistics.median(ratio),
                        "mean_ex_ratio_min": min(ratio), "mean_ex_ratio_max": max(ratio),
                        "spins": sum(r["spins"] for r in rs)})
        print(f"{json.loads(key)}: {len(rs)} seeds, wins median {statistics.median(wins)} "
              f"[{min(wins)}…{max(wins)}] of {rs[0]['n']}, mean e_x ratio median "
              f"{statistics.median(ratio):.3f} [{min(ratio):.3f}…{max(ratio):.3f}], "
              f"spins {sum(r['spins'] for r in rs)}")
    required = dict(args.ship_observation)
    best = {}
    for r in results:
        p = r["setting"]["controller_params"]
        if required.get(p, r["setting"]["observation"]) != r["setting"]["observation"]:
            continue
        key = (r["wins"], -r["mean_ex_ratio"])
        if p not in best or key > best[p][0]:
            best[p] = (key, r)
    for p, (_, r) in best.items():
        print(f"best {p}: {r['run']} (wins {r['wins']}/{r['n']}, mean e_x ratio "
              f"{r['mean_ex_ratio']:.3f}, worst Δβ {r['worst_dbeta_deg']:+.3f}°, "
              f"worst ΔRMS e_y {r['worst_drms_ey']:+.1f} N)")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({
            "validation_conditions": [{"mu": c.mu, "v0_kmh": c.v0_kmh} for c in conditions],
            "settings": summary, "runs": results,
            "best": {p: r["run"] for p, (_, r) in best.items()}}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
