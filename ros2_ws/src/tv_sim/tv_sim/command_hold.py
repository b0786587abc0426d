"""What the simulator applies when wheel-torque commands are late or stop (SPEC.md §2).

A command answering the current control step is applied exactly as received. A late one is held:
the last correction δT stays on top of the present driver torque for ``timeout`` seconds; after
that the correction ramps linearly to zero over ``ramp_time`` seconds (driver torque only).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class CommandHold:
    """Command selection with hold and ramp-out; times in seconds of sim time, torques in N·m."""

    t_max: float
    timeout: float = 0.05
    ramp_time: float = 0.2
    _t_last: float = field(default=-math.inf, repr=False)
    _correction: np.ndarray = field(default_factory=lambda: np.zeros(4), repr=False)

    def __post_init__(self) -> None:
        for name in ("t_max", "timeout", "ramp_time"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"CommandHold.{name} = {value!r} must be finite and >= 0")

    def receive(self, t: float, correction: np.ndarray) -> None:
        """Record the correction of a command received at sim time ``t``."""
        self._t_last = t
        self._correction = np.array(correction, dtype=np.float64)

    def ramp_factor(self, t: float) -> float:
        """Share of the last correction still applied at sim time ``t`` (1 → 0)."""
        age = t - self._t_last
        if age <= self.timeout:
            return 1.0
        if self.ramp_time == 0.0:
            return 0.0
        return max(0.0, 1.0 - (age - self.timeout) / self.ramp_time)

    def held_torque(self, t: float, driver_torque: np.ndarray) -> np.ndarray:
        """Torque for a step without a fresh command: driver torque + the fading correction."""
        cmd = np.asarray(driver_torque, dtype=np.float64) + self.ramp_factor(t) * self._correction
        return np.clip(cmd, -self.t_max, self.t_max)

    @property
    def stale(self) -> bool:
        """True before the first command."""
        return not math.isfinite(self._t_last)
