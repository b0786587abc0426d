"""``tv handling``: the handling suite — FMVSS 126 sine with dwell, ISO 7401 step steer, the paper's
14 conditions and the out-of-distribution case — for no TV, the ``paper`` and ``envelope``
controllers with manual weights, the preset under test and optionally a policy (in-process).

Example::

    tv handling --controller-params envelope --json runs/handling.json --plots runs/handling
    tv handling --policy policies/ddpg_envelope.pt --guard --json runs/handling_guard.json

Prints one table per manoeuvre and the stability-envelope targets (pass/fail with the numbers).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from tv_bringup.arguments import (
    add_controller_params,
    controller_params,
    guard_boxes,
    input_file,
    load_policy,
    nonempty,
    output_dir,
    output_file,
)
from tv_bringup.errors import CliError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_controller_params(parser, "under test")
    parser.add_argument("--policy", type=input_file, default=None, metavar="CKPT",
                        help="also run this DDPG checkpoint with the preset under test")
    parser.add_argument("--guard", action="store_true",
                        help="run the policy behind the domain guard: manual W_df in agent "
                        "periods whose observation, and for the rest of a period after a "
                        "control step whose error and state, leave the boxes the policy meets "
                        "on its training distribution (beyond the paper; the policy's "
                        "POLICY.guard.json if there is one, else calibrated now; "
                        "tv_rl_tuner.domain_guard)")
    parser.add_argument("--sideslip-shield", action=argparse.BooleanOptionalAction,
                        default=None,
                        help="run the policy behind the controller's sideslip shield (beyond "
                        "the paper; tv_controller.sideslip_shield; default: on with the "
                        "envelope preset, off with paper)")
    parser.add_argument("--vehicle", type=nonempty, default="paper",
                        help="vehicle parameter set or YAML")
    parser.add_argument("--json", type=output_file, default=None, metavar="PATH",
                        help="write handling.json (every case and metric) here")
    parser.add_argument("--plots", type=output_dir, default=None, metavar="DIR",
                        help="write the yaw-rate / sideslip figures here")
    parser.add_argument("--fast", action="store_true",
                        help="the subset of cases the tests use (a few seconds)")
    parser.epilog = "example:\n  tv handling --json runs/handling.json --plots runs/handling"


def main(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from tv_rl_tuner.evaluation.handling import (
        format_tables,
        make_cases,
        run_suite,
        steering_calibration,
        to_json,
    )
    from tv_sim.params import load_params

    cp = controller_params(args.controller_params)
    try:
        vp = load_params(args.vehicle)
    except (FileNotFoundError, ValueError) as exc:
        raise CliError(str(exc)) from exc
    from tv_controller.sideslip_shield import shield_flag

    tuner, guard = None, None
    args.sideslip_shield = shield_flag(args.sideslip_shield, args.controller_params,
                                       args.policy is not None)
    if args.policy is not None:
        tuner = load_policy(args.policy, cp)
        tuner.name = "ddpg" + ("_guarded" if args.guard else "") + \
            ("_shielded" if args.sideslip_shield else "")
        if args.guard:
            guard = guard_boxes(args.policy, tuner, cp, args.controller_params)
    elif args.guard or args.sideslip_shield:
        raise CliError(f"--{'guard' if args.guard else 'sideslip-shield'} needs --policy")
    t0 = time.perf_counter()
    n_variants = 3 + (args.controller_params not in ("paper", "envelope")) + (tuner is not None)
    calibration = steering_calibration(vp)
    n_cases = len(make_cases(calibration, args.fast))
    with tqdm(total=n_cases * n_variants, desc="handling suite", unit="run",
              file=sys.stderr) as bar:
        suite = run_suite(args.controller_params, args.vehicle, tuner, args.fast, bar.update,
                          calibration, guard, args.sideslip_shield)
    wall = time.perf_counter() - t0
    print(format_tables(suite))
    print(f"\n{len(suite.results)} runs in {wall:.1f} s", file=sys.stderr)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(to_json(suite), indent=1) + "\n")
        print(f"wrote {args.json}", file=sys.stderr)
    if args.plots is not None:
        from tv_rl_tuner.evaluation.handling_plots import plot_envelope_terms, suite_figures

        paths = suite_figures(suite, args.plots)
        swd = [c for c in suite.cases if c.kind == "sine_with_dwell" and c.mu == 0.6]
        if swd:
            paths.append(plot_envelope_terms(min(swd, key=lambda c: abs(c.factor - 4.0)),
                                             args.plots))
        paths.append(plot_envelope_terms(next(c for c in suite.cases if c.kind == "ood"),
                                         args.plots))
        print(f"wrote {len(paths)} figures to {args.plots}", file=sys.stderr)
    return 0
