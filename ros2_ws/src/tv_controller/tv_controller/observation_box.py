"""The box of observations a learned tuner was trained on, and the controller's half of the
domain guard (beyond the paper; `tv_rl_tuner.domain_guard` calibrates the boxes).

A tuner acts at the agent periods (2 Hz); a manoeuvre that starts inside a period whose first
observation lay inside the box (a steering step from straight driving) would run that period on
the policy's weights. `InPeriodGuard` closes that gap at the control rate: from the first control
step whose error, state or friction estimate μ̂ (`STEP_ENTRIES`) leave the box of what the
policy's control steps met on its training distribution, the rest of that agent period runs on
the fallback (manual) W_df, and with a ``hold`` (the guard file's, `load_step_box`) so do the next
``hold`` agent periods. The in-process loop runs the same rule in its numba kernel
(`loop_kernels.run_steps_guarded_nb`).
No numba here: the tuner node imports this module.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tv_controller.observation import OBS_NAMES

#: the "format" of a domain-guard file (`tv_rl_tuner.domain_guard.GuardBoxes`, `tv guard`)
GUARD_FILE_FORMAT = "tv domain guard boxes 1"
#: observation entries a box bounds (the pose is no input of a deployable policy)
GUARDED = ("e_x", "e_y", "e_Mz", "vx", "vy", "r")
GUARDED_INDEX = tuple(OBS_NAMES.index(name) for name in GUARDED)
#: entries of the controller's box: those and the friction estimate μ̂ its CIM used (-)
STEP_ENTRIES = (*GUARDED, "mu_hat")
#: the driver's steering a controller's box may bound as well: the road-wheel angle δ (rad) and
#: its rate over the control step (rad/s, backward difference; 0 at a run's first step)
STEER_ENTRIES = ("delta", "delta_rate")
#: the controller's boxes by ``tv guard --steer-box``: none, δ, δ and its rate
STEP_BOX_ENTRIES = {"none": STEP_ENTRIES, "angle": (*STEP_ENTRIES, "delta"),
                    "angle_rate": (*STEP_ENTRIES, *STEER_ENTRIES)}
#: the largest hold a guard takes (agent periods on the fallback after the one that tripped)
MAX_HOLD = 100


def check_hold(hold: Any) -> int:
    """``hold`` (agent periods) as an int in [0, `MAX_HOLD`]; ValueError otherwise."""
    if isinstance(hold, bool) or not isinstance(hold, (int, np.integer)) \
            or not 0 <= hold <= MAX_HOLD:
        raise ValueError(f"the guard's hold must be an integer in [0, {MAX_HOLD}] agent "
                         f"periods, got {hold!r}")
    return int(hold)


@dataclass(frozen=True)
class ObservationBox:
    """Per-entry bounds ``low``/``high`` (N, N, N m, m/s, m/s, rad/s; μ̂ -) of ``entries``: the
    `GUARDED` observation entries (the tuner's box) or one of `STEP_BOX_ENTRIES` (the
    controller's: `STEP_ENTRIES`, with the driver's δ (rad) and its rate (rad/s) or not)."""

    low: tuple[float, ...]
    high: tuple[float, ...]
    entries: tuple[str, ...] = GUARDED

    def __post_init__(self) -> None:
        if tuple(self.entries) not in (GUARDED, *STEP_BOX_ENTRIES.values()):
            raise ValueError(f"observation box entries must be {list(GUARDED)} or "
                             f"{list(STEP_ENTRIES)} (followed by 'delta', or by 'delta' and "
                             f"'delta_rate'), got {list(self.entries)}")
        object.__setattr__(self, "entries", tuple(self.entries))
        n = len(self.entries)
        lo, hi = np.asarray(self.low, dtype=float), np.asarray(self.high, dtype=float)
        if lo.shape != (n,) or hi.shape != (n,):
            raise ValueError(f"an observation box needs {n} low and high bounds "
                             f"({', '.join(self.entries)})")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi)):
            raise ValueError("observation box bounds must be finite with low <= high")

    @classmethod
    def of(cls, observations: ArrayLike, margin: float = 0.0) -> ObservationBox:
        """The box of full observations (N, 9), widened by ``margin`` × span on each side."""
        return cls.of_values(np.atleast_2d(np.asarray(observations, dtype=float))[:, GUARDED_INDEX],
                             GUARDED, margin)

    @classmethod
    def of_values(cls, values: ArrayLike, entries: tuple[str, ...],
                  margin: float = 0.0) -> ObservationBox:
        """The box of rows (N, len(entries)) of ``entries`` values, widened by ``margin``."""
        v = np.atleast_2d(np.asarray(values, dtype=float))
        if len(v) == 0 or not np.all(np.isfinite(v)):
            raise ValueError("an observation box needs at least one finite observation")
        return cls(tuple(v.min(axis=0).tolist()), tuple(v.max(axis=0).tolist()),
                   entries).widened(margin)

    def widened(self, margin: float) -> ObservationBox:
        """This box widened by ``margin`` × its span on each side."""
        if not (np.isfinite(margin) and margin >= 0.0):
            raise ValueError(f"margin must be a finite number >= 0, got {margin}")
        lo, hi = np.asarray(self.low), np.asarray(self.high)
        span = hi - lo
        return ObservationBox(tuple((lo - margin * span).tolist()),
                              tuple((hi + margin * span).tolist()), self.entries)

    def contains(self, observations: ArrayLike) -> NDArray[np.bool_]:
        """Whether each observation (9,) or (N, 9) lies inside the `GUARDED` bounds
        (non-finite: outside)."""
        obs = np.atleast_2d(np.asarray(observations, dtype=float))[:, GUARDED_INDEX]
        n = len(GUARDED)
        inside = (obs >= np.asarray(self.low[:n])) & (obs <= np.asarray(self.high[:n]))
        return np.all(inside, axis=1)

    def contains_step(self, error: ArrayLike, vx: float, vy: float, r: float,
                      mu_hat: float, delta: float = 0.0, delta_rate: float = 0.0) -> bool:
        """Whether a control step's force error (3,), vx, vy (m/s), r (rad/s) and, for a
        controller's box, the friction estimate μ̂ and (if it bounds them) the driver's
        road-wheel angle δ (rad) and its rate (rad/s) lie inside (non-finite: outside) — the
        rule of `loop_kernels.inside_nb`."""
        values = (*np.asarray(error, dtype=float).reshape(3).tolist(), vx, vy, r,
                  mu_hat, delta, delta_rate)[:len(self.entries)]
        return all(lo <= v <= hi for v, lo, hi in zip(values, self.low, self.high, strict=True))

    def arrays(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(low, high) as float64 arrays (len(entries),), for the numba kernel."""
        return np.array(self.low, dtype=np.float64), np.array(self.high, dtype=np.float64)

    def to_dict(self) -> dict[str, Any]:
        return {"entries": list(self.entries), "low": list(self.low), "high": list(self.high)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ObservationBox:
        return cls(tuple(data["low"]), tuple(data["high"]), tuple(data.get("entries", ())))


@dataclass
class InPeriodGuard:
    """Latch of the controller: from the first control step of an agent period
    (``steps_per_period`` control steps of ``dt`` s) whose force error, state and steering leave
    ``box``, the rest of that period gets ``fallback``, and so do the next ``hold`` periods (a
    trip in a held period starts the hold again) — the rule of
    `loop_kernels.run_steps_guarded_nb`.

    Per step, once its error and friction estimate are known
    (``TorqueVectoringController.step(choose=...)``): ``w = guard.choose(k, w, error, vx, vy, r,
    mu_hat, delta)``; ``last_replaced`` says whether it replaced. δ's rate is the backward
    difference to the previous step's δ (0 at the first step, and after a gap in ``step`` over
    the steps between)."""

    box: ObservationBox
    fallback: NDArray[np.float64]
    steps_per_period: int
    dt: float = 0.01
    hold: int = 0
    period: int = -1
    tripped: bool = False
    held: int = 0  # agent periods still on the fallback by the hold, the current one included
    last_replaced: bool = False
    steps_replaced: int = field(default=0)
    last_step: int | None = None
    last_delta: float = 0.0

    def choose(self, step: int, w: NDArray[np.float64], error: ArrayLike, vx: float, vy: float,
               r: float, mu_hat: float, delta: float = 0.0) -> NDArray[np.float64]:
        """The W_df of control step ``step``: ``w``, or the fallback once tripped in this period
        or while a trip in one of the ``hold`` periods before holds it."""
        period = step // self.steps_per_period
        if period != self.period:
            if self.period >= 0:  # periods later than the next one count down the hold too
                left = self.hold if self.tripped else max(self.held - 1, 0)
                self.held = max(left - max(period - self.period - 1, 0), 0)
            self.period, self.tripped = period, False
        rate = 0.0
        if self.last_step is not None and step > self.last_step:
            rate = (delta - self.last_delta) / ((step - self.last_step) * self.dt)
        self.last_step, self.last_delta = step, float(delta)
        if not self.tripped and not self.box.contains_step(error, vx, vy, r, mu_hat, delta,
                                                           rate):
            self.tripped = True
        self.last_replaced = self.tripped or self.held > 0
        if self.last_replaced:
            self.steps_replaced += 1
            return self.fallback
        return w


def read_guard_file(path: Path) -> dict[str, Any]:
    """The JSON of a domain-guard file; ValueError naming the file if missing or not one."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"domain-guard file not found: {path} (make it with: tv guard POLICY)")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a valid domain-guard file ({exc})") from exc
    if not isinstance(data, dict) or data.get("format") != GUARD_FILE_FORMAT:
        raise ValueError(f"{path}: not a domain-guard file (expected format "
                         f"{GUARD_FILE_FORMAT!r})")
    return data


def load_step_box(path: Path) -> tuple[ObservationBox, int]:
    """The controller's box (``step``) of a domain-guard file and its hold (agent periods; a
    file without one: 0)."""
    data = read_guard_file(path)
    try:
        return ObservationBox.from_dict(data["step"]), check_hold(data.get("hold", 0))
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: not a valid domain-guard file ({exc})") from exc
