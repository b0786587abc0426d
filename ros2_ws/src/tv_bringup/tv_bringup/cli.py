"""The user-facing ``tv`` command: one entry point, one subcommand per job.

Each subcommand lives in its own module exposing ``add_arguments(parser)`` and
``main(args) -> int``. Modules are imported only when their subcommand runs, so ``tv --help``
stays fast (no torch, numba or rclpy import).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from importlib import metadata

# name -> (module, one-line help). Order is the order shown by ``tv --help``.
COMMANDS: dict[str, tuple[str, str]] = {
    "run": ("tv_bringup.commands.run", "run one scenario in-process (plant + CIM + allocator)"),
    "launch": ("tv_bringup.commands.launch", "start the ROS 2 node graph and run a scenario"),
    "train": ("tv_bringup.commands.train", "train the DDPG tuner"),
    "sweep": ("tv_bringup.commands.sweep", "seed studies and grids of tv train settings on Ray"),
    "ga": ("tv_bringup.commands.ga", "tune constant weights with the genetic-algorithm baseline"),
    "eval": ("tv_bringup.commands.evaluate",
             "evaluate DDPG, GA and manual tuners (paper tables, figures)"),
    "handling": ("tv_bringup.commands.handling",
                 "handling suite: FMVSS 126, ISO 7401, paper conditions, no TV vs TV"),
    "bag": ("tv_bringup.commands.bag", "MCAP recordings: info, play, eval, dataset, recover"),
    "bench": ("tv_bringup.commands.bench", "benchmarks that print JSON"),
}


def version() -> str:
    """Installed version of the tv packages."""
    try:
        return metadata.version("tv_bringup")
    except metadata.PackageNotFoundError:  # running from a source tree
        return "0.1.0+src"


def _top_parser() -> argparse.ArgumentParser:
    epilog = "commands:\n" + "\n".join(f"  {n:<8} {h}" for n, (_, h) in COMMANDS.items())
    parser = argparse.ArgumentParser(
        prog="tv",
        description="Torque vectoring with RL-tuned control weights (Taherian et al., ITSC 2021).",
        epilog=epilog + "\n\nRun 'tv COMMAND --help' for the options of a command.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"tv {version()}")
    parser.add_argument("command", choices=list(COMMANDS), metavar="COMMAND")
    parser.add_argument("args", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``), run the subcommand and return its exit code."""
    top = _top_parser().parse_args(argv)
    module_name, help_text = COMMANDS[top.command]
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            print(f"tv {top.command}: not available in this version", file=sys.stderr)
            return 2
        raise
    parser = argparse.ArgumentParser(prog=f"tv {top.command}", description=help_text)
    module.add_arguments(parser)
    if getattr(module, "PASS_THROUGH", False):  # unknown options go on to a script
        args, args.rest = parser.parse_known_args(top.args)
    else:
        args = parser.parse_args(top.args)
    try:
        return int(module.main(args) or 0)
    except KeyboardInterrupt:
        print(f"tv {top.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
