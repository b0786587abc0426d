"""Realtime scheduling of a node process (``--rt``): SCHED_FIFO, locked memory, CPU affinity.

A node on the normal (CFS) scheduler shares the CPUs fairly with every other process on the
machine; under load its 100 Hz step can wait tens of milliseconds for a CPU. With ``--rt`` a
node process

- runs every thread under ``SCHED_FIFO`` at ``priority`` (1–99; ``os.sched_setscheduler``):
  it preempts any normal process the moment its timer or a message wakes it. Applied before
  rclpy starts, so the DDS threads created later inherit it; threads that already exist are
  switched too (``/proc/self/task``);
- locks its memory (``mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT)`` through ctypes):
  no page the process has touched is ever paged out and faulted back in mid-step. ``ONFAULT``
  locks pages as they are touched instead of populating every mapping at once (without it the
  8 MB stack reserve of each of ~17 threads and the DDS segments became resident: the
  controller went from 180 to 513 MB);
- optionally runs on the CPUs ``cpus`` only (``os.sched_setaffinity``).

Linux's RT throttling (``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default) keeps a
runaway FIFO thread from taking a CPU entirely. Each step that the process is not allowed to
take (no CAP_SYS_NICE, RLIMIT_MEMLOCK) is reported, not fatal: `apply` returns what it did.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from dataclasses import dataclass

MCL_CURRENT, MCL_FUTURE, MCL_ONFAULT = 1, 2, 4


@dataclass(frozen=True)
class RtConfig:
    """What ``--rt`` asks for: FIFO priority, memory locking, CPUs (None: any)."""

    priority: int = 80
    lock_memory: bool = True
    cpus: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        if not 1 <= self.priority <= 99:
            raise ValueError(f"realtime priority {self.priority} is not in 1..99")
        if self.cpus is not None and not self.cpus:
            raise ValueError("realtime cpus: an empty list")


def parse_cpus(text: str) -> tuple[int, ...]:
    """``"1"``, ``"0,1"`` or ``"0-3"`` → CPU numbers; ValueError for anything else."""
    cpus: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if "-" in part:
            lo, hi = (int(v) for v in part.split("-", 1))
            cpus += range(lo, hi + 1)
        elif part:
            cpus.append(int(part))
    if not cpus or min(cpus) < 0:
        raise ValueError(f"not a CPU list: {text!r}")
    return tuple(sorted(set(cpus)))


def _threads() -> list[int]:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


def apply(config: RtConfig) -> dict[str, object]:
    """Apply ``config`` to this process (every thread); returns what took effect:
    ``{"policy": "SCHED_FIFO", "priority": p, "mlockall": bool, "cpus": [...], "errors": [...]}``.
    """
    done: dict[str, object] = {"policy": "SCHED_OTHER", "priority": 0, "mlockall": False,
                               "cpus": sorted(os.sched_getaffinity(0)), "errors": []}
    errors: list[str] = done["errors"]  # type: ignore[assignment]
    if config.cpus is not None:
        try:
            for tid in _threads():
                os.sched_setaffinity(tid, config.cpus)
            done["cpus"] = sorted(os.sched_getaffinity(0))
        except OSError as exc:
            errors.append(f"sched_setaffinity {list(config.cpus)}: {exc.strerror}")
    try:
        param = os.sched_param(config.priority)
        for tid in _threads():
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
        done["policy"], done["priority"] = "SCHED_FIFO", config.priority
    except OSError as exc:
        errors.append(f"SCHED_FIFO priority {config.priority}: {exc.strerror}")
    if config.lock_memory:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE | MCL_ONFAULT) == 0:
            done["mlockall"] = True
        else:
            errors.append(f"mlockall(ONFAULT): {os.strerror(ctypes.get_errno())}")
    return done


def describe(done: dict[str, object]) -> str:
    """One line for a node's log: what `apply` did."""
    text = (f"realtime: {done['policy']} priority {done['priority']}, mlockall "
            f"{'on' if done['mlockall'] else 'off'}, CPUs {done['cpus']}")
    if done["errors"]:
        text += f" (not applied: {'; '.join(done['errors'])})"
    return text


def add_arguments(parser: object, prefix: str = "") -> None:
    """``--rt``, ``--rt-priority``, ``--rt-cpus``, ``--rt-no-mlock`` on an argparse parser."""
    parser.add_argument("--rt", action="store_true",
                        help="realtime scheduling: SCHED_FIFO, mlockall (tv_common.realtime)")
    parser.add_argument("--rt-priority", type=int, default=RtConfig.priority, metavar="P",
                        help=f"SCHED_FIFO priority 1..99 with --rt (default: {RtConfig.priority})")
    parser.add_argument("--rt-cpus", type=parse_cpus, default=None, metavar="LIST",
                        help="with --rt, run on these CPUs only, e.g. 1 or 0-1 (default: any)")
    parser.add_argument("--rt-no-mlock", action="store_true",
                        help="with --rt, do not lock the process's memory")


def from_options(options: object) -> RtConfig | None:
    """The `RtConfig` of parsed `add_arguments` options, or None without ``--rt``."""
    if not getattr(options, "rt", False):
        return None
    return RtConfig(priority=options.rt_priority, lock_memory=not options.rt_no_mlock,
                    cpus=options.rt_cpus)


def to_arguments(config: RtConfig | None) -> list[str]:
    """The command-line options that give a node ``config`` (none for None)."""
    if config is None:
        return []
    out = ["--rt", "--rt-priority", str(config.priority)]
    if config.cpus is not None:
        out += ["--rt-cpus", ",".join(map(str, config.cpus))]
    if not config.lock_memory:
        out.append("--rt-no-mlock")
    return out


#: the PM QoS device: while a process holds it open with a value written, no CPU enters an idle
#: state whose exit latency exceeds that many microseconds (Documentation/power/pm_qos_interface)
CPU_LATENCY_DEVICE = "/dev/cpu_dma_latency"


class CpuLatency:
    """Hold the machine's CPU wake-up latency limit at ``us`` µs while in the ``with`` block
    (``tv launch --cpu-latency US``).

    ``0`` keeps idle CPUs polling instead of halting: on this VM (cpuidle driver ``haltpoll``,
    states POLL and haltpoll) a halted vCPU takes a hypervisor exit to wake, which is most of a
    cross-process hop in realtime mode; measured in docs/design.md. The cost is that idle CPUs
    spin (100 % busy) for as long as the limit is held. The limit ends when the file is closed,
    also when the process dies. ``OSError`` with the device's name when it is missing or not
    writable (root or CAP_SYS_ADMIN is needed)."""

    def __init__(self, us: int, device: str = CPU_LATENCY_DEVICE) -> None:
        if not 0 <= int(us) <= 2_000_000_000:
            raise ValueError(f"CPU latency must be in [0, 2e9] µs, got {us}")
        self.us, self.device = int(us), device
        self._fd: int | None = None

    def __enter__(self) -> CpuLatency:
        try:
            self._fd = os.open(self.device, os.O_WRONLY)
            os.write(self._fd, int(self.us).to_bytes(4, "little", signed=True))
        except OSError as exc:
            if self._fd is not None:
                os.close(self._fd)
                self._fd = None
            raise OSError(exc.errno, f"cannot hold {self.device} at {self.us} µs: "
                          f"{exc.strerror} (needs root or CAP_SYS_ADMIN)") from None
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def current_cpu_latency(device: str = CPU_LATENCY_DEVICE) -> int:
    """The machine's current CPU latency limit, µs (the device's value)."""
    with open(device, "rb") as f:
        return int.from_bytes(f.read(4), "little", signed=True)
