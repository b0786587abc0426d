#!/usr/bin/env python3
"""Held-out manoeuvres for tuners trained on the paper manoeuvre: a look at behaviour outside the
training distribution that is *not* the handling suite (issue 13's out-of-distribution test).

The handling suite (`tv handling`) runs FMVSS 126 sine with dwell and ISO 7401 step steer at
80 km/h. These cases run the same manoeuvres at 100 km/h (sine with dwell on μ 0.5 and 0.7 at
2A and 4A, step steer on μ 0.5 and 0.8; A from the same slowly-increasing-steer calibration), so
a learner setting can be compared out of distribution without looking at the test. Per policy
(its training preset from the run's config.json, else ``--controller-params``): max |e_x| as a
ratio to the manual weights on the same case, spins where manual completes.

Usage: ``python scripts/ood_validation.py RUN_DIR… [--json P]`` (folders with policy.pt)
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

from tqdm import tqdm

from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_rl_tuner.evaluation.handling import Case, run_case, steering_calibration
from tv_rl_tuner.tuners import PolicyTuner
from tv_sim.params import load_params

SPEED_KMH = 100.0


def held_out_cases(calibration: dict[str, float]) -> list[Case]:
    """The six held-out cases (module docstring)."""
    a = calibration["A_deg"]
    cases = [Case("sine_with_dwell", mu, SPEED_KMH, k * a, k) for mu in (0.5, 0.7)
             for k in (2.0, 4.0)]
    return cases + [Case("step_steer", mu, SPEED_KMH, calibration["step_deg"])
                    for mu in (0.5, 0.8)]


def gentle_held_out_cases(calibration: dict[str, float]) -> list[Case]:
    """Eight gentle held-out cases at 100 km/h (added in session 15, docs/study/steer_box_rule.txt,
    after the handling suite had shown its misses in gentle sine with dwell at 80 km/h): sine
    with dwell at 1.0A and 1.5A on μ 0.5, 0.75 and 0.9; step steer to half the ISO 7401 angle on
    μ 0.5 and 0.9. None is a handling-suite case (the suite runs at 80 km/h)."""
    a = calibration["A_deg"]
    cases = [Case("sine_with_dwell", mu, SPEED_KMH, round(k * a, 1), k) for mu in (0.5, 0.75, 0.9)
             for k in (1.0, 1.5)]
    return cases + [Case("step_steer", mu, SPEED_KMH, round(calibration["step_deg"] / 2, 1))
                    for mu in (0.5, 0.9)]


def drawn_held_out_cases(calibration: dict[str, float], n: int, seed: int,
                         mu_range: tuple[float, float], v0_kmh_range: tuple[float, float],
                         swd_factor_range: tuple[float, float],
                         step_fraction_range: tuple[float, float],
                         swd_share: float) -> list[Case]:
    """``n`` held-out cases drawn with ``seed`` (shipping rule v5's fresh set, `ship_rank.py
    --fresh-ood`): each a sine with dwell with probability ``swd_share`` (amplitude a factor
    from ``swd_factor_range`` times A), else a step steer (a fraction from
    ``step_fraction_range`` of the ISO 7401 angle), on μ and v0 (km/h) uniform in their
    ranges; amplitudes to 0.1°, μ to 0.01, v0 to 1 km/h."""
    import numpy as np

    rng = np.random.default_rng(seed)
    cases = []
    for _ in range(n):
        swd = bool(rng.uniform() < swd_share)
        mu = round(float(rng.uniform(*mu_range)), 2)
        v0 = float(round(rng.uniform(*v0_kmh_range)))
        if swd:
            k = round(float(rng.uniform(*swd_factor_range)), 2)
            cases.append(Case("sine_with_dwell", mu, v0, round(k * calibration["A_deg"], 1), k))
        else:
            f = float(rng.uniform(*step_fraction_range))
            cases.append(Case("step_steer", mu, v0, round(f * calibration["step_deg"], 1)))
    return cases


def ratios_to_manual(cases: list[Case], manual: list[dict], loop: ClosedLoop, vp: object,
                     tuner: object) -> tuple[list[float], int]:
    """``tuner`` on every case on ``loop``: its max |e_x| as a ratio to ``manual`` (the manual
    weights' metrics on the same cases, `run_case`), and the spins where manual completes."""
    ratios, spins = [], 0
    for case, m in zip(cases, manual, strict=True):
        r = run_case(case, "DDPG", loop, vp, tuner).metrics
        ratios.append(r["max_abs_ex"] / m["max_abs_ex"])
        spins += int(bool(r["terminated"]) and not m["terminated"])
    return ratios, spins


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", type=Path, nargs="+", help="run folders holding policy.pt")
    ap.add_argument("--controller-params", default="envelope",
                    help="preset of runs without a config.json (default envelope)")
    ap.add_argument("--json", type=Path, default=None, help="write the rows here")
    args = ap.parse_args()
    vp = load_params("paper")
    cases = held_out_cases(steering_calibration(vp))
    loops: dict[str, ClosedLoop] = {}
    manuals: dict[str, list[dict]] = {}  # the same for every policy of a preset
    out = []
    for run in tqdm(args.runs, desc="held-out manoeuvres", unit="run"):
        cfg_path = run / "config.json"
        preset = args.controller_params
        if cfg_path.is_file():
            preset = str(json.loads(cfg_path.read_text()).get("controller_params") or preset)
        if preset not in loops:
            loops[preset] = ClosedLoop(controller_params=load_controller_params(preset))
        loop = loops[preset]
        tuner = PolicyTuner.from_checkpoint(run / "policy.pt")
        if preset not in manuals:
            manuals[preset] = [run_case(case, "manual", loop, vp).metrics for case in cases]
        ratios, spins = ratios_to_manual(cases, manuals[preset], loop, vp, tuner)
        out.append({"run": str(run), "preset": preset, "ex_ratios": ratios,
                    "median_ex_ratio": statistics.median(ratios),
                    "worse_than_manual": sum(r > 1.0 for r in ratios), "n": len(ratios),
                    "spins_where_manual_completes": spins})
        tqdm.write(f"{run}: max |e_x| / manual {' '.join(f'{r:.2f}' for r in ratios)} (median "
              f"{statistics.median(ratios):.2f}, worse in {out[-1]['worse_than_manual']}/"
              f"{len(ratios)}), spins {spins}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"cases": [c.__dict__ for c in cases], "runs": out},
                                        indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
