"""``tv bench sweep``: ``tv sweep`` of N full trainings on a local Ray runtime against the same N
trainings one after another (JSON).

Sequential: the runs of ``tv sweep --seeds 0-(N-1) --episodes E`` (setting ``default``), each
``tv train`` + evaluation exactly as a sweep task runs it (`training.sweep.run_one`), one after
another in this process. Sweep: ``tv sweep`` itself with ``--cpus C``, timed from the command to
its summary (Ray start-up and shut-down included). Both write into a temporary folder (``--out``
keeps them). Identical: per seed, the training returns (returns.csv, exact text), the evaluation
return and max |e_x| on the 14 conditions are equal.

Target (issue 12): 4 trainings of the paper's budget (650 episodes) on this 2-core machine: the
sweep takes ≤ 60 % of the sequential time, with identical results. The machine may be shared:
the JSON has the load average before and after each part.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from tv_bringup.commands.bench import report

TARGET_RATIO = 0.6


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", type=Path, default=None, help="also write the JSON here")
    parser.add_argument("--runs", type=int, default=4, help="trainings (seeds 0..N-1; 4)")
    parser.add_argument("--episodes", type=int, default=650, help="episodes per training (650)")
    parser.add_argument("--cpus", type=int, default=None,
                        help="CPUs of the sweep's local Ray runtime (default: all)")
    parser.add_argument("--out", type=Path, default=None,
                        help="keep the runs here (default: a temporary folder, removed)")


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def _returns(run_dir: str) -> list[str]:
    import csv

    with open(Path(run_dir) / "returns.csv", newline="") as fh:
        return [row["return"] for row in csv.DictReader(fh)]


def main(args: argparse.Namespace) -> int:
    import ray
    import torch

    from tv_bringup.cli import main as tv_main
    from tv_bringup.commands.sweep import tv_train
    from tv_rl_tuner.training.artefacts import git_revision
    from tv_rl_tuner.training.sweep import expand, run_one
    from tv_rl_tuner.training.sweep_ray import local_cpus

    if args.runs < 1 or args.episodes < 1 or (args.cpus is not None and args.cpus < 1):
        print("tv bench sweep: --runs, --episodes and --cpus must be >= 1", file=sys.stderr)
        return 2
    cpus = args.cpus or local_cpus()
    root = args.out or Path(tempfile.mkdtemp(prefix="tv-bench-sweep-"))
    train_args = ["--episodes", str(args.episodes)]
    seeds = list(range(args.runs))
    try:
        # --- one after another
        specs = expand([], seeds, root / "sequential", train_args)
        load_seq = [_load()]
        print(f"tv bench sweep: {args.runs} trainings of {args.episodes} episodes one after "
              f"another …", file=sys.stderr)
        t0 = time.perf_counter()
        sequential = []
        for spec in specs:
            sequential.append(run_one(spec, tv_train))
            print(f"  seed {spec.seed}: {sequential[-1]['wall_s']:.1f} s "
                  f"({sequential[-1]['status']})", file=sys.stderr)
        sequential_s = time.perf_counter() - t0
        load_seq.append(_load())
        print(f"  {sequential_s:.1f} s", file=sys.stderr)

        # --- tv sweep
        print(f"tv bench sweep: tv sweep --cpus {cpus} …", file=sys.stderr)
        load_sweep = [_load()]
        argv = ["sweep", "--seeds", f"0-{args.runs - 1}", *train_args, "--cpus", str(cpus),
                "--out", str(root / "sweep"), "--quiet"]
        err = io.StringIO()
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(err), contextlib.redirect_stderr(err):
            rc = tv_main(argv)
        sweep_s = time.perf_counter() - t0
        load_sweep.append(_load())
        print(f"  {sweep_s:.1f} s (exit {rc})", file=sys.stderr)
        summary = json.loads((root / "sweep" / "summary.json").read_text())
        swept = {r["seed"]: r for r in summary["runs"]}

        per_run, identical = [], rc == 0
        for seq in sequential:
            sw = swept.get(seq["seed"], {})
            same = (seq["status"] == "ok" and sw.get("status") == "ok"
                    and _returns(seq["dir"]) == _returns(sw["dir"])
                    and seq["eval_return"] == sw["eval_return"]
                    and seq["max_abs_ex"] == sw["max_abs_ex"])
            identical &= same
            per_run.append({"seed": seq["seed"], "sequential_wall_s": seq["wall_s"],
                            "sweep_wall_s": sw.get("wall_s"), "eval_return": seq["eval_return"],
                            "sweep_eval_return": sw.get("eval_return"), "identical": same})
        ratio = sweep_s / sequential_s
        out: dict[str, Any] = {
            "benchmark": "tv bench sweep",
            "runs": args.runs,
            "episodes": args.episodes,
            "cpus": cpus,
            "sequential_s": sequential_s,
            "sweep_s": sweep_s,
            "ratio": ratio,
            "target_ratio": TARGET_RATIO,
            "identical": identical,
            "sweep_exit_status": rc,
            "per_run": per_run,
            "sweep_summary_configs": summary["configs"],
            "loadavg_1_5_15": {"sequential_before_after": load_seq,
                               "sweep_before_after": load_sweep},
            "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                        "ray": ray.__version__, "torch": torch.__version__,
                        "platform": platform.platform()},
            "git_revision": git_revision(),
            "targets_met": {f"ratio_le_{TARGET_RATIO}": ratio <= TARGET_RATIO,
                            "identical": identical},
        }
    finally:
        if args.out is None:
            shutil.rmtree(root, ignore_errors=True)
    report(out, args.json)
    return 0
