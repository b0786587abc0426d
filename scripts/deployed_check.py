#!/usr/bin/env python3
"""What ``tv launch --weights policy`` deploys by default, through the node graph, against the
manual weights (issue 13's out-of-distribution target is stated "via ``tv launch`` with the
policy node"): the shipped policy of a preset with tv launch's defaults — behind its domain
guard when the policy has a guard file for the inputs (`supervisor.launch_guard`), behind the
sideslip shield where the preset runs it — on

- the paper's 13 distinct test conditions and SPEC §7's OOD case (reported, not chosen on),
- the 14 held-out manoeuvres of `ood_validation.py` (sine with dwell and step steer at 100 km/h,
  the six of session 10 and the eight gentle ones of session 15), not trained on;
- with ``--fresh-ood`` also shipping rule v5's 24 drawn manoeuvres (`ship_rank.FRESH_OOD`: μ
  0.3–1.0, 60–120 km/h, sine with dwell and step steer), not trained on either.

Each case is one lockstep ``tv launch`` (``--summary-json``); the manual run is the in-process
baseline ``tv launch`` prints beside it (the same scenario, vehicle and preset; the lockstep
graph equals the in-process loop bit for bit, tests/graph). Per case: max |e_x|, max |β| and
RMS e_y as ratios to manual, spins where manual completes, and the control steps the guard and
the shield gave to manual. ``--no-domain-guard`` measures the policy alone the same way.

Usage: ``python scripts/deployed_check.py --controller-params paper [--no-domain-guard]
[--fresh-ood] [--json docs/study/deployed_paper.json]``
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from ood_validation import gentle_held_out_cases, held_out_cases
from standard_inputs_check import launch_summary
from tqdm import tqdm

from tv_rl_tuner.evaluation.evaluate import make_grid
from tv_rl_tuner.evaluation.handling import (
    STEP_DURATION,
    SWD_DURATION,
    SWD_DWELL,
    SWD_FREQ,
    SWD_T0,
    Case,
    steering_calibration,
)
from tv_sim.params import load_params


def launch_options(case: Case, steering_ratio: float) -> list[str]:
    """``tv launch`` options that run ``case`` as `handling.run_case` runs it in-process."""
    opts = ["--mu", str(case.mu), "--v0", str(case.v0_kmh)]
    if case.kind in ("paper", "ood"):
        return ["--scenario", case.kind, *opts]
    args = {"amplitude_deg": case.amplitude_deg, "t0": SWD_T0, "steering_ratio": steering_ratio}
    if case.kind == "sine_with_dwell":
        args.update(frequency=SWD_FREQ, dwell=SWD_DWELL)
    duration = SWD_DURATION if case.kind == "sine_with_dwell" else STEP_DURATION
    return ["--scenario", case.kind, *opts, "--duration", str(duration),
            *[x for k, v in args.items() for x in ("--manoeuvre-arg", f"{k}={v}")]]


def run(case: Case, preset: str, guard: bool | None, steering_ratio: float,
        workdir: Path) -> dict:
    """One lockstep ``tv launch --weights policy`` of ``case``: the deployed run against the
    in-process manual run."""
    out = workdir / case.key
    cmd = [sys.executable, "-m", "tv_bringup.cli", "launch", "--mode", "lockstep",
           "--controller-params", preset, "--weights", "policy",
           *launch_options(case, steering_ratio),
           *([] if guard is None else ["--domain-guard" if guard else "--no-domain-guard"]),
           "--summary-json", str(out / "summary.json"), "--log-dir", str(out / "logs")]
    s = launch_summary(cmd, out)
    manual = s["comparison"]["manual"]
    return {"case": case.key, "kind": case.kind, "mu": case.mu, "v0_kmh": case.v0_kmh,
            "amplitude_deg": case.amplitude_deg,
            **{f"{k}": s[k] for k in ("max_abs_ex", "max_abs_beta_deg", "rms_ey", "terminated")},
            "manual": {k: manual[k] for k in ("max_abs_ex", "max_abs_beta_deg", "rms_ey",
                                               "terminated")},
            "ex_ratio": s["max_abs_ex"] / manual["max_abs_ex"],
            "beta_ratio": s["max_abs_beta_deg"] / manual["max_abs_beta_deg"],
            "ey_ratio": s["rms_ey"] / manual["rms_ey"],
            "spin_where_manual_completes": bool(s["terminated"] and not manual["terminated"]),
            "manual_w_df_steps": s.get("manual_w_df_steps", 0), "control_steps":
            s["control_steps"]}


def counts(rows: list[dict]) -> dict:
    """How many rows are above manual on each metric, and spin where manual completes."""
    return {"n": len(rows),
            "ex_above_manual": sum(r["ex_ratio"] > 1.0 for r in rows),
            "beta_above_manual": sum(r["beta_ratio"] > 1.0 for r in rows),
            "ey_above_manual": sum(r["ey_ratio"] > 1.0 for r in rows),
            "spins_where_manual_completes": sum(r["spin_where_manual_completes"] for r in rows),
            "worst_ex_ratio": max(r["ex_ratio"] for r in rows),
            "mean_ex_ratio": sum(r["ex_ratio"] for r in rows) / len(rows),
            "manual_w_df_steps": sum(r["manual_w_df_steps"] for r in rows)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--controller-params", default="paper", choices=("paper", "envelope"),
                    help="the preset whose shipped policy runs (default: %(default)s)")
    ap.add_argument("--domain-guard", action=argparse.BooleanOptionalAction, default=None,
                    help="passed to tv launch (default: neither, tv launch's default)")
    ap.add_argument("--fresh-ood", action="store_true",
                    help="also shipping rule v5's 24 drawn out-of-distribution manoeuvres")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    vp = load_params("paper")
    cal = steering_calibration(vp)
    test = make_grid("paper").conditions()  # the 13 distinct, then the OOD case
    sets = {"test": [Case(c.scenario, c.mu, c.v0_kmh) for c in test],
            "held_out": held_out_cases(cal) + gentle_held_out_cases(cal)}
    if args.fresh_ood:
        from ship_rank import fresh_ood_cases

        sets["fresh_ood"] = fresh_ood_cases()
    rows: dict[str, list[dict]] = {}
    with tempfile.TemporaryDirectory(prefix="deployed-") as tmp:
        for name, cases in sets.items():
            rows[name] = [run(c, args.controller_params, args.domain_guard, vp.steering_ratio,
                              Path(tmp)) for c in tqdm(cases, desc=name, unit="launch")]
    in_distribution = [r for r in rows["test"] if r["kind"] == "paper"]
    doc = {"command": " ".join(sys.argv), "controller_params": args.controller_params,
           "domain_guard": args.domain_guard, "calibration": cal,
           "summary": {"test_conditions": counts(in_distribution),
                       "ood_case": counts([r for r in rows["test"] if r["kind"] == "ood"]),
                       **{name: counts(rows[name]) for name in sets if name != "test"}},
           "rows": rows}
    print(json.dumps(doc["summary"], indent=1))
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
