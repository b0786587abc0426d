"""``tv bag``: MCAP recordings — info, play, eval, dataset, recover (SPEC.md §8).

    tv bag info RUN.mcap [--json]
    tv bag play RUN.mcap [--rate R] [--topics T …] [--loop] [--clock/--no-clock]
                [--timing stamp|log_time] [--wait-subscribers N] [--answer-topic TOPIC]
    tv bag eval RUN.mcap … [--json PATH]
    tv bag dataset RUN.mcap … --out data.npz [--reward-weights WX,WY,WMZ]
                   [--observation-layout pose|driver]
    tv bag recover RUN.mcap [-o OUT.mcap]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from tv_bringup.arguments import (
    error_weights_arg,
    mcap_file,
    nonempty,
    nonnegative_float,
    nonnegative_int,
    output_file,
    positive_float,
    recording,
)
from tv_bringup.errors import CliError, reading
from tv_controller.observation import OBSERVATION_LAYOUTS

EXAMPLES = {
    "info": "tv bag info runs/main/run.mcap",
    "play": "tv bag play runs/main/run.mcap --rate 2",
    "eval": "tv bag eval runs/main/run.mcap --json runs/main/eval.json",
    "dataset": "tv bag dataset runs/*/run.mcap --out runs/data.npz",
    "recover": "tv bag recover runs/main/run.mcap -o runs/main/fixed.mcap",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Sub-commands of ``tv bag``."""
    sub = parser.add_subparsers(dest="bag_command", required=True, metavar="SUBCOMMAND")
    parser.epilog = "example:\n  " + EXAMPLES["info"]

    def add(name: str, text: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=text, description=text,
                           epilog=f"example:\n  {EXAMPLES[name]}",
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        p.set_defaults(prog=p.prog)  # errors are reported as 'tv bag NAME: …'
        return p

    p = add("info", "topics, types, counts, rates, duration, parameters")
    p.add_argument("bag", type=recording, metavar="RUN.mcap")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")

    p = add("play", "republish a recording with its original timing")
    p.add_argument("bag", type=recording, metavar="RUN.mcap")
    p.add_argument("--rate", type=positive_float, default=1.0, help="speed factor (default: 1)")
    p.add_argument("--topics", type=nonempty, nargs="+", default=None,
                   help="topics to play (default: all)")
    p.add_argument("--loop", action="store_true", help="start again at the end")
    p.add_argument("--timing", choices=("stamp", "log_time"), default="stamp",
                   help="stamp: by header stamps, a step's messages together (default); "
                        "log_time: recorded order at log times, as rosbag2")
    p.add_argument("--clock", action=argparse.BooleanOptionalAction, default=True,
                   help="publish /clock from the recording (default: on)")
    p.add_argument("--wait-subscribers", type=nonnegative_int, default=0, metavar="N",
                   help="wait for N subscribers on --wait-topic before starting")
    p.add_argument("--wait-topic", type=nonempty, default="/tv/vehicle_state")
    p.add_argument("--answer-topic", default="", metavar="TOPIC",
                   help="lockstep replay: after each --wait-topic message wait for the answer "
                        "with the same step on TOPIC (e.g. /tv/wheel_torques)")
    p.add_argument("--start-delay", type=nonnegative_float, default=0.5, metavar="S")
    p.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=[],
                   help="further ROS arguments for the player node")

    p = add("eval", "SPEC §7 metrics from recordings")
    p.add_argument("bags", type=recording, nargs="+", metavar="RUN.mcap")
    p.add_argument("--json", type=output_file, default=None, metavar="PATH",
                   help="write JSON here")

    p = add("dataset", "agent-period transitions for offline training")
    p.add_argument("bags", type=recording, nargs="+", metavar="RUN.mcap")
    p.add_argument("--out", type=output_file, required=True, metavar="data.npz")
    p.add_argument("--reward-weights", type=error_weights_arg, default=None, metavar="WX,WY,WMZ",
                   help="error weights of the reward (default 10,5,5 = the paper's; beyond "
                        "the paper: docs/beyond_paper.md)")
    p.add_argument("--observation-layout", choices=OBSERVATION_LAYOUTS, default="pose",
                   help="what s and s' hold in place of ψ, X, Y: pose (default; for tv train "
                        "--observation paper or no_pose) or driver (the driver's δ, mean T_ff "
                        "and its rate; for --observation driver)")

    p = add("recover", "complete a recording left without summary/footer")
    p.add_argument("bag", type=mcap_file, metavar="RUN.mcap")
    p.add_argument("-o", "--output", type=output_file, default=None, metavar="OUT.mcap",
                   help="default: RUN.recovered.mcap next to the input")


def _info(args: argparse.Namespace) -> int:
    from tv_bag.info import bag_info, format_info

    info = bag_info(args.bag)
    print(json.dumps(info, indent=2) if args.json else format_info(info))
    return 0


def play_argv(args: argparse.Namespace) -> list[str]:
    """``tv_player`` arguments for the ``tv bag play`` options."""
    from ament_index_python.packages import get_package_share_directory

    params = Path(get_package_share_directory("tv_bag"), "config", "player.yaml")
    argv = ["tv_player", "--ros-args", "--params-file", str(params),
            "-p", f"input:={args.bag.resolve()}", "-p", f"rate:={float(args.rate)}",
            "-p", f"loop:={'true' if args.loop else 'false'}", "-p", f"timing:={args.timing}",
            "-p", f"clock:={'true' if args.clock else 'false'}",
            "-p", f"min_subscribers:={int(args.wait_subscribers)}",
            "-p", f"wait_topic:={args.wait_topic}",
            "-p", f"start_delay:={float(args.start_delay)}"]
    if args.answer_topic:  # rcl refuses an empty '-p answer_topic:=' (the default is empty)
        argv += ["-p", f"answer_topic:={args.answer_topic}"]
    if args.topics:
        argv += ["-p", "topics:=[" + ",".join(f"'{t}'" for t in args.topics) + "]"]
    return argv + list(args.ros_args or [])


def _play(args: argparse.Namespace) -> int:
    from tv_bag.player_node import main as player_main

    return player_main(play_argv(args))


def _eval(args: argparse.Namespace) -> int:
    from tv_bag.evaluate import evaluate_file, mean_summary

    runs = []
    for path in args.bags:
        with reading(path):
            runs.append(evaluate_file(path))
        if not runs[-1]["control_steps"]:
            raise CliError(f"{path}: no control steps recorded (no /tv/vehicle_state and "
                           "/tv/cg_forces messages): not a tv run")
    result = {"runs": runs, "mean": mean_summary(runs)}
    for run in runs:
        print(run["path"])
        for key, value in run.items():
            if key != "path":
                text = f"{value:.6g}" if isinstance(value, float) else str(value)
                print(f"  {key:<20} {text}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


def _dataset(args: argparse.Namespace) -> int:
    import numpy as np

    from tv_rl_tuner.training.dataset import dataset_from_files

    data, errors = dataset_from_files(args.bags, reward_weights=args.reward_weights,
                                      layout=args.observation_layout)
    if not data:  # no usable recording: bad input
        raise CliError(f"no transitions: {errors[0]}" if len(errors) == 1 else
                       f"no transitions in {len(args.bags)} recordings ({errors[0]}; …)")
    for line in errors:
        print(f"tv bag dataset: skipped {line}", file=sys.stderr)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(args.out, **data)
    n = data["obs"].shape[0]
    print(f"{n} transitions from {len(args.bags) - len(errors)} recordings "
          f"({int(data['terminated'].sum())} terminated, {int(data['truncated'].sum())} "
          f"truncated) -> {args.out}")
    return 1 if errors else 0


def _recover(args: argparse.Namespace) -> int:
    from tv_bag.recover import recover

    rep = recover(args.bag, args.output)
    state = "was already complete" if rep.complete else (
        f"stopped at byte {rep.bytes_read}: {rep.error}" if rep.error else "had no footer")
    print(f"{rep.input} {state}")
    print(f"wrote {rep.output}: {rep.messages} messages on {rep.channels} channels, "
          f"{rep.metadata} metadata records"
          + (f", {rep.orphan_messages} messages without channel dropped"
             if rep.orphan_messages else ""))
    for topic, n in sorted(rep.topics.items()):
        print(f"  {topic}: {n}")
    return 0


def main(args: argparse.Namespace) -> int:
    """Run the ``tv bag`` sub-command; exit code."""
    handler = {"info": _info, "play": _play, "eval": _eval, "dataset": _dataset,
               "recover": _recover}[args.bag_command]
    try:
        return handler(args)
    except ValueError as exc:  # e.g. recover's output = its input
        raise CliError(str(exc)) from exc
