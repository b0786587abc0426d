"""Objectives of the W_df tuning problem: the per-period reward of the MDP, the episode cost the GA
minimises and the ``objective`` column of `tv eval` (lower is better), as named presets.

``paper`` — the paper's reward (`tv_rl_tuner.env.reward`, bit-identical):
``r_j = −0.01 (10 ē_x² + 5 ē_y² + 5 ē_Mz²) + 6 M + N``; the GA's episode cost is its own
``Σ 0.01 (…) + termination penalty`` (`tv_rl_tuner.baselines.ga`), and the episode objective
of `tv eval` is −Σ r_j.

``relative`` (beyond the paper; the default; docs/design.md) — the improvement over the manual
tuning on the same episode. A reference run with the manual W_df (same condition, same controller
preset: one in-process run, ~10 ms) gives the scales M_x = max |e_x|, B = max |β| and
Y = mean ē_y² of the episode and ē_y,j² of each period j; then

    c_j = (max_j |e_x| / M_x)²                                  what W_df moves: the paper's metric
        + λ_β · max(0, max_j |β| − (1 − m) B) / B               never more sideslip than manual
        + λ_y · (ē_y,j² − ē_y,j²,ref) / Y                       lateral error against manual's
        + C_term · [terminated in period j]
    r_j = −c_j ,   λ_β = 100,  λ_y = 10,  m = 0,  C_term = 50.

``(λ_β, λ_y, m)`` are the objective's ``terms`` (``tv train --objective-terms``; the defaults are
the values above; m is a margin below the manual run's max |β| where the hinge starts). Heavier
λ_β, λ_y and margins of 1–3 % were measured in the seed study and did worse on validation
(docs/results.md, "Seed study").

The e_x term rewards every reduction of the force-error peaks (normalised, so every condition
counts alike); the β hinge costs nothing as long as no period's sideslip exceeds the manual
run's maximum. The e_y term is signed: over an episode it sums to λ_y N (RMS e_y² − RMS e_y,ref²)
/ Y, so it measures exactly the RMS-e_y comparison with manual (a first version hinged it per
period; it then charged period-to-period noise and ranked policies that beat manual on all
three metrics below manual — docs/results.md). The paper's reward is 99.9 % ē_y², a term W_df
barely moves, which is why a policy trained on it trades e_x for a sliver of e_y. At the manual
weights c_j is the e_x term alone.

``BETA_HINGES`` (beyond the paper; the learner's reward only, `TorqueVectoringEnv` ``beta_hinge``):
``episode`` is the hinge above, on the manual run's max |β| over the whole episode B; ``so_far``
puts the manual run's peak up to the end of period j, B_j = max_{k ≤ j} max_k |β_ref|, in B's
place in the threshold (still divided by B): ``max(0, max_j |β| − (1 − m) B_j) / B``. The last
period's threshold is B, so a run that never exceeds B_j keeps max |β| ≤ (1 − m) B as well, and a
rise above manual's sideslip is charged in the period it happens, not only once the run passes
manual's final peak. A ``beta_step`` C > 0 (beyond the paper; the learner's reward only) adds a
fixed C to every period whose max |β| is above the hinge's threshold, so that a small excess
costs at least C per period instead of an amount proportional to it. An ``ex_hinge`` λ_x > 0
(beyond the paper; the learner's reward only) adds ``λ_x · max(0, max_j |e_x| − M_x) / M_x``:
the e_x term above sums every period's peak, so a run can lower most periods and exceed manual's
max |e_x| in one and still score better; the hinge charges that period. These learner terms
travel together as `LearnerTerms`; `Objective.episode_objective` (what `tv eval` and the GA
report) uses none of them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tv_rl_tuner.env.reward import (
    ERROR_WEIGHTS,
    check_error_weights,
    parse_three_numbers,
    reward_terms,
)

OBJECTIVES = ("relative", "paper")
DEFAULT_OBJECTIVE = "relative"
HINGE_WEIGHT = 100.0  # λ_β
EY_WEIGHT = 10.0  # λ_y
BETA_MARGIN = 0.0  # m
RELATIVE_TERMS = (HINGE_WEIGHT, EY_WEIGHT, BETA_MARGIN)
TERMINATION_COST = 50.0
BETA_HINGES = ("episode", "so_far")


@dataclass(frozen=True)
class PeriodStats:
    """What one agent period produced: mean squared errors (3,), max absolute errors (3,),
    max |β| (rad), termination in the period."""

    mean_sq_error: NDArray[np.float64]
    max_abs_error: NDArray[np.float64]
    max_abs_beta: float
    terminated: bool


@dataclass(frozen=True)
class Reference:
    """The manual run of the same episode: per-period stats and the episode scales."""

    periods: list[PeriodStats]
    max_abs_ex: float  # M_x, N
    max_abs_beta: float  # B, rad
    mean_sq_ey: float  # Y, N²

    @classmethod
    def from_periods(cls, periods: list[PeriodStats], n_steps: list[int]) -> Reference:
        w = np.asarray(n_steps, dtype=np.float64)
        msq_y = np.array([p.mean_sq_error[1] for p in periods])
        return cls(periods,
                   max(float(max(p.max_abs_error[0] for p in periods)), 1e-9),
                   max(float(max(p.max_abs_beta for p in periods)), 1e-9),
                   max(float(np.sum(msq_y * w) / np.sum(w)), 1e-9))

    def beta_peak_so_far(self, j: int) -> float:
        """B_j: the manual run's max |β| (rad) over its periods 0 … j (the last one beyond)."""
        return float(max(p.max_abs_beta for p in self.periods[:min(j, len(self.periods) - 1) + 1]))


def check_beta_hinge(name: str) -> str:
    """``name`` if it is one of `BETA_HINGES`, else ValueError."""
    if name not in BETA_HINGES:
        raise ValueError(f"unknown beta hinge {name!r}; known: {', '.join(BETA_HINGES)}")
    return name


@dataclass(frozen=True)
class LearnerTerms:
    """The learner's reward terms beyond the objective (module docstring): the β hinge's
    threshold (`BETA_HINGES`), the step C above it and the e_x hinge's weight λ_x; the defaults
    add nothing."""

    beta_hinge: str = "episode"
    beta_step: float = 0.0
    ex_hinge: float = 0.0

    def __post_init__(self) -> None:
        check_beta_hinge(self.beta_hinge)
        for name in ("beta_step", "ex_hinge"):
            value = float(getattr(self, name))
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value}")
            object.__setattr__(self, name, value)

    @property
    def changes_reward(self) -> bool:
        """Whether any term differs from the objective's own reward."""
        return self != LearnerTerms()


NO_LEARNER_TERMS = LearnerTerms()


@dataclass(frozen=True)
class Objective:
    """A named objective; ``error_weights`` only for ``paper`` (its reward's (10, 5, 5)),
    ``terms`` (λ_β, λ_y, m) only for ``relative``."""

    name: str
    error_weights: tuple[float, float, float] = field(default=ERROR_WEIGHTS)
    terms: tuple[float, float, float] = field(default=RELATIVE_TERMS)

    def __post_init__(self) -> None:
        if self.name not in OBJECTIVES:
            raise ValueError(f"unknown objective {self.name!r}; known: {', '.join(OBJECTIVES)}")
        object.__setattr__(self, "error_weights", check_error_weights(self.error_weights))
        object.__setattr__(self, "terms", check_objective_terms(self.terms))
        if self.name == "paper" and self.terms != RELATIVE_TERMS:
            raise ValueError("objective terms apply to the relative objective only")

    @property
    def needs_reference(self) -> bool:
        """Whether the reward needs the manual reference run of the episode."""
        return self.name == "relative"

    @property
    def learner_reward_scale(self) -> float:
        """The factor that brings this objective's rewards to O(1) for the learner."""
        return 1e-5 if self.name == "paper" else 1.0

    def period_reward(self, stats: PeriodStats, j: int, ref: Reference | None,
                      learner: LearnerTerms = NO_LEARNER_TERMS) -> float:
        """Reward r_j of agent period j (paper units for ``paper``); ``learner`` as for
        `period_cost`."""
        if self.name == "paper":
            return reward_terms(stats.mean_sq_error, stats.max_abs_error, stats.terminated,
                                self.error_weights).reward
        return -self.period_cost(stats, j, ref, learner)

    def period_cost(self, stats: PeriodStats, j: int, ref: Reference | None,
                    learner: LearnerTerms = NO_LEARNER_TERMS) -> float:
        """c_j of the ``relative`` objective (module docstring), with the learner's terms
        ``learner`` (`LearnerTerms`: the default adds none): the sum of `period_parts`, in
        their order."""
        cost = 0.0
        for part in self.period_parts(stats, j, ref, learner).values():
            cost += part  # a plain left fold: sum() of floats rounds otherwise on Python ≥ 3.12
        return float(cost)

    def period_parts(self, stats: PeriodStats, j: int, ref: Reference | None,
                     learner: LearnerTerms = NO_LEARNER_TERMS) -> dict[str, float]:
        """The terms of `period_cost`: ``ex`` (max_j |e_x| / M_x)², ``hinge`` the β hinge
        (``so_far`` puts the manual run's β peak up to period j in its threshold),
        ``beta_step`` (added when the period's max |β| is above that threshold), ``ex_hinge``
        (max |e_x| above M_x), ``ey`` the signed e_y term, ``termination``."""
        if ref is None:
            raise ValueError("the relative objective needs the episode's manual reference run")
        r = ref.periods[min(j, len(ref.periods) - 1)]
        hinge_weight, ey_weight, margin = self.terms
        peak = ref.max_abs_beta if learner.beta_hinge == "episode" \
            else ref.beta_peak_so_far(j)
        excess = stats.max_abs_beta - (1.0 - margin) * peak
        return {
            "ex": (stats.max_abs_error[0] / ref.max_abs_ex) ** 2,
            "hinge": hinge_weight * max(0.0, excess) / ref.max_abs_beta,
            "beta_step": learner.beta_step if learner.beta_step and excess > 0.0 else 0.0,
            "ex_hinge": learner.ex_hinge * max(0.0, stats.max_abs_error[0] - ref.max_abs_ex)
            / ref.max_abs_ex if learner.ex_hinge else 0.0,
            "ey": ey_weight * (stats.mean_sq_error[1] - r.mean_sq_error[1]) / ref.mean_sq_ey,
            "termination": TERMINATION_COST if stats.terminated else 0.0,
        }

    def episode_objective(self, periods: list[PeriodStats], ref: Reference | None) -> float:
        """The episode's value under this objective, lower is better: −Σ r_j."""
        return float(-sum(self.period_reward(p, j, ref) for j, p in enumerate(periods)))


def check_objective_terms(terms: ArrayLike) -> tuple[float, float, float]:
    """(λ_β, λ_y, m) as floats: three finite numbers, weights ≥ 0, 0 ≤ m < 1; else ValueError."""
    t = np.asarray(terms, dtype=np.float64)
    if t.shape != (3,) or not np.all(np.isfinite(t)):
        raise ValueError(f"objective terms must be three finite numbers BETA,EY,MARGIN, got "
                         f"{np.asarray(terms).tolist()}")
    if t[0] < 0 or t[1] < 0 or not 0.0 <= t[2] < 1.0:
        raise ValueError(f"objective terms: weights must be >= 0 and the margin in [0, 1), got "
                         f"{t.tolist()}")
    return (float(t[0]), float(t[1]), float(t[2]))


def parse_objective_terms(text: str) -> tuple[float, float, float]:
    """``"BETA,EY,MARGIN"`` (e.g. ``"100,10,0"``) → validated terms; raises ValueError."""
    return check_objective_terms(parse_three_numbers(text, "BETA,EY,MARGIN"))


def make_objective(name: str = DEFAULT_OBJECTIVE, error_weights: ArrayLike = ERROR_WEIGHTS,
                   terms: ArrayLike = RELATIVE_TERMS) -> Objective:
    """The objective ``name`` (``relative`` or ``paper``)."""
    return Objective(str(name), tuple(np.asarray(error_weights, dtype=np.float64).tolist()),
                     check_objective_terms(terms))


def trace_periods(trace, steps_per_agent: int) -> tuple[list[PeriodStats], list[int]]:
    """The agent periods of a finished run (a `tv_controller.trace.Trace`): stats and lengths."""
    out, lengths = [], []
    n = len(trace)
    for k0 in range(0, n, steps_per_agent):
        k1 = min(k0 + steps_per_agent, n)
        e = trace.error[k0:k1]
        last = k1 == n
        out.append(PeriodStats(np.mean(e**2, axis=0), np.max(np.abs(e), axis=0),
                               float(np.max(np.abs(trace.beta[k0:k1]))),
                               bool(trace.terminated and last)))
        lengths.append(k1 - k0)
    return out, lengths


def reference_run(loop, mu: float, v0: float, scenario, duration: float) -> Reference:
    """The manual run of an episode on ``loop`` (a ClosedLoop with the episode's controller
    preset; v0 in m/s) as a `Reference`: ``loop.reset``, ``loop.run_rest()`` (the kernel, which
    may run in another thread), `reference_of`."""
    loop.reset(mu, v0, scenario, duration)
    loop.run_rest()
    return reference_of(loop)


def reference_of(loop) -> Reference:
    """The `Reference` of the manual run that ``loop`` has just finished."""
    return Reference.from_periods(*trace_periods(loop.trace(), loop.steps_per_agent))
