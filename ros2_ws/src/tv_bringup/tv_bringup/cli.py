"""The user-facing ``tv`` command: one entry point, one subcommand per job.

Each subcommand lives in its own module exposing ``add_arguments(parser)`` and
``main(args) -> int``. Modules are imported only when their subcommand runs, so ``tv --help``
stays fast (no torch, numba or rclpy import).

Bad input never ends in a traceback: a usage error, a `tv_bringup.errors.CliError` raised by a
command or a known library error about an input file (`tv_bringup.errors.library_errors`) is
printed as one line ``tv COMMAND: …`` with exit status 2, and so is a ValueError (what the
project's libraries raise for a bad value, naming it); ``tv --verbose COMMAND …`` (or the
command's own ``--verbose``) also shows the traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback
from importlib import metadata

from tv_bringup.errors import EXIT_BAD_INPUT, CliError, Parser, describe, library_errors, one_line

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
    "guard": ("tv_bringup.commands.guard",
              "calibrate a policy's domain guard (beyond the paper), stored beside it"),
    "bag": ("tv_bringup.commands.bag", "MCAP recordings: info, play, eval, dataset, recover"),
    "bench": ("tv_bringup.commands.bench", "benchmarks that print JSON"),
}
# command -> the example that ends its --help (unless the command sets its own epilog)
EXAMPLES: dict[str, str] = {
    "run": "tv run --scenario paper --mu 0.4 --v0 100 --plot run.png --json run.json",
    "launch": "tv launch --weights policy --record runs/main/run.mcap "
              "--summary-json runs/main/summary.json",
    "train": "tv train --episodes 650 --seed 0 --out runs/ddpg-0/",
    "sweep": "tv sweep --seeds 0-4 --grid reward_scale=1e-5,1e-4 --out runs/sweep/",
    "ga": "tv ga --seed 0 --out runs/ga-0.json",
    "eval": "tv eval --policy runs/ddpg-0/policy.pt --ga runs/ga-0.json --json eval.json "
            "--plots figs/",
    "handling": "tv handling --json runs/handling.json --plots runs/handling",
    "guard": "tv guard runs/ddpg-0/policy.pt --controller-params envelope",
    "bag": "tv bag info runs/main/run.mcap",
    "bench": "tv bench plant",
}
GETTING_STARTED = """getting started:
  make run                          the node graph on the default scenario, with a comparison
  tv run --plot run.png             the same scenario in-process, in milliseconds, with a plot
  tv COMMAND --help                 the options of a command, and an example"""


def version() -> str:
    """Installed version of the tv packages."""
    try:
        return metadata.version("tv_bringup")
    except metadata.PackageNotFoundError:  # running from a source tree
        return "0.1.0+src"


def _top_parser() -> argparse.ArgumentParser:
    epilog = "commands:\n" + "\n".join(f"  {n:<9} {h}" for n, (_, h) in COMMANDS.items())
    parser = Parser(
        prog="tv", usage="tv [-h] [--version] [--verbose] COMMAND [OPTIONS ...]",
        description="Torque vectoring with RL-tuned control weights (Taherian et al., ITSC 2021).",
        epilog=epilog + "\n\n" + GETTING_STARTED,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"tv {version()}")
    parser.add_argument("--verbose", action="store_true",
                        help="on an error, also show the Python traceback")
    parser.add_argument("command", nargs="?", choices=list(COMMANDS), metavar="COMMAND",
                        help="one of the commands below")
    parser.add_argument("args", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    return parser


def command_parser(command: str, module: object) -> argparse.ArgumentParser:
    """The parser of ``tv COMMAND``: the module's options, ``--verbose`` (unless the module has
    its own), and an example at the end of its help."""
    parser = Parser(prog=f"tv {command}", description=COMMANDS[command][1],
                    formatter_class=argparse.RawDescriptionHelpFormatter)
    module.add_arguments(parser)
    if "--verbose" not in parser._option_string_actions:
        parser.add_argument("--verbose", action="store_true",
                            help="on an error, also show the Python traceback")
    last = (parser.epilog or "").strip().splitlines()[-1:] or [""]
    if command in EXAMPLES and not last[0].lstrip().startswith(("example", "tv ")):
        parser.epilog = ((parser.epilog.rstrip() + "\n\n") if parser.epilog else "") \
            + f"example:\n  {EXAMPLES[command]}"
    return parser


def _report(prog: str, message: str, exc: BaseException, verbose: bool) -> int:
    """Print ``prog: message`` as one line (after the traceback with ``verbose``); exit 2."""
    if verbose:
        traceback.print_exception(exc)
    print(f"{prog}: {one_line(message)}", file=sys.stderr)
    return EXIT_BAD_INPUT


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``), run the subcommand and return its exit code:
    2 with one line on stderr for bad input (see the module docstring)."""
    prog, verbose = "tv", False
    try:
        top_parser = _top_parser()
        top = top_parser.parse_args(argv)
        verbose = top.verbose
        if top.command is None:
            top_parser.print_help()
            raise CliError("no COMMAND given (see 'tv --help')")
        prog = f"tv {top.command}"
        module_name = COMMANDS[top.command][0]
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name and module_name.startswith(exc.name):
                raise CliError("not available in this version") from exc
            raise
        parser = command_parser(top.command, module)
        if getattr(module, "PASS_THROUGH", False):  # unknown options go on to a script
            args, args.rest = parser.parse_known_args(top.args)
        else:
            args = parser.parse_args(top.args)
        verbose = verbose or getattr(args, "verbose", False) is True
        prog = getattr(args, "prog", prog)  # a sub-subcommand's name (tv bag info)
        return int(module.main(args) or 0)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except CliError as exc:
        return _report(exc.prog or prog, str(exc), exc, verbose)
    except library_errors() as exc:
        return _report(prog, describe(exc), exc, verbose)
    except ValueError as exc:  # the project's libraries raise it for a bad value, naming it
        return _report(prog, str(exc) or type(exc).__name__, exc, verbose)


if __name__ == "__main__":
    sys.exit(main())
