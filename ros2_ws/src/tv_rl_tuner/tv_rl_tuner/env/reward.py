"""Reward of one agent period of the W_df tuning MDP (SPEC §5, paper §IV), in paper units.

``r = −0.01 (10 ē_x² + 5 ē_y² + 5 ē_Mz²) + 6 M + N`` with ē² the mean over the period's control
steps of the squared force error, M = 0 if the episode terminated in the period else 1, N = 1 if
max |e_x| and max |e_y| over the period are both < 200 N (strictly). The error weights (10, 5, 5)
are the paper's and the default; every function here takes other ``weights`` (w_x, w_y, w_Mz) for
the experiment beyond the paper (docs/beyond_paper.md): ``−0.01 (w_x ē_x² + w_y ē_y² +
w_Mz ē_Mz²) + 6 M + N``; M, N and the factor 0.01 never change.

The environments (`tv_rl_tuner.env.environment`), the GA's episode cost
(`tv_rl_tuner.baselines.ga`) and the recorded datasets (`tv_rl_tuner.training.dataset`) all use
these functions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Reward weights of the squared errors (e_x, e_y, e_Mz) and the overall factor (paper §IV).
#: The default of every ``weights`` / ``reward_weights`` argument.
ERROR_WEIGHTS = (10.0, 5.0, 5.0)
COST_FACTOR = 0.01
#: Bonus for a period without termination (M) and for small errors (N), and N's threshold.
SURVIVAL_BONUS = 6.0
ACCURACY_BONUS = 1.0
ACCURACY_THRESHOLD_N = 200.0

ErrorWeights = tuple[float, float, float]


def check_error_weights(weights: ArrayLike) -> ErrorWeights:
    """``weights`` as a (w_x, w_y, w_Mz) tuple of floats; raises ValueError unless they are three
    finite, non-negative numbers, not all zero."""
    if weights is ERROR_WEIGHTS:
        return ERROR_WEIGHTS
    try:
        w = np.asarray(weights, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"error weights must be 3 numbers (w_x, w_y, w_Mz), got {weights!r}"
                         ) from exc
    if w.shape != (3,):
        raise ValueError(f"error weights must be 3 numbers (w_x, w_y, w_Mz), got {weights!r}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"error weights must be finite and >= 0, got {weights!r}")
    if not np.any(w > 0):
        raise ValueError(f"error weights must not all be zero, got {weights!r}")
    return (float(w[0]), float(w[1]), float(w[2]))


def parse_three_numbers(text: str, names: str) -> list[float]:
    """``"A,B,C"`` → three floats; ValueError naming the expected ``names`` (e.g. WX,WY,WMZ)."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        if len(parts) == 3 and all(parts):
            return [float(p) for p in parts]
    except ValueError:
        pass
    raise ValueError(f"expected three comma-separated numbers {names}, got {text!r}")


def parse_error_weights(text: str) -> ErrorWeights:
    """``"WX,WY,WMZ"`` (e.g. ``"10,0,5"``) → validated weights; raises ValueError."""
    return check_error_weights(parse_three_numbers(text, "WX,WY,WMZ"))


def period_cost(mean_sq_error: ArrayLike,
                weights: ArrayLike = ERROR_WEIGHTS) -> NDArray[np.float64] | float:
    """``0.01 (10 ē_x² + 5 ē_y² + 5 ē_Mz²)`` of mean squared errors (..., 3) in N², N², (N m)²;
    other error ``weights`` (w_x, w_y, w_Mz) replace (10, 5, 5)."""
    msq = np.asarray(mean_sq_error, dtype=np.float64)
    wx, wy, wz = check_error_weights(weights)  # elementwise (not a dot product): same rounding
    cost = COST_FACTOR * (wx * msq[..., 0] + wy * msq[..., 1] + wz * msq[..., 2])
    return float(cost) if cost.ndim == 0 else cost


@dataclass(frozen=True)
class RewardTerms:
    """The parts of one period's reward: ``reward = −cost + 6 M + N`` (paper units)."""

    reward: float
    cost: float
    M: int  # noqa: N815 - the paper's symbol
    N: int  # noqa: N815

    def as_dict(self) -> dict[str, float | int]:
        return {"reward": self.reward, "cost": self.cost, "M": self.M, "N": self.N}


def reward_terms(mean_sq_error: ArrayLike, max_abs_error: ArrayLike, terminated: bool,
                 weights: ArrayLike = ERROR_WEIGHTS) -> RewardTerms:
    """Reward of one agent period and its terms (see the module docstring)."""
    mabs = np.asarray(max_abs_error, dtype=np.float64)
    cost = float(period_cost(mean_sq_error, weights))
    m = 0 if terminated else 1
    n = int(bool(mabs[0] < ACCURACY_THRESHOLD_N and mabs[1] < ACCURACY_THRESHOLD_N))
    return RewardTerms(-cost + SURVIVAL_BONUS * m + ACCURACY_BONUS * n, cost, m, n)


def reward(mean_sq_error: ArrayLike, max_abs_error: ArrayLike, terminated: bool,
           weights: ArrayLike = ERROR_WEIGHTS) -> float:
    """``r = −0.01 (10 ē_x² + 5 ē_y² + 5 ē_Mz²) + 6 M + N`` of one agent period (paper units).

    mean_sq_error: (ē_x², ē_y², ē_Mz²); max_abs_error: (max|e_x|, max|e_y|, max|e_Mz|) over the
    period; terminated: the episode terminated (|β| > 8°) in this period (M = 0); weights: the
    error weights (w_x, w_y, w_Mz) replacing (10, 5, 5) (beyond the paper).
    """
    return reward_terms(mean_sq_error, max_abs_error, terminated, weights).reward


def batch_reward_terms(mean_sq_error: NDArray, max_abs_error: NDArray, terminated: NDArray,
                       active: NDArray, weights: ArrayLike = ERROR_WEIGHTS) -> dict[str, NDArray]:
    """Vectorised `reward_terms` for N environments; inactive rows get zeros."""
    msq = np.where(active[:, None], mean_sq_error, 0.0)
    mabs = np.where(active[:, None], max_abs_error, np.inf)
    cost = period_cost(msq, weights)
    m = np.where(active & ~terminated, 1, 0)
    n = np.where(active & (mabs[:, 0] < ACCURACY_THRESHOLD_N)
                 & (mabs[:, 1] < ACCURACY_THRESHOLD_N), 1, 0)
    rew = np.where(active, -cost + SURVIVAL_BONUS * m + ACCURACY_BONUS * n, 0.0)
    return {"reward": rew, "cost": np.where(active, cost, 0.0), "M": m, "N": n}
