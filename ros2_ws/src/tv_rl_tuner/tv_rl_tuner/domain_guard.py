"""Domain guard (beyond the paper): a learned tuner acts only where it has been; elsewhere the
manual tuning.

A DDPG policy is trained on one manoeuvre over a range of μ and speeds; on other manoeuvres its
weights are extrapolation (docs/results.md: on the handling suite the shipped policy's max |e_x|
is above manual's in 91 of 92 cases). The guard keeps the box of the observations the policy
meets on its own training distribution — per entry e_x, e_y, e_Mz (N, N, N m), vx, vy (m/s) and
r (rad/s), min … max over greedy runs on `CALIBRATION_RUNS` seeded draws — widened by ``margin``
× its span on each side. An agent period whose observation leaves the box gets the manual W_df.

It can act only at the agent periods (2 Hz): a manoeuvre that starts inside a period whose
observation was inside the box (a steering step from straight driving) runs that period on the
policy's weights. Measured in ``scripts/domain_guard_check.py`` (docs/results.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tv_controller.observation import OBS_NAMES
from tv_rl_tuner.tuners import MANUAL_W_DF, Tuner

#: observation entries the box bounds (the pose is no input of a deployable policy)
GUARDED = ("e_x", "e_y", "e_Mz", "vx", "vy", "r")
GUARDED_INDEX = tuple(OBS_NAMES.index(name) for name in GUARDED)
#: widening of the box on each side, as a share of its span; chosen on the held-out manoeuvres
#: and validation conditions (scripts/domain_guard_check.py): 0.1 replaces no validation
#: period (0 replaced 0.3 %) and as many held-out periods as 0 does
DEFAULT_MARGIN = 0.1
CALIBRATION_RUNS = 200
CALIBRATION_SEED = 777


@dataclass(frozen=True)
class ObservationBox:
    """Per-entry bounds ``low``/``high`` (SI units) of the `GUARDED` observation entries."""

    low: tuple[float, ...]
    high: tuple[float, ...]

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.low, dtype=float), np.asarray(self.high, dtype=float)
        if lo.shape != (len(GUARDED),) or hi.shape != (len(GUARDED),):
            raise ValueError(f"an observation box needs {len(GUARDED)} low and high bounds "
                             f"({', '.join(GUARDED)})")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(lo <= hi)):
            raise ValueError("observation box bounds must be finite with low <= high")

    @classmethod
    def of(cls, observations: ArrayLike, margin: float = DEFAULT_MARGIN) -> ObservationBox:
        """The box of full observations (N, 9), widened by ``margin`` × span on each side."""
        obs = np.atleast_2d(np.asarray(observations, dtype=float))[:, GUARDED_INDEX]
        if len(obs) == 0 or not np.all(np.isfinite(obs)):
            raise ValueError("an observation box needs at least one finite observation")
        return cls(tuple(obs.min(axis=0).tolist()), tuple(obs.max(axis=0).tolist())).widened(margin)

    def widened(self, margin: float) -> ObservationBox:
        """This box widened by ``margin`` × its span on each side."""
        if not (np.isfinite(margin) and margin >= 0.0):
            raise ValueError(f"margin must be a finite number >= 0, got {margin}")
        lo, hi = np.asarray(self.low), np.asarray(self.high)
        span = hi - lo
        return ObservationBox(tuple((lo - margin * span).tolist()),
                              tuple((hi + margin * span).tolist()))

    def contains(self, observations: ArrayLike) -> NDArray[np.bool_]:
        """Whether each observation (9,) or (N, 9) lies inside the box (non-finite: outside)."""
        obs = np.atleast_2d(np.asarray(observations, dtype=float))[:, GUARDED_INDEX]
        inside = (obs >= np.asarray(self.low)) & (obs <= np.asarray(self.high))
        return np.all(inside, axis=1)

    def to_dict(self) -> dict[str, Any]:
        return {"entries": list(GUARDED), "low": list(self.low), "high": list(self.high)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ObservationBox:
        if list(data.get("entries", [])) != list(GUARDED):
            raise ValueError(f"observation box entries must be {list(GUARDED)}")
        return cls(tuple(data["low"]), tuple(data["high"]))


def calibrate_box(tuner: Tuner, controller_params: Any = None, margin: float = DEFAULT_MARGIN,
                  runs: int = CALIBRATION_RUNS, seed: int = CALIBRATION_SEED,
                  mu_range: Sequence[float] | None = None,
                  v0_kmh_range: Sequence[float] | None = None,
                  vehicle_params: Any = None) -> ObservationBox:
    """The box of what ``tuner`` observes, greedy, on ``runs`` draws (``seed``) of its training
    distribution (default the paper's; the paper manoeuvre) with ``controller_params`` and
    ``vehicle_params`` (None: the defaults). Deterministic; ~2 s for 200 runs."""
    from tv_common.units import kmh_to_mps
    from tv_controller.closed_loop import ClosedLoop
    from tv_rl_tuner.env.environment import MU_RANGE, V0_KMH_RANGE
    from tv_rl_tuner.training.returns import evaluation_conditions

    loop = ClosedLoop(vehicle_params, controller_params)
    seen: list[NDArray[np.float64]] = []

    def act(_j: int, obs: NDArray[np.float64]) -> NDArray[np.float64]:
        seen.append(np.array(obs, dtype=float))
        return tuner(obs)

    ranges = (tuple(mu_range or MU_RANGE), tuple(v0_kmh_range or V0_KMH_RANGE))
    for mu, v0 in evaluation_conditions(runs, seed, *ranges):
        loop.run(mu, kmh_to_mps(v0), "paper", w_df=act)
    return ObservationBox.of(seen, margin)


class GuardedTuner(Tuner):
    """``tuner`` inside ``box``, ``fallback`` (default the manual W_df) outside; counts the agent
    periods it replaced."""

    constant = False

    def __init__(self, tuner: Tuner, box: ObservationBox,
                 fallback: ArrayLike = MANUAL_W_DF) -> None:
        self.tuner, self.box = tuner, box
        self.fallback = np.asarray(fallback, dtype=float)
        self.name = tuner.name
        self.periods = 0
        self.replaced = 0
        self.last_replaced = False  # whether the last observation got the fallback

    def batch(self, obs: ArrayLike) -> NDArray[np.float64]:
        obs = np.atleast_2d(np.asarray(obs, dtype=float))
        w = np.array(self.tuner.batch(obs), dtype=float)
        outside = ~self.box.contains(obs)
        w[outside] = self.fallback
        self.periods += len(obs)
        self.replaced += int(outside.sum())
        self.last_replaced = bool(outside[-1])
        return w

    def describe(self) -> dict[str, Any]:
        return {**self.tuner.describe(), "domain_guard": self.box.to_dict(),
                "periods": self.periods, "replaced": self.replaced}
