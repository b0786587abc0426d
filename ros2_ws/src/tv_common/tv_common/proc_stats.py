"""What a node process costs, read from Linux ``/proc``: start time, memory, CPU time.

Used by the nodes (start-up time in their log), ``tv launch`` (start-up time, each node's peak
RSS in the run summary) and ``tv bench graph``. Every reader returns None when the process is
gone (or ``/proc`` is not there), never raises.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable


def _status_kb(pid: int | str, key: str) -> int | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def rss_mb(pid: int | str = "self") -> float | None:
    """Resident set size now [MB]."""
    kb = _status_kb(pid, "VmRSS")
    return None if kb is None else kb / 1024


def peak_rss_mb(pid: int | str = "self") -> float | None:
    """Peak resident set size so far (``VmHWM``) [MB]."""
    kb = _status_kb(pid, "VmHWM")
    return None if kb is None else kb / 1024


def _stat_fields(pid: int | str) -> list[str] | None:
    try:
        with open(f"/proc/{pid}/stat") as f:
            text = f.read()
    except OSError:
        return None
    return text[text.rindex(")") + 2:].split()  # the fields after "pid (comm)"


def cpu_seconds(pid: int | str = "self") -> float | None:
    """User + system CPU time of the process so far [s]."""
    fields = _stat_fields(pid)
    if fields is None:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def start_monotonic(pid: int | str = "self") -> float | None:
    """When the process started, on the ``time.monotonic`` clock [s] (10 ms resolution: the
    kernel counts the start in clock ticks since boot; no suspend is assumed since then)."""
    fields = _stat_fields(pid)
    if fields is None:
        return None
    since_boot = int(fields[19]) / os.sysconf("SC_CLK_TCK")
    return since_boot - time.clock_gettime(time.CLOCK_BOOTTIME) + time.monotonic()


class PeakRss:
    """Samples the peak RSS of some processes in a thread until `stop` (a process's VmHWM
    can only be read while it runs: the last sample before it exits stands)."""

    def __init__(self, pids: Callable[[], dict[str, int | None]], period: float = 0.2) -> None:
        self._pids, self._period = pids, period
        self.peak_mb: dict[str, float] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def sample(self) -> None:
        for name, pid in self._pids().items():
            mb = None if pid is None else peak_rss_mb(pid)
            if mb is not None:
                self.peak_mb[name] = max(mb, self.peak_mb.get(name, 0.0))

    def _run(self) -> None:
        while not self._stop.wait(self._period):
            self.sample()

    def stop(self) -> dict[str, float]:
        """Stop sampling; the peak RSS of each process seen [MB]."""
        self._stop.set()
        self._thread.join(2.0)
        return {name: round(mb, 1) for name, mb in self.peak_mb.items()}
