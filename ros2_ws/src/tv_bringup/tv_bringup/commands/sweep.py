"""``tv sweep``: seed studies and grids of ``tv train`` settings on Ray, evaluated and summarised.

Examples::

    tv sweep --seeds 0-4 --grid reward_scale=1e-5,1e-4 --out runs/sweep/      # 10 trainings
    tv sweep --seeds 0-2 --grid 'reward_weights=10,5,5;10,0,5' --episodes 300 --out runs/w/
    tv sweep --seeds 0-9 --out /shared/runs/seeds/ --address auto              # on a Ray cluster

One Ray task per (setting, seed) runs ``tv train`` with the setting's options (and every other
``tv train`` option given here, the same for all runs), then evaluates the trained policy:
``eval_return`` (mean return under the run's objective on the 10 fixed conditions of ``tv bench
train``) and max |e_x| (N) on the paper's 14 conditions. Each run has its folder
``OUT/<setting>/seed-<s>/`` (tv train's files, train.log, eval.json, result.json);
``OUT/summary.json`` holds every run and per setting the median, mean and standard deviation over
seeds, printed as a table.

``--grid KEY=V1,V2``: KEY is a ``tv train`` option (``reward_scale``, ``reward-scale`` or
``--reward-scale``), values are separated by commas, or by semicolons when a value holds commas
(quote them; a single such value ends with one: ``'action_range=40,130;'``). Several ``--grid``
options span their product.

Local by default: a private Ray runtime with ``--cpus`` CPUs (default: all of this machine), no
dashboard, a small object store, one torch/numba thread per run. ``--address auto|HOST:PORT``
joins a running cluster (``ray start --head``, README) instead; OUT must then be a folder every
node reaches under the same path.

Rerunning the same command skips the runs already finished (resume); Ctrl-C cancels the runs in
flight and keeps the finished ones (exit 130); a failing run is recorded with its error and the
sweep goes on (exit 1 at the end). Bad options exit 2 before anything runs.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
import traceback
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from tv_bringup.arguments import output_dir
from tv_rl_tuner.training.sweep import (
    LOG_FILE,
    PROGRESS_FILE,
    RESERVED_KEYS,
    EpisodeCallback,
    RunSpec,
    expand,
    finished_result,
    format_table,
    parse_grid_item,
    parse_seeds,
    read_progress,
    summarize,
    write_summary,
)

PASS_THROUGH = True  # options that are not tv sweep's are tv train options for every run
_RESERVED_WHY = {
    "seed": "tv sweep sets it per run: use --seeds",
    "out": "tv sweep sets it per run: use tv sweep --out",
    "quiet": "tv sweep runs tv train quietly (its output goes to each run's train.log)",
    "offline": "tv sweep runs on-policy trainings",
    "updates": "applies to tv train --offline only",
    "help": "not a setting",
}
EVAL_DESCRIPTION = {
    "eval_return": "mean episode return of the greedy policy on the 10 fixed conditions of "
                   "tv bench train (evaluation_conditions, seed 12345), 15 s episodes, under "
                   "the run's objective and controller parameters",
    "max_abs_ex": "the policy's max |e_x| in N per condition of the paper grid (14 "
                  "conditions, tv eval)",
    "eval_return_std": "sample standard deviation over the ok seeds (ddof 1)",
}


class UsageError(Exception):
    """Bad input: one line naming the flag; exit status 2."""


class TrainFailed(RuntimeError):
    """``tv train`` exited with a non-zero status."""


# ----------------------------------------------------------------------------- tv train
class _RaisingParser(argparse.ArgumentParser):
    """An ArgumentParser that raises ValueError instead of printing usage and exiting."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise ValueError(message)


def train_parser() -> argparse.ArgumentParser:
    """``tv train``'s own parser (its option definitions), raising ValueError on bad input."""
    from tv_bringup.commands import train as train_cmd

    parser = _RaisingParser(prog="tv train", allow_abbrev=False, add_help=False)
    train_cmd.add_arguments(parser)
    return parser


def train_options(parser: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    """``{dest: action}`` of the parser's options (``reward_scale`` → ``--reward-scale``)."""
    return {a.dest: a for a in parser._actions if a.option_strings}


def _flag(action: argparse.Action) -> str:
    return max(action.option_strings, key=len)


def _is_switch(action: argparse.Action) -> bool:
    return action.nargs == 0


def to_args_for(parser: argparse.ArgumentParser) -> Callable[[str, str], list[str]]:
    """``to_args(key, value)`` for `expand`: ``--flag=value``; a switch (store_true) takes
    ``true``/``false`` and becomes ``--flag`` or nothing."""
    options = train_options(parser)

    def to_args(key: str, value: str) -> list[str]:
        action = options[key]
        if _is_switch(action):
            truth = value.strip().lower()
            if truth not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError(f"{_flag(action)} is a switch: give true or false")
            return [_flag(action)] if truth in ("true", "1", "yes") else []
        return [f"{_flag(action)}={value}"]

    return to_args


@contextlib.contextmanager
def _episode_hook(on_episode: EpisodeCallback | None) -> Iterator[None]:
    """Chain ``on_episode(episode, return)`` into `tv_rl_tuner.training.online.train` for the
    duration (``tv train`` looks ``train`` up when it runs; a task runs one training at a time
    in its process)."""
    if on_episode is None:
        yield
        return
    from tv_rl_tuner.training import online

    original = online.train

    def hooked(*args: Any, **kwargs: Any) -> Any:
        inner = kwargs.get("on_episode")

        def both(record: Any, result: Any) -> None:
            on_episode(record.episode, record.ret)
            if inner is not None:
                inner(record, result)

        kwargs["on_episode"] = both
        return original(*args, **kwargs)

    online.train = hooked
    try:
        yield
    finally:
        online.train = original


def tv_train(argv: Sequence[str], on_episode: EpisodeCallback | None = None) -> None:
    """Run ``tv train ARGV`` in this process (its parser and main), its output into
    ``OUT/train.log``; ``on_episode(episode, return)`` after each training episode.

    Raises `TrainFailed` (with tv train's last output line) for a non-zero exit status, and
    whatever tv train raises (its traceback is in train.log too).
    """
    from tv_bringup.commands import train as train_cmd

    argv = list(argv)
    if not any(a.split("=")[0] == "--population-workers" for a in argv):
        argv += ["--population-workers", "1"]  # a sweep already trains one run per CPU
    args = train_parser().parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / LOG_FILE, "w") as log:
        saved_argv = sys.argv
        sys.argv = ["tv", "train", *argv]  # what tv train records as its command
        try:
            with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log), \
                    _episode_hook(on_episode):
                try:
                    rc = int(train_cmd.main(args) or 0)
                except Exception:
                    traceback.print_exc(file=log)
                    raise
        finally:
            sys.argv = saved_argv
    if rc != 0:
        lines = [ln for ln in (out / LOG_FILE).read_text().splitlines() if ln.strip()]
        raise TrainFailed(f"tv train exited with status {rc}: "
                          f"{lines[-1].strip() if lines else 'no output'}")


# ----------------------------------------------------------------------------- arguments
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.allow_abbrev = False  # --seed, --e …: tv train's options, never abbreviations of ours
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("--seeds", default="0", metavar="SEEDS",
                        help="seeds of every setting: 0-4, 0,3,7 or 0-2,5 (default 0)")
    parser.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2",
                        help="a tv train option and its values (repeatable: the product)")
    parser.add_argument("--out", type=output_dir, required=True, metavar="DIR",
                        help="sweep folder: one folder per run, summary.json")
    parser.add_argument("--address", default=None, metavar="auto|HOST:PORT",
                        help="join this Ray cluster (default: a local Ray runtime)")
    parser.add_argument("--cpus", type=int, default=None, metavar="N",
                        help="CPUs of the local runtime (default: all), or at most N CPUs "
                             "busy on a cluster")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    try:
        options = [_flag(a) for d, a in train_options(train_parser()).items()
                   if d not in RESERVED_KEYS]
    except Exception:  # noqa: BLE001 - help text only
        options = []
    parser.epilog = ("tv train options (for every run, or as KEY of --grid): "
                     + (", ".join(options) or "see tv train --help")
                     + "\n\n" + (__doc__ or "").split("\n\n", 2)[-1])


def _usage(flag: str, message: str) -> UsageError:
    return UsageError(f"{flag}: {message}")


def build_specs(args: argparse.Namespace) -> tuple[list[RunSpec], dict[str, Any]]:
    """The runs of the command line and a description of the sweep; raises `UsageError`."""
    if args.out.exists() and not args.out.is_dir():
        raise _usage("--out", f"{args.out} is a file, not a folder")
    if args.cpus is not None and args.cpus < 1:
        raise _usage("--cpus", f"must be >= 1, got {args.cpus}")
    if args.address is not None:
        host, sep, port = args.address.rpartition(":")
        if args.address != "auto" and not (sep and host and port.isdigit()):
            raise _usage("--address", f"{args.address!r} is not auto or HOST:PORT")
    try:
        seeds = parse_seeds(args.seeds)
    except ValueError as exc:
        raise _usage("--seeds", str(exc)) from None
    parser = train_parser()
    options = train_options(parser)
    fixed = list(getattr(args, "rest", []) or [])
    try:
        given = parser.parse_args([*fixed, "--out", "_"])
    except ValueError as exc:
        text = str(exc)
        if text.startswith("unrecognized arguments: "):
            raise UsageError(f"{text.removeprefix('unrecognized arguments: ')}: neither a tv "
                             f"sweep nor a tv train option (tv sweep --help)") from None
        raise UsageError(text.removeprefix("argument ")) from None
    for token in fixed:
        dest = token.split("=", 1)[0].lstrip("-").replace("-", "_")
        if token.startswith("--") and dest in RESERVED_KEYS:
            raise _usage(token.split("=", 1)[0], _RESERVED_WHY[dest])
    to_args = to_args_for(parser)
    grid: list[tuple[str, list[str]]] = []
    for item in args.grid:
        try:
            key, values = parse_grid_item(item)
        except ValueError as exc:
            raise _usage("--grid", str(exc)) from None
        if key in RESERVED_KEYS:
            raise _usage("--grid", f"{key}: {_RESERVED_WHY[key]}")
        if key not in options:
            known = ", ".join(d for d in options if d not in RESERVED_KEYS)
            raise _usage("--grid", f"{key!r} is not a tv train option (options: {known})")
        if any(k == key for k, _ in grid):
            raise _usage("--grid", f"{key!r} appears in two --grid options")
        for v in values:
            try:
                parser.parse_args([*fixed, *to_args(key, v), "--out", "_"])
            except ValueError as exc:
                hint = "" if ";" in item else (f" (for one value that holds commas, end it "
                                               f"with ';': '{item};')")
                raise _usage("--grid", f"{key}={v}: {exc}{hint}") from None
        grid.append((key, values))
    specs = []
    for spec in expand(grid, seeds, args.out, fixed, to_args):
        run_args = parser.parse_args([*spec.train_args, "--out", "_"])
        specs.append(dataclasses.replace(spec, cpus=max(1, int(run_args.threads))))
    if args.address is None:
        from tv_rl_tuner.training.sweep_ray import local_cpus

        need = max(s.cpus for s in specs)
        if need > (args.cpus or local_cpus()):
            raise _usage("--cpus", f"a run uses {need} threads (--threads), more than the "
                                   f"{args.cpus or local_cpus()} CPUs of the local runtime")
    info = {"seeds": seeds, "grid": dict(grid), "train_options": fixed,
            "episodes": given.episodes, "out": str(args.out.absolute()),
            "address": args.address or "local", "eval": EVAL_DESCRIPTION}
    return specs, info


# ----------------------------------------------------------------------------- progress
class _Progress:
    """A tqdm bar over runs (finished / failed / running) with each running run's last episode."""

    def __init__(self, total: int, skipped: int, quiet: bool) -> None:
        from tqdm import tqdm

        self.quiet = quiet
        self.n_ok, self.n_failed = skipped, 0  # skipped runs are finished ok runs
        self.bar = tqdm(total=total, initial=skipped, unit="run", desc="sweep", file=sys.stderr,
                        dynamic_ncols=True, disable=quiet)
        self.write = tqdm.write

    def poll(self, in_flight: list[RunSpec]) -> None:
        parts = []
        for spec in in_flight:
            p = read_progress(spec.dir)
            if p is None:
                continue  # queued, not started
            ret = p.get("return")
            parts.append(f"{spec.run_id} ep {p.get('episode', 0)}"
                         + ("" if ret is None else f" {ret:.4g}"))
        self.bar.set_postfix_str(f"ok {self.n_ok} failed {self.n_failed} running {len(parts)}"
                                 + (" | " + "; ".join(parts) if parts else ""), refresh=True)

    def finished(self, result: dict[str, Any], spec: RunSpec) -> None:
        ok = result["status"] == "ok"
        self.n_ok += ok
        self.n_failed += not ok
        self.bar.update(1)
        if not self.quiet:
            what = (f"eval return {result['eval_return']:.5g}, {result.get('wall_s', 0):.1f} s"
                    if ok and result["eval_return"] is not None else str(result["error"]))
            self.write(f"{'ok' if ok else 'FAILED':<6} {spec.label} seed {spec.seed}: {what}",
                       file=sys.stderr)

    def close(self) -> None:
        self.bar.set_postfix_str(f"ok {self.n_ok} failed {self.n_failed} running 0",
                                 refresh=True)
        self.bar.close()


# ----------------------------------------------------------------------------- main
def main(args: argparse.Namespace) -> int:
    try:
        specs, info = build_specs(args)
    except UsageError as exc:
        print(f"tv sweep: {exc}", file=sys.stderr)
        return 2
    results: dict[str, dict[str, Any]] = {}
    for spec in specs:
        done = finished_result(spec)
        if done is not None:
            results[spec.run_id] = done
    todo = [s for s in specs if s.run_id not in results]
    n_settings = len({s.setting for s in specs})
    where = args.address or f"a local Ray runtime ({args.cpus or 'all'} CPUs)"
    print(f"tv sweep: {len(specs)} runs ({n_settings} setting(s) × {len(info['seeds'])} "
          f"seed(s)); {len(results)} already finished, {len(todo)} to run"
          + (f" on {where}" if todo else ""), file=sys.stderr)
    args.out.mkdir(parents=True, exist_ok=True)

    def save(complete: bool) -> None:
        write_summary(args.out, summarize(specs, results, sweep=info, complete=complete))

    interrupted = False
    if todo:
        try:
            interrupted = _run(todo, args, results, save, len(specs) - len(todo))
        except UsageError as exc:
            print(f"tv sweep: {exc}", file=sys.stderr)
            return 2
    save(complete=not interrupted)
    summary = summarize(specs, results)
    print(format_table(summary))
    print(f"summary: {args.out / 'summary.json'}", file=sys.stderr)
    if interrupted:
        print(f"tv sweep: interrupted: {len(results)} of {len(specs)} runs finished (their "
              f"folders are intact); run the same command again to resume", file=sys.stderr)
        return 130
    n_failed = sum(r["status"] != "ok" for r in results.values())
    if n_failed:
        print(f"tv sweep: {n_failed} of {len(specs)} runs failed (error in summary.json and "
              f"each run's train.log)", file=sys.stderr)
        return 1
    return 0


def _run(todo: list[RunSpec], args: argparse.Namespace, results: dict[str, dict[str, Any]],
         save: Callable[[bool], None], skipped: int) -> bool:
    """Run ``todo`` on Ray, recording each result as it comes; True if interrupted (Ctrl-C);
    `UsageError` if the cluster of ``--address`` cannot be joined."""
    from tv_rl_tuner.training.sweep_ray import RayConnectError, ray_runtime, run_on_ray

    for spec in todo:  # a stale progress file would show a queued run as running
        (Path(spec.dir) / PROGRESS_FILE).unlink(missing_ok=True)
    by_dir = {s.dir: s for s in todo}
    progress = _Progress(skipped + len(todo), skipped, args.quiet)
    try:
        with ray_runtime(args.address, args.cpus) as capacity, \
                contextlib.closing(run_on_ray(todo, tv_train, capacity,
                                              poll=progress.poll)) as stream:
            for result in stream:
                spec = by_dir[result["dir"]]
                results[spec.run_id] = result
                progress.finished(result, spec)
                save(False)
    except RayConnectError as exc:
        raise _usage("--address", str(exc)) from None
    except KeyboardInterrupt:
        return True
    finally:
        progress.close()
    return False

