"""Which process made a realtime step miss its deadline (``tv bench graph``).

The sim (``stats_path``, realtime) logs per step k: when it published the state, the deadline
(the next tick of its grid), when it woke at the deadline and when the command arrived; the
controller (``stats_path``) logs when it received the state and published the command. All
on ``time.monotonic`` (CLOCK_MONOTONIC, one clock for every process of the machine), so a step
splits into four stretches, each spent in one process:

    sim publishes late ──▶ controller receives ──▶ controller publishes ──▶ sim receives
      (sim: ``publish``)   (controller: ``to_controller``: its DDS thread or executor)
                                                 (controller: ``compute``)
                                                                   (sim: ``to_sim``)

plus ``sim_wake`` (the sim itself woke late at the deadline). A missed step is attributed to
the stretch that exceeded its median by the most, and that stretch's process. Pure: no ROS.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence

import numpy as np

#: stretch -> the process it is spent in
PROCESS = {"publish": "sim", "to_controller": "controller", "compute": "controller",
           "to_sim": "sim", "sim_wake": "sim"}


def longest_run(steps: Sequence[int]) -> int:
    """Length of the longest run of consecutive step numbers (a multi-step stall)."""
    best = run = 0
    last = None
    for k in sorted(steps):
        run = run + 1 if last is not None and k == last + 1 else 1
        best, last = max(best, run), k
    return best


def attribute(sim: dict[str, list[float]], controller: dict[str, list[float]] | None,
              period: float) -> dict[str, object]:
    """Attribution of the missed steps of one realtime run.

    ``sim``: columns ``step, published, deadline, woke, command`` (command NaN = missed);
    ``controller``: columns ``step, received, published`` (None: sim-side stretches only).
    Returns ``{"missed": n, "taken_after_deadline": n, "by_process": {...}, "by_stretch":
    {...}, "longest_run": n, "median_ms": {stretch: ms}, "worst": [(step, stretch, excess ms),
    ...]}``; ``taken_after_deadline``: commands that had arrived when the sim woke late and that
    it took from its queue then (before that fix each was counted as a missed deadline).
    """
    step = np.asarray(sim["step"], dtype=np.int64)
    published = np.asarray(sim["published"], dtype=np.float64)
    deadline = np.asarray(sim["deadline"], dtype=np.float64)
    woke = np.asarray(sim["woke"], dtype=np.float64)
    command = np.asarray(sim["command"], dtype=np.float64)
    n = step.size
    stretch = {name: np.full(n, np.nan) for name in PROCESS}
    stretch["publish"] = published - (deadline - period)  # late against its own grid
    stretch["sim_wake"] = woke - deadline
    if controller is not None and len(controller.get("step", ())):
        index = {int(k): i for i, k in enumerate(controller["step"])}
        rows = np.array([index.get(int(k), -1) for k in step])
        have = rows >= 0
        received = np.full(n, np.nan)
        sent = np.full(n, np.nan)
        received[have] = np.asarray(controller["received"])[rows[have]]
        sent[have] = np.asarray(controller["published"])[rows[have]]
        stretch["to_controller"] = received - published
        stretch["compute"] = sent - received
        stretch["to_sim"] = command - sent
        # a command still on its way at the deadline: the rest of the way counts
        late = np.isnan(command) & ~np.isnan(sent)
        stretch["to_sim"][late] = woke[late] - sent[late]
        not_received = np.isnan(received)
        stretch["to_controller"][not_received] = woke[not_received] - published[not_received]
    median = {name: float(np.nanmedian(v)) if np.any(~np.isnan(v)) else math.nan
              for name, v in stretch.items()}
    missed = np.flatnonzero(np.isnan(command))
    by_stretch: Counter[str] = Counter()
    worst = []
    for i in missed:
        excess = {name: v[i] - median[name] for name, v in stretch.items()
                  if not (math.isnan(v[i]) or math.isnan(median[name]))}
        if not excess:
            by_stretch["unknown"] += 1
            continue
        name = max(excess, key=excess.get)
        by_stretch[name] += 1
        worst.append((int(step[i]), name, round(1e3 * excess[name], 2)))
    by_process: Counter[str] = Counter()
    for name, count in by_stretch.items():
        by_process[PROCESS.get(name, "unknown")] += count
    worst.sort(key=lambda row: -row[2])
    with np.errstate(invalid="ignore"):
        taken_late = int(np.sum(command > deadline))
    return {"missed": int(missed.size), "taken_after_deadline": taken_late,
            "by_process": dict(by_process),
            "by_stretch": dict(by_stretch), "longest_run": longest_run(step[missed].tolist()),
            "median_ms": {k: round(1e3 * v, 3) for k, v in median.items()},
            "worst": worst[:10]}
