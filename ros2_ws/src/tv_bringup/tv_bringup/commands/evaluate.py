"""``tv eval``: DDPG, GA and manual tuners on the SPEC §7 conditions; tables, JSON, figures.

Example::

    tv eval --policy runs/ddpg-0/checkpoint.pt --ga runs/ga-0.json --json eval.json --plots figs

Without ``--policy`` the shipped policy ``tv_rl_tuner/policies/ddpg_default.pt`` is used if it
exists (``--no-policy`` skips DDPG); without ``--ga`` the GA row is left out. Prints the two
paper tables (max |e_x| per condition, rows per tuner, ratios to manual) and the OOD case.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from tv_bringup.arguments import (
    add_controller_params,
    controller_params,
    guard_boxes,
    input_file,
    load_policy,
    output_dir,
    output_file,
)
from tv_bringup.errors import CliError, reading
from tv_rl_tuner.evaluation.evaluate import GRIDS, evaluate, format_tables
from tv_rl_tuner.shipped import SHIPPED_POLICY, shipped_ga, shipped_policy
from tv_rl_tuner.tuners import ManualTuner, Tuner, load_ga_result

DEFAULT_POLICY = SHIPPED_POLICY


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", type=input_file, default=None,
                        help="DDPG checkpoint (default: the shipped policy of --controller-params)")
    parser.add_argument("--no-policy", action="store_true", help="evaluate GA and manual only")
    parser.add_argument("--ga", type=input_file, default=None,
                        help="GA result JSON from 'tv ga' (default: the shipped result of "
                        "--controller-params, if any)")
    parser.add_argument("--no-ga", action="store_true", help="leave the GA row out")
    parser.add_argument("--json", type=output_file, default=None, help="write eval.json here")
    parser.add_argument("--plots", type=output_dir, default=None,
                        help="write the PNG figures here")
    parser.add_argument("--reward-csv", type=input_file, default=None,
                        help="training returns CSV: also plot the reward curve")
    parser.add_argument("--objective", choices=("relative", "paper"), default="relative",
                        help="the objective of the rows' 'objective' value (default: %(default)s)")
    parser.add_argument("--sideslip-shield", action=argparse.BooleanOptionalAction,
                        default=None,
                        help="beyond the paper: run the DDPG row behind the controller's "
                        "sideslip shield (a period whose one-period model prediction has a "
                        "larger peak |β| with the policy's W_df than with the manual one runs on "
                        "the manual W_df; default: on with the envelope preset, off with paper)")
    add_controller_params(parser, "of every run")
    parser.add_argument("--domain-guard", action="store_true",
                        help="run DDPG behind its domain guard, both halves, as tv launch "
                        "--weights policy deploys a policy with a guard file (POLICY.guard.json; "
                        "calibrated now if there is none; beyond the paper, docs/design.md); "
                        "default: the policy alone, as the paper evaluates it")
    parser.add_argument("--grid", choices=GRIDS, default="paper",
                        help="paper: all SPEC §7 conditions; tiny: one μ and one v0 (tests)")


def _git_revision() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=5, cwd=Path(__file__).resolve().parent)
    except (OSError, subprocess.SubprocessError):
        return None
    return (out.stdout.strip() or None) if out.returncode == 0 else None


def build_tuners(args: argparse.Namespace, controller_params: object = None) -> list[Tuner]:
    """DDPG (if any), GA (if any), manual; a `CliError` for a checkpoint that is not one or does
    not fit ``controller_params`` (`load_policy`), GAResultError for a bad GA result."""
    tuners: list[Tuner] = []
    policy = args.policy
    if policy is None and not args.no_policy:
        policy = shipped_policy(args.controller_params)
    ga = args.ga if args.ga is not None else shipped_ga(args.controller_params)
    if policy is not None and not args.no_policy:
        tuners.append(load_policy(policy, controller_params))
    if ga is not None and not getattr(args, "no_ga", False):
        with reading(ga, "--ga"):
            tuners.append(load_ga_result(ga))
    tuners.append(ManualTuner())
    return tuners


def main(args: argparse.Namespace) -> int:
    from tv_controller.closed_loop import ClosedLoop
    cp = controller_params(args.controller_params)
    tuners = build_tuners(args, cp)
    t0 = time.perf_counter()
    from tv_controller.sideslip_shield import shield_flag

    shield = shield_flag(args.sideslip_shield, args.controller_params)
    shielded = [t.name for t in tuners if t.name == "DDPG"] if shield else []
    guards = {}
    if args.domain_guard:
        policy = next((t for t in tuners if t.name == "DDPG"), None)
        if policy is None:
            raise CliError("--domain-guard needs a policy (not --no-policy)")
        guards["DDPG"] = guard_boxes(args.policy or shipped_policy(args.controller_params),
                                     policy, cp, args.controller_params)
    ev = evaluate(tuners, args.grid, loop=ClosedLoop(controller_params=cp),
                  objective=args.objective, shielded=shielded, guards=guards)
    wall = time.perf_counter() - t0
    print(format_tables(ev))
    if shielded:
        print("DDPG ran behind the controller's sideslip shield (the default with "
              f"{args.controller_params}; --no-sideslip-shield: the policy alone)",
              file=sys.stderr)
    if guards:
        print("DDPG ran behind its domain guard (--domain-guard), as tv launch deploys it",
              file=sys.stderr)
    print(f"\n{len(ev.runs)} runs ({', '.join(ev.tuners)}) in {wall:.1f} s", file=sys.stderr)
    if args.json is not None:
        data = {
            "conditions": ev.rows(),
            "grid": args.grid,
            "controller_params": args.controller_params,
            "sideslip_shield": shielded,
            "domain_guard": list(guards),
            "tuners": [t.describe() for t in tuners],
            "git_revision": _git_revision(),
            "wall_time_s": wall,
        }
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(data, indent=2) + "\n")
        print(f"wrote {args.json}", file=sys.stderr)
    if args.plots is not None:
        from tv_rl_tuner.evaluation.plots import make_figures, plot_reward_curve

        g = ev.grid
        titles = {"mu0.4_v100": "μ = 0.4, 100 km/h, paper manoeuvre",
                  "ood": f"OOD: μ = {g.ood.mu:g}, {g.ood.v0_kmh:g} km/h, {g.ood.scenario}"}
        paths = make_figures(ev.figure_traces(), args.plots, titles)
        if args.reward_csv is not None:
            paths.append(plot_reward_curve(args.reward_csv, args.plots / "reward_curve.png"))
        print(f"wrote {len(paths)} figures to {args.plots}", file=sys.stderr)
    return 0
