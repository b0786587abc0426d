#!/usr/bin/env python3
"""Standard inputs against tyre-force inputs on the paper's 14 conditions (issue 14).

The paper's conditions (SPEC §7) are its 14 table cells — 7 μ at 100 km/h and 7 v0 at μ 0.4,
13 distinct — "plus the out-of-distribution case"; the summary counts the paper's conditions
and the OOD case separately (``paper_conditions``, ``ood``) besides all cases.

For each condition of ``make_grid("paper")`` and each of the manual and the shipped policy
weights, a lockstep ``tv launch --inputs standard`` (controller and tuner on ``/tv/odom`` +
``/tv/imu`` + ``/tv/driver_input``) is compared with the same run on the default inputs
(``/tv/vehicle_state``): max |e_x|, max |β| within ``--tolerance`` (5 %) and the same
termination. The default-input graph equals the in-process closed loop bit for bit
(tests/graph/test_lockstep_equivalence.py), so that loop is the reference unless
``--graph-reference`` launches it as well; ``--in-process`` replaces the standard-input graph by
its in-process reference (`tv_controller.standard_loop.StandardInputLoop`, equal to it bit for bit:
tests/graph/test_standard_inputs.py), which takes seconds instead of minutes, and
``--yaw-acceleration`` / ``--no-wheel-model`` select the controller's variants (in-process only).

Usage: ``python scripts/standard_inputs_check.py --json docs/standard_inputs.json``
Exit code 0 when every case passes, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_controller.sideslip_shield import shield_by_default
from tv_controller.standard_loop import StandardInputLoop
from tv_rl_tuner.evaluation.evaluate import EvalCondition, make_grid
from tv_rl_tuner.shipped import PAPER_REPRODUCTION_POLICY, shipped_policy
from tv_rl_tuner.tuners import DeployedPolicyTuner, schedule

WEIGHTS = ("manual", "policy")


def launch(cond: EvalCondition, weights: str, inputs: str, workdir: Path, policy: Path,
           preset: str = "paper") -> dict:
    """Metrics of one lockstep ``tv launch`` (its summary JSON)."""
    out = workdir / f"{cond.scenario}-{cond.mu}-{cond.v0_kmh}-{weights}-{inputs}"
    cmd = [sys.executable, "-m", "tv_bringup.cli", "launch", "--mode", "lockstep",
           "--controller-params", preset,
           "--scenario", cond.scenario, "--mu", str(cond.mu), "--v0", str(cond.v0_kmh),
           "--weights", weights, "--inputs", inputs, "--summary-json", str(out / "summary.json"),
           "--log-dir", str(out / "logs"),  # the policy alone (tv launch's guard default off)
           *(["--policy", str(policy), "--no-domain-guard"] if weights == "policy" else [])]
    s = launch_summary(cmd, out)
    return {"max_abs_ex": s["max_abs_ex"], "max_abs_beta_deg": s["max_abs_beta_deg"],
            "terminated": s["terminated"], "t_end": s["t_end"], "wall_s": s["wall_s"]}


def launch_summary(cmd: list[str], out: Path) -> dict:
    """Run one ``tv launch`` command whose ``--summary-json`` is ``out/summary.json``: its
    summary; RuntimeError (with the output's tail) if it failed or lost a state."""
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{res.stdout[-2000:]}{res.stderr[-2000:]}")
    s = json.loads((out / "summary.json").read_text())
    if s.get("lost_states"):
        raise RuntimeError(f"{out}: {s['lost_states']} lost states")
    return s


def in_process(loop: object, cond: EvalCondition, schedule: object) -> dict:
    _, m = loop.run(cond.mu, kmh_to_mps(cond.v0_kmh), cond.scenario, w_df=schedule)
    return {"max_abs_ex": m.max_abs_ex, "max_abs_beta_deg": m.max_abs_beta_deg,
            "terminated": m.terminated, "t_end": m.t_end}


def compare(ref: dict, std: dict, tolerance: float) -> dict:
    """Relative changes of max |e_x| and max |β| and whether the case passes."""
    d_ex = std["max_abs_ex"] / ref["max_abs_ex"] - 1.0
    d_beta = std["max_abs_beta_deg"] / ref["max_abs_beta_deg"] - 1.0
    ok = abs(d_ex) <= tolerance and abs(d_beta) <= tolerance and \
        std["terminated"] == ref["terminated"]
    return {"d_max_abs_ex": d_ex, "d_max_abs_beta": d_beta, "pass": bool(ok)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tolerance", type=float, default=0.05)
    ap.add_argument("--in-process", action="store_true",
                    help="standard inputs in-process (StandardInputLoop) instead of the graph")
    ap.add_argument("--graph-reference", action="store_true",
                    help="also launch the default-input graph (else: the in-process loop)")
    ap.add_argument("--yaw-acceleration", default="bdf2", choices=("bdf2", "backward"))
    ap.add_argument("--no-wheel-model", action="store_true",
                    help="T_act = the last command, anti-windup off (in-process only)")
    ap.add_argument("--controller-params", default="paper", metavar="NAME",
                    help="controller preset of every run (default: paper)")
    ap.add_argument("--policy", type=Path, default=None,
                    help="checkpoint of the policy weights (default: with the paper preset "
                         "the paper reproduction policy, ddpg_default.pt; otherwise the "
                         "preset's shipped policy)")
    ap.add_argument("--json", type=Path, default=None, help="write the table as JSON here")
    args = ap.parse_args()
    variant = args.yaw_acceleration != "bdf2" or args.no_wheel_model
    if variant and not args.in_process:
        ap.error("--yaw-acceleration/--no-wheel-model need --in-process (the launcher runs the "
                 "controller's defaults)")
    if args.policy is None:
        args.policy = PAPER_REPRODUCTION_POLICY if args.controller_params == "paper" else \
            shipped_policy(args.controller_params)
    cp = load_controller_params(args.controller_params)
    policy = DeployedPolicyTuner.from_checkpoint(args.policy)
    schedules = {"manual": None, "policy": schedule(policy)}
    # what tv launch runs: the policy behind the sideslip shield with a preset whose tuner has
    # it by default (the manual W_df is never predicted, so the manual runs are the same)
    shield = shield_by_default(args.controller_params)
    std_loop = StandardInputLoop(controller_params=cp, yaw_acceleration=args.yaw_acceleration,
                                 wheel_model=not args.no_wheel_model)
    ref_loop = ClosedLoop(controller_params=cp)
    std_loop.set_sideslip_shield(shield)
    ref_loop.set_sideslip_shield(shield)
    rows = []
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="tv-standard-") as tmp:
        for cond in make_grid("paper").conditions():
            for weights in WEIGHTS:
                ref = launch(cond, weights, "vehicle_state", Path(tmp), args.policy,
                             args.controller_params) if args.graph_reference else \
                    in_process(ref_loop, cond, schedules[weights])
                std = in_process(std_loop, cond, schedules[weights]) if args.in_process \
                    else launch(cond, weights, "standard", Path(tmp), args.policy,
                                args.controller_params)
                row = {"scenario": cond.scenario, "mu": cond.mu, "v0_kmh": cond.v0_kmh,
                       "weights": weights, "vehicle_state": ref, "standard": std,
                       **compare(ref, std, args.tolerance)}
                rows.append(row)
                print(f"{cond.scenario:6} μ {cond.mu:<4} {cond.v0_kmh:5.0f} km/h {weights:6} "
                      f"max|e_x| {ref['max_abs_ex']:8.2f} → {std['max_abs_ex']:8.2f} N "
                      f"({row['d_max_abs_ex']:+6.1%})  max|β| {ref['max_abs_beta_deg']:.3f} → "
                      f"{std['max_abs_beta_deg']:.3f}° ({row['d_max_abs_beta']:+6.1%})  "
                      f"spun {ref['terminated']!s:5} → {std['terminated']!s:5} "
                      f"{'ok' if row['pass'] else 'FAIL'}", flush=True)
    n_pass = sum(r["pass"] for r in rows)
    summary = {"tolerance": args.tolerance, "standard": "in-process" if args.in_process else
               "graph (tv launch --inputs standard, lockstep)",
               "reference": "graph (tv launch, lockstep)" if args.graph_reference else
               "in-process ClosedLoop (= the default-input graph bit for bit)",
               "yaw_acceleration": args.yaw_acceleration, "wheel_model": not args.no_wheel_model,
               "controller_params": args.controller_params, "policy": args.policy.name,
               "sideslip_shield": shield,
               "passed": n_pass, "cases": len(rows),
               **{part: {"passed": sum(r["pass"] for r in rs), "cases": len(rs)}
                  for part, rs in (("paper_conditions", [r for r in rows
                                                         if r["scenario"] == "paper"]),
                                   ("ood", [r for r in rows if r["scenario"] != "paper"]))},
               "max_abs_d_max_abs_ex": float(np.max(np.abs([r["d_max_abs_ex"] for r in rows]))),
               "max_abs_d_max_abs_beta": float(np.max(np.abs([r["d_max_abs_beta"]
                                                              for r in rows]))),
               "wall_s": round(time.monotonic() - t0, 1)}
    pc, ood = summary["paper_conditions"], summary["ood"]
    print(f"{n_pass} of {len(rows)} cases within {args.tolerance:.0%} with the same termination "
          f"({summary['wall_s']} s): the paper's conditions {pc['passed']} of {pc['cases']} "
          f"(13 distinct × manual/policy), the OOD case {ood['passed']} of {ood['cases']}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"summary": summary, "rows": rows}, indent=1) + "\n")
    return 0 if n_pass == len(rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
