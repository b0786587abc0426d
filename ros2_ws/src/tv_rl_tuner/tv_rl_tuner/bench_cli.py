"""``tv bench …``: benchmarks that print JSON (targets of the issues; never run as tests).

- ``tv bench plant`` / ``tv bench controller``: the core benchmarks in ``scripts/``;
- ``tv bench graph``: the ROS node graph, realtime latency and lockstep speed;
- ``tv bench train``: the full DDPG training, against Stable-Baselines3;
- ``tv bench record``: the MCAP recorder's sustained rate.
"""

from __future__ import annotations

import argparse
import importlib
import os
import runpy
import sys
from pathlib import Path

MODULES = {
    "graph": "tv_rl_tuner.bench_graph",
    "train": "tv_rl_tuner.bench_train",
    "record": "tv_rl_tuner.bag.bench",
}
SCRIPTS = {"plant": "bench_plant.py", "controller": "bench_controller.py"}
PASS_THROUGH = True  # `tv bench plant --json X`: the script parses its own options


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bench", required=True, metavar="BENCH")
    for name, script in SCRIPTS.items():
        sub.add_parser(name, help=f"scripts/{script} (its options: tv bench {name} --help)",
                       add_help=False)
    for name, module in MODULES.items():
        p = sub.add_parser(name, help=f"{module}")
        try:
            importlib.import_module(module).add_arguments(p)
        except ModuleNotFoundError as exc:
            p.set_defaults(missing=str(exc))


def main(args: argparse.Namespace) -> int:
    if args.bench not in SCRIPTS and args.rest:
        print(f"tv bench {args.bench}: unrecognized arguments: {' '.join(args.rest)}",
              file=sys.stderr)
        return 2
    if args.bench in SCRIPTS:
        root = Path(os.environ.get("TV_ROOT", Path.cwd()))
        script = root / "scripts" / SCRIPTS[args.bench]
        if not script.is_file():
            print(f"tv bench {args.bench}: {script} not found (source scripts/env.sh)",
                  file=sys.stderr)
            return 2
        sys.argv = [str(script), *args.rest]
        runpy.run_path(str(script), run_name="__main__")
        return 0
    if getattr(args, "missing", None):
        print(f"tv bench {args.bench}: not available ({args.missing})", file=sys.stderr)
        return 2
    return int(importlib.import_module(MODULES[args.bench]).main(args) or 0)
