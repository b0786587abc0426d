"""Sweeps and seed studies of ``tv train``: the pure core of ``tv sweep`` (no Ray, no argparse).

A sweep is a grid of *settings* (each an ordered set of ``tv train`` options, e.g.
``reward_scale=1e-4``) times a list of seeds. Every (setting, seed) pair is one *run*: ``tv train``
with the setting's options, ``--seed SEED --out DIR/<setting>/seed-<SEED>/``, then the evaluation
of the trained policy:

- ``eval_return``: the mean episode return of the greedy policy on the 10 fixed
  training-distribution conditions ``tv bench train`` uses
  (`tv_rl_tuner.training.returns.evaluation_conditions`, seed 12 345), 15 s episodes, under the
  run's objective (``tv train --objective``, as ``tv bench train`` reports it) with the default
  reward weights and the run's controller parameters (``--controller-params``). Returns of
  different objectives are on different scales; compare such settings by ``max_abs_ex``;
- ``max_abs_ex``: max |e_x| in N of the policy (not of the manual or no-TV rows that
  `evaluation.evaluate` adds) on each of the paper's 14 conditions (grid ``paper``: μ 0.4 … 0.7
  at 100 km/h, v0 70 … 130 km/h at μ 0.4, the shared condition once, and the out-of-distribution
  case), keyed ``mu0.4_v100``, ``mu0.45_v100``, …, ``mu0.4_v130``, ``ood``.

A run folder holds ``tv train``'s files (checkpoint.pt, policy.pt, returns.csv, reward_curve.png,
config.json), ``train.log`` (its output), ``progress.json`` (the last finished episode, updated
while it trains), ``eval.json`` (the evaluation in full) and ``result.json``, written last and
atomically: a folder whose result.json has status "ok" for the same setting, seed and options is a
finished run, and a resumed sweep skips it. A failed run's result.json has status "failed" and the
error; it is run again on resume.

Determinism: a run's result depends on its setting, options and seed only (``tv train`` is
bit-reproducible for a seed and torch thread count; the plant and the evaluation are
deterministic), not on which process, machine or order it ran in.

The training itself is injected (`TrainCommand`): ``tv sweep`` passes one that runs ``tv train``'s
own parser and main in the calling process (`tv_bringup.commands.sweep.tv_train`), the Ray layer
(`tv_rl_tuner.training.sweep_ray`) calls `run_one` inside its tasks.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
import re
import statistics
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

RESULT_FILE = "result.json"
EVAL_FILE = "eval.json"
PROGRESS_FILE = "progress.json"
LOG_FILE = "train.log"
SUMMARY_FILE = "summary.json"
#: ``tv train`` options a sweep sets itself (per run) or that make no sense in a sweep.
RESERVED_KEYS = ("seed", "out", "quiet", "offline", "updates", "help")
#: Keys of every entry of ``summary.json["runs"]`` (more may follow).
RUN_KEYS = ("config", "seed", "status", "error", "eval_return", "max_abs_ex", "dir")
#: Keys of every entry of ``summary.json["configs"]``.
CONFIG_KEYS = ("config", "n_ok", "eval_return_mean", "eval_return_std", "eval_return_median")

#: ``on_episode(episode, return)``: one finished training episode (return in paper units).
EpisodeCallback = Callable[[int, float], None]
#: ``train_command(argv, on_episode)``: run ``tv train ARGV`` to completion; raise on failure.
TrainCommand = Callable[[Sequence[str], EpisodeCallback | None], None]
#: ``to_args(key, value_text)``: the ``tv train`` arguments that set option ``key`` to the value.
ToArgs = Callable[[str, str], list[str]]

_KEY_RE = re.compile(r"[a-z][a-z0-9_]*")
_SAFE_RE = re.compile(r"[^A-Za-z0-9._,=+-]")
_MAX_DIRNAME = 100


# ----------------------------------------------------------------------------- parsing
def parse_seeds(text: str) -> list[int]:
    """Seeds from ``"0-4"`` (inclusive range), ``"0,3,7"`` or a mix such as ``"0-2,5"``.

    Seeds are integers ≥ 0, a range runs upwards, and no seed may appear twice; raises
    ValueError with the reason otherwise.
    """
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)(?:\s*-\s*(\d+))?", part)
        if m is None:
            raise ValueError(f"{part!r} is not a seed (N ≥ 0) or a range (A-B); e.g. 0-4 or 0,3,7")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise ValueError(f"range {part!r} runs downwards (write {hi}-{lo})")
        seeds.extend(range(lo, hi + 1))
    dupes = sorted({s for s in seeds if seeds.count(s) > 1})
    if dupes:
        raise ValueError(f"seed {dupes[0]} is given twice")
    return seeds


def normalize_key(key: str) -> str:
    """``--reward-scale`` / ``reward-scale`` / ``reward_scale`` → ``reward_scale``."""
    out = key.strip().lstrip("-").replace("-", "_")
    if not _KEY_RE.fullmatch(out):
        raise ValueError(f"{key!r} is not an option name (e.g. reward_scale)")
    return out


def parse_grid_item(text: str) -> tuple[str, list[str]]:
    """``"KEY=V1,V2"`` → (normalised KEY, [V1, V2]).

    Values are separated by commas, or by semicolons when the text holds one (for values that
    contain commas themselves: ``"reward_weights=10,5,5;10,0,5"``; one such value ends with a
    semicolon: ``"action_range=40,130;"``). Raises ValueError for a missing ``=``, a bad key,
    an empty or a repeated value.
    """
    key, sep, rest = text.partition("=")
    if not sep or not key.strip():
        raise ValueError(f"{text!r} is not KEY=V1,V2,… (e.g. reward_scale=1e-5,1e-4)")
    key = normalize_key(key)
    sep = ";" if ";" in rest else ","
    if sep == ";" and rest.rstrip().endswith(";"):  # one trailing ';' ends the list
        rest = rest.rstrip()[:-1]
    values = [v.strip() for v in rest.split(sep)]
    if not values or any(v == "" for v in values):
        raise ValueError(f"{text!r} has an empty value")
    for v in values:
        if values.count(v) > 1:
            raise ValueError(f"{text!r} gives the value {v!r} twice")
    return key, values


def grid_settings(grid: Sequence[tuple[str, Sequence[str]]]) -> list[tuple[tuple[str, str], ...]]:
    """All settings of the grid (cartesian product, first key outermost, values in the given
    order); no grid → one setting with nothing set (the ``tv train`` defaults)."""
    keys = [k for k, _ in grid]
    for k in keys:
        if keys.count(k) > 1:
            raise ValueError(f"key {k!r} appears in two --grid options")
    return [tuple(zip(keys, combo, strict=True))
            for combo in itertools.product(*(list(v) for _, v in grid))]


def json_value(text: str) -> Any:
    """The JSON form of an option value for summaries: a number, a list of numbers
    (``"10,5,5"`` → [10, 5, 5]) or the text itself."""
    def number(t: str) -> int | float | None:
        try:
            v = json.loads(t)
        except ValueError:
            return None
        return v if isinstance(v, int | float) and not isinstance(v, bool) else None

    v = number(text.strip())
    if v is not None:
        return v
    if "," in text:
        parts = [number(p.strip()) for p in text.split(",")]
        if all(p is not None for p in parts):
            return parts
    return text


def default_to_args(key: str, value: str) -> list[str]:
    """``("reward_scale", "1e-4")`` → ``["--reward-scale=1e-4"]``."""
    return [f"--{key.replace('_', '-')}={value}"]


# ----------------------------------------------------------------------------- runs
@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep.

    Attributes:
        setting: the grid's (key, value text) pairs of this run, in grid order.
        seed: the ``tv train --seed``.
        dir: the run folder (absolute path).
        train_args: the ``tv train`` arguments of the run without ``--seed``/``--out``/
            ``--quiet``: the sweep's fixed options, then the setting's.
        cpus: CPUs (torch threads) the run uses.
    """

    setting: tuple[tuple[str, str], ...]
    seed: int
    dir: str
    train_args: tuple[str, ...] = ()
    cpus: int = 1

    @property
    def config(self) -> dict[str, Any]:
        """The setting as JSON values (`json_value`)."""
        return {k: json_value(v) for k, v in self.setting}

    @property
    def label(self) -> str:
        """``"reward_scale=1e-4 reward_weights=10,5,5"``; ``"default"`` for an empty setting."""
        return setting_label(self.setting)

    @property
    def run_id(self) -> str:
        return f"{setting_dirname(self.setting)}/seed-{self.seed}"

    def argv(self) -> list[str]:
        """The complete ``tv train`` arguments of the run."""
        return [*self.train_args, "--seed", str(self.seed), "--out", self.dir, "--quiet"]


def setting_label(setting: Iterable[tuple[str, str]]) -> str:
    """Human-readable setting: ``"k1=v1 k2=v2"``, or ``"default"``."""
    text = " ".join(f"{k}={v}" for k, v in setting)
    return text or "default"


def setting_dirname(setting: Sequence[tuple[str, str]]) -> str:
    """Folder name of a setting: ``k1=v1+k2=v2`` when that is filename-safe and short, else a
    sanitised prefix plus 8 hex digits of the setting's SHA-1 (unique per setting)."""
    if not setting:
        return "default"
    raw = "+".join(f"{k}={v}" for k, v in setting)
    safe = _SAFE_RE.sub("_", raw)
    if safe == raw and len(raw) <= _MAX_DIRNAME and not raw.startswith("."):
        return raw
    digest = hashlib.sha1(raw.encode()).hexdigest()[:8]
    return f"{safe[:_MAX_DIRNAME - 9].lstrip('.')}-{digest}"


def expand(grid: Sequence[tuple[str, Sequence[str]]], seeds: Sequence[int],
           out: str | os.PathLike[str], fixed_args: Sequence[str] = (),
           to_args: ToArgs = default_to_args, cpus: int = 1) -> list[RunSpec]:
    """Every run of settings(``grid``) × ``seeds``: settings outermost, seeds in the given order.

    ``out`` is the sweep folder (made absolute); ``fixed_args`` are ``tv train`` arguments for
    every run; ``to_args`` turns a grid value into ``tv train`` arguments; ``cpus`` is the torch
    thread count of every run.
    """
    root = Path(out).absolute()
    specs = []
    for setting in grid_settings(grid):
        args = [*fixed_args, *(a for k, v in setting for a in to_args(k, v))]
        for seed in seeds:
            d = root / setting_dirname(setting) / f"seed-{seed}"
            specs.append(RunSpec(setting, int(seed), str(d), tuple(args), cpus))
    return specs


# ----------------------------------------------------------------------------- progress
class ProgressWriter:
    """Writes ``progress.json`` of a run (``{"episode", "return", "time"}``): at most every
    ``interval_s`` seconds plus the first episode, atomically (readers never see half a file)."""

    def __init__(self, run_dir: str | os.PathLike[str], interval_s: float = 0.5) -> None:
        self.path = Path(run_dir) / PROGRESS_FILE
        self.interval_s = interval_s
        self._last = -math.inf
        self.pending: tuple[int, float] | None = None

    def started(self) -> None:
        """Mark the run as started (episode 0)."""
        self._write(0, None)

    def episode(self, episode: int, ret: float) -> None:
        """One finished training episode (``ret`` in paper units)."""
        self.pending = (episode, ret)
        if time.monotonic() - self._last >= self.interval_s:
            self.flush()

    def flush(self) -> None:
        if self.pending is not None:
            self._write(*self.pending)
            self.pending = None

    def _write(self, episode: int, ret: float | None) -> None:
        self._last = time.monotonic()
        write_json_atomic(self.path, {"episode": episode, "return": _finite(ret),
                                      "time": time.time()})


def read_progress(run_dir: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The run's ``progress.json`` (``{"episode", "return", "time"}``), None if absent/partial."""
    try:
        data = json.loads((Path(run_dir) / PROGRESS_FILE).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


# ----------------------------------------------------------------------------- one run
def condition_key(mu: float, v0_kmh: float, scenario: str) -> str:
    """``mu0.45_v100`` for a paper-manoeuvre condition, the scenario name otherwise (``ood``)."""
    from tv_rl_tuner.evaluation.evaluate import PAPER_SCENARIO

    return f"mu{mu:g}_v{v0_kmh:g}" if scenario == PAPER_SCENARIO else scenario


def evaluate_run(run_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """Evaluate the policy ``tv train`` left in ``run_dir`` (see the module docstring), with the
    controller parameters and the objective it trained with (``controller_params`` and
    ``env.objective`` of its config.json; ``paper`` if absent).

    Returns ``{"eval_conditions": [{"mu", "v0_kmh"}], "eval_returns": [...], "eval_return": their
    mean, "max_abs_ex": {condition: N}, "grid": "paper", "controller_params", "objective",
    "conditions": rows}`` (rows as in ``tv eval --json``). Raises `CheckpointError` for a missing
    or bad checkpoint.
    """
    import numpy as np

    from tv_controller.closed_loop import ClosedLoop
    from tv_controller.params import load_controller_params
    from tv_rl_tuner.env.spaces import layout_of
    from tv_rl_tuner.evaluation.evaluate import evaluate
    from tv_rl_tuner.training.offline import load_agent
    from tv_rl_tuner.training.online import make_env
    from tv_rl_tuner.training.returns import evaluate_returns, evaluation_conditions, greedy
    from tv_rl_tuner.tuners import PolicyTuner

    run_dir = Path(run_dir)
    try:
        trained = json.loads((run_dir / "config.json").read_text())
    except (OSError, ValueError):
        trained = {}
    cp_name = str(trained.get("controller_params") or "paper")
    objective = str((trained.get("env") or {}).get("objective") or "paper")
    cp = load_controller_params(cp_name)
    agent = load_agent(run_dir / "checkpoint.pt")
    conditions = evaluation_conditions()
    returns = evaluate_returns(greedy(agent), conditions, env=make_env({
        "controller_params": cp, "objective": objective,
        "observation_layout": layout_of(agent.config.obs_scale)}))
    policy = PolicyTuner.from_checkpoint(run_dir / "policy.pt")
    ev = evaluate([policy], "paper", loop=ClosedLoop(controller_params=cp), objective=objective)
    max_abs_ex = {condition_key(r.condition.mu, r.condition.v0_kmh, r.condition.scenario):
                  _finite(r.metrics.max_abs_ex) for r in ev.runs if r.tuner == policy.name}
    return {
        "eval_conditions": [{"mu": m, "v0_kmh": v} for m, v in conditions],
        "eval_returns": [_finite(r) for r in returns],
        "eval_return": _finite(float(np.mean(returns))),
        "max_abs_ex": max_abs_ex,
        "grid": "paper",
        "controller_params": cp_name,
        "objective": objective,
        "conditions": ev.rows(),
    }


def make_result(spec: RunSpec, status: str, error: str | None = None,
                evaluation: Mapping[str, Any] | None = None, **more: Any) -> dict[str, Any]:
    """The result dict of a run (`RUN_KEYS` first, then ``eval_returns``, ``train_args``,
    ``more``); a failed run has ``eval_return`` and ``max_abs_ex`` None."""
    ev = evaluation or {}
    return {
        "config": spec.config,
        "seed": spec.seed,
        "status": status,
        "error": error,
        "eval_return": ev.get("eval_return"),
        "max_abs_ex": ev.get("max_abs_ex"),
        "dir": spec.dir,
        "eval_returns": ev.get("eval_returns"),
        "setting": [list(kv) for kv in spec.setting],
        "train_args": list(spec.train_args),
        **more,
    }


def run_one(spec: RunSpec, train_command: TrainCommand) -> dict[str, Any]:
    """Train and evaluate one run into ``spec.dir``; return its result dict (`make_result`).

    Any exception of the training or the evaluation makes a "failed" result with the error
    (``"ValueError: …"``) instead of propagating; KeyboardInterrupt propagates (no result is
    written, so a resumed sweep runs it again). result.json is written last, atomically.
    Extra keys: ``train_episodes``, ``train_final_return`` (paper units), ``wall_s``.
    """
    run_dir = Path(spec.dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / RESULT_FILE).unlink(missing_ok=True)
    progress = ProgressWriter(run_dir)
    progress.started()
    t0 = time.perf_counter()
    try:
        try:
            train_command(spec.argv(), progress.episode)
        finally:
            progress.flush()
        evaluation = evaluate_run(run_dir)
        write_json_atomic(run_dir / EVAL_FILE, evaluation)
        returns = read_train_returns(run_dir)
        result = make_result(spec, "ok", None, evaluation, train_episodes=len(returns),
                             train_final_return=returns[-1] if returns else None,
                             wall_s=time.perf_counter() - t0)
    except Exception as exc:  # noqa: BLE001 - a failing run is recorded, the sweep goes on
        result = make_result(spec, "failed", error_text(exc), wall_s=time.perf_counter() - t0)
    write_json_atomic(run_dir / RESULT_FILE, result)
    return result


def error_text(exc: BaseException) -> str:
    """``"ValueError: duration must be > 0"``: the exception's type and first line."""
    msg = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {msg[0]}" if msg else type(exc).__name__


def read_train_returns(run_dir: str | os.PathLike[str]) -> list[float]:
    """The ``return`` column of the run's returns.csv (paper units), [] if there is none."""
    try:
        with open(Path(run_dir) / "returns.csv", newline="") as fh:
            return [float(row["return"]) for row in csv.DictReader(fh)]
    except (OSError, KeyError, ValueError):
        return []


def finished_result(spec: RunSpec) -> dict[str, Any] | None:
    """The result of a finished run in ``spec.dir`` (status ok, same setting, seed and
    ``tv train`` arguments), else None: what a resumed sweep skips."""
    try:
        data = json.loads((Path(spec.dir) / RESULT_FILE).read_text())
    except (OSError, ValueError):
        return None
    if (not isinstance(data, dict) or data.get("status") != "ok" or data.get("seed") != spec.seed
            or data.get("setting") != [list(kv) for kv in spec.setting]
            or data.get("train_args") != list(spec.train_args)):
        return None
    return {**data, "dir": spec.dir}


# ----------------------------------------------------------------------------- summary
def summarize(specs: Sequence[RunSpec], results: Mapping[str, Mapping[str, Any]],
              **extra: Any) -> dict[str, Any]:
    """``summary.json``: ``{"runs": [...], "configs": [...], **extra}``.

    ``runs`` holds the result of every spec that has one (keyed by `RunSpec.run_id` in
    ``results``), in spec order; ``configs`` one entry per setting, in grid order, with
    ``n_ok``, ``n_failed`` and the mean, sample standard deviation (ddof 1; None below 2 runs)
    and median of ``eval_return`` over its ok runs (None without any).
    """
    runs = [dict(results[s.run_id]) for s in specs if s.run_id in results]
    configs = []
    for setting, group in itertools.groupby(specs, key=lambda s: s.setting):
        recorded = [results[s.run_id] for s in group if s.run_id in results]
        ok = [r["eval_return"] for r in recorded
              if r.get("status") == "ok" and r.get("eval_return") is not None]
        configs.append({
            "config": {k: json_value(v) for k, v in setting},
            "n_ok": len(ok),
            "eval_return_mean": statistics.fmean(ok) if ok else None,
            "eval_return_std": statistics.stdev(ok) if len(ok) > 1 else None,
            "eval_return_median": statistics.median(ok) if ok else None,
            "n_failed": sum(r.get("status") == "failed" for r in recorded),
            "label": setting_label(setting),
            "seeds_ok": [r["seed"] for r in recorded if r.get("status") == "ok"],
        })
    return {"runs": runs, "configs": configs, **extra}


def format_table(summary: Mapping[str, Any]) -> str:
    """One line per setting: ok runs, median and mean ± std of ``eval_return`` over seeds."""
    rows = [("setting", "ok", "failed", "eval return median", "mean ± std")]
    for c in summary["configs"]:
        med, mean, std = c["eval_return_median"], c["eval_return_mean"], c["eval_return_std"]
        rows.append((c.get("label") or setting_label(c["config"].items()), str(c["n_ok"]),
                     str(c.get("n_failed", 0)), "—" if med is None else f"{med:.5g}",
                     "—" if mean is None else
                     f"{mean:.5g} ± {'—' if std is None else f'{std:.3g}'}"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(cell.ljust(w) if i == 0 else cell.rjust(w)
                       for i, (cell, w) in enumerate(zip(r, widths, strict=True))).rstrip()
             for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def write_summary(out: str | os.PathLike[str], summary: Mapping[str, Any]) -> Path:
    """``OUT/summary.json``, atomically."""
    return write_json_atomic(Path(out) / SUMMARY_FILE, summary)


# ----------------------------------------------------------------------------- helpers
def _finite(v: float | None) -> float | None:
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def write_json_atomic(path: str | os.PathLike[str], data: Any) -> Path:
    """Pretty JSON (no NaN: use None) to a temporary sibling, then renamed over ``path``."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")
    os.replace(tmp, path)
    return path
