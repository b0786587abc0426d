"""``tv bench …``: benchmarks that print JSON (targets of the issues; never run as tests).

Each benchmark is a script in the repository's top-level ``benchmarks/`` folder with
``add_arguments(parser)`` and ``main(args)``; ``tv bench NAME`` loads ``benchmarks/NAME.py`` from
``$TV_ROOT`` (set by ``scripts/env.sh``) and runs it:

- ``plant`` / ``controller``: the plant and controller cores;
- ``graph``: the ROS node graph, realtime latency and lockstep speed;
- ``train``: the full DDPG training, against Stable-Baselines3;
- ``record``: the MCAP recorder's sustained rate.
- ``sweep``: ``tv sweep`` on a local Ray runtime against the same trainings in sequence.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

from tv_bringup.errors import Parser

BENCHMARKS = {
    "plant": "the vehicle plant: one vehicle and a batch, RK4 steps per second",
    "controller": "closed loop and one allocation step",
    "graph": "the ROS node graph: realtime latency, lockstep speed",
    "train": "the paper's DDPG training, against Stable-Baselines3",
    "record": "the MCAP recorder's sustained rate and file size",
    "sweep": "tv sweep on Ray: 4 trainings in parallel against one after another",
}
PASS_THROUGH = True  # `tv bench plant --json X`: the benchmark parses its own options


def benchmarks_dir() -> Path:
    """The repository's ``benchmarks/`` folder (``$TV_ROOT/benchmarks``, else ``./benchmarks``)."""
    return Path(os.environ.get("TV_ROOT", Path.cwd())) / "benchmarks"


def report(result: dict[str, Any], path: Path | None) -> None:
    """A benchmark's result: printed as JSON and, with ``--json PATH``, written there too
    (its folder created; written to a temporary file first and renamed, so an interrupted
    write never leaves half a file)."""
    text = json.dumps(result, indent=2)
    print(text)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(text + "\n")
        os.replace(tmp, path)


def load_benchmark(name: str) -> ModuleType:
    """Import ``benchmarks/NAME.py`` as module ``benchmarks.NAME``; FileNotFoundError if absent."""
    path = benchmarks_dir() / f"{name}.py"
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found (source scripts/env.sh in a tv checkout)")
    spec = importlib.util.spec_from_file_location(f"benchmarks.{name}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bench", required=True, metavar="BENCH")
    for name, text in BENCHMARKS.items():
        sub.add_parser(name, help=f"{text} (its options: tv bench {name} --help)", add_help=False)


def main(args: argparse.Namespace) -> int:
    try:
        module = load_benchmark(args.bench)
    except FileNotFoundError as exc:
        print(f"tv bench {args.bench}: {exc}", file=sys.stderr)
        return 2
    parser = Parser(prog=f"tv bench {args.bench}", description=module.__doc__,
                    formatter_class=argparse.RawDescriptionHelpFormatter)  # one-line errors
    module.add_arguments(parser)
    if not parser.epilog:
        parser.epilog = f"example:\n  tv bench {args.bench} --json runs/bench-{args.bench}.json"
    return int(module.main(parser.parse_args(args.rest)) or 0)
