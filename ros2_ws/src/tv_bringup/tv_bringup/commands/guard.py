"""``tv guard``: calibrate a policy's domain guard (beyond the paper) and store it beside it.

The guard's two boxes (`tv_rl_tuner.domain_guard`) are what the policy meets, greedy, on 200
seeded runs of its training distribution: its observations at the agent periods (the tuner's
box) and the controller's error, state and the driver's steering (``--steer-box``) at every
control step (the controller's), with the controller half's hold (``--hold``). Stored as
``POLICY.guard.json``, where ``tv launch --weights policy`` (which then runs the guard by
default), the tuner node (``domain_guard``),
the controller node (``domain_guard_box``) and ``tv handling --guard`` find it. With ``--inputs
standard`` the runs read standard inputs (odometry + IMU) and the boxes go to
``POLICY.standard.guard.json``, which ``tv launch --inputs standard`` runs and prefers.
The policy's own record (the ``tv train`` checkpoint's ``extra``, which a copied or shipped
policy keeps; for older checkpoints the run folder's ``config.json`` beside it) gives the
training distribution (``--mu-range``, ``--v0-range``) and the default controller preset.

Example::

    tv guard runs/ddpg-0/policy.pt --controller-params envelope
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from tv_bringup.arguments import (
    INPUTS,
    STEER_BOXES,
    controller_params,
    input_file,
    load_policy,
    nonempty,
    nonnegative_int,
    output_file,
    positive_int,
    training_env,
)
from tv_bringup.errors import CliError


def hold_periods(text: str) -> int:
    """argparse ``type=``: a hold in [0, MAX_HOLD] agent periods."""
    from tv_controller.observation_box import MAX_HOLD

    value = nonnegative_int(text)
    if value > MAX_HOLD:
        raise argparse.ArgumentTypeError(f"{text!r} must be <= {MAX_HOLD}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("policy", type=input_file, metavar="CKPT", help="DDPG checkpoint")
    parser.add_argument("--controller-params", type=nonempty, default=None, metavar="NAME",
                        help="controller preset the policy runs with (default: the one it was "
                        "trained with, from its checkpoint's record, else envelope)")
    parser.add_argument("--runs", type=positive_int, default=None,
                        help="calibration runs (default 200)")
    parser.add_argument("--margin", type=float, default=None,
                        help="widening of each box, share of its span per side (default 0.1)")
    parser.add_argument("--inputs", choices=INPUTS, default="vehicle_state",
                        help="calibrate on the sim's tyre forces (vehicle_state, the default) or "
                        "on standard inputs (odometry + IMU, what tv launch --inputs standard "
                        "reads; written as POLICY.standard.guard.json; ~40 s)")
    parser.add_argument("--steer-box", choices=STEER_BOXES, default=None,
                        help="what of the driver's steering the controller's box bounds: the "
                        "road-wheel angle and its rate (angle_rate, the default), the angle "
                        "(angle) or nothing (none, the guard files before session 15)")
    parser.add_argument("--hold", type=hold_periods, default=None, metavar="N",
                        help="agent periods the controller half keeps the manual W_df after a "
                        "period in which it tripped (default: the preset's, 1 for envelope, 0 "
                        "otherwise; chosen by docs/study/guard_hold_rule.txt)")
    parser.add_argument("--out", type=output_file, default=None, metavar="PATH",
                        help="where to write (default: POLICY.guard.json beside the policy, "
                        "POLICY.standard.guard.json with --inputs standard)")
    parser.epilog = "example:\n  tv guard runs/ddpg-0/policy.pt --controller-params envelope"


def main(args: argparse.Namespace) -> int:
    from tv_controller.params import RECOMMENDED_PRESET
    from tv_rl_tuner.domain_guard import (
        CALIBRATION_RUNS,
        DEFAULT_MARGIN,
        DEFAULT_STEER_BOX,
        guard_path,
    )

    margin = DEFAULT_MARGIN if args.margin is None else args.margin
    if not (margin >= 0.0 and margin < 10.0):
        raise CliError(f"--margin must be in [0, 10), got {args.margin}")
    env = training_env(args.policy)
    preset = args.controller_params or env.get("controller_params") or RECOMMENDED_PRESET
    cp = controller_params(preset)
    tuner = load_policy(args.policy, cp)
    boxes = write_guard(args.out or guard_path(args.policy, args.inputs), tuner, cp, preset,
                        margin, args.runs or CALIBRATION_RUNS, env.get("mu_range"),
                        env.get("v0_kmh_range"), args.inputs,
                        args.steer_box or DEFAULT_STEER_BOX, args.hold)
    for name, box in (("tuner (agent periods)", boxes.period), ("controller (steps)", boxes.step)):
        cells = ", ".join(f"{n} [{lo:.4g}, {hi:.4g}]"
                          for n, lo, hi in zip(box.to_dict()["entries"], box.low, box.high,
                                               strict=True))
        print(f"{name}: {cells}")
    return 0


def write_guard(out: Path, tuner: object, cp: object, preset: str, margin: float, runs: int,
                mu_range: object = None, v0_kmh_range: object = None,
                inputs: str = "vehicle_state", steer_box: str | None = None,
                hold: int | None = None) -> object:
    """Calibrate ``tuner``'s boxes on its training distribution (on ``inputs``; ``steer_box``
    and ``hold`` None: the defaults, the preset's hold) and write them to ``out`` (said on
    stderr); returns the `GuardBoxes`. `tv guard` and `tv train --guard`."""
    from tv_rl_tuner.domain_guard import DEFAULT_STEER_BOX, calibrate_boxes

    t0 = time.perf_counter()
    boxes = calibrate_boxes(tuner, cp, margin, runs, mu_range=mu_range,
                            v0_kmh_range=v0_kmh_range, preset_name=preset, inputs=inputs,
                            steer_box=steer_box or DEFAULT_STEER_BOX, hold=hold)
    out.parent.mkdir(parents=True, exist_ok=True)
    boxes.save(out)
    print(f"wrote {out} ({boxes.runs} runs on {inputs}, controller preset {preset}, margin "
          f"{boxes.margin:g}, hold {boxes.hold}, {time.perf_counter() - t0:.1f} s)",
          file=sys.stderr)
    return boxes
