"""Evaluation protocol of SPEC §7 (paper §V): DDPG, GA and manual on the paper's conditions.

Conditions (``grid="paper"``): μ ∈ {0.4, 0.45, …, 0.7} at v0 = 100 km/h and v0 ∈ {70, 80, …, 130}
km/h at μ = 0.4, manoeuvre ``paper`` (the shared condition μ 0.4 / 100 km/h is run once), plus
the out-of-distribution case (tv_sim scenario ``ood``: μ 0.3, 80 km/h, steering step).
``grid="tiny"`` keeps one μ (0.4 at 100 km/h) and one v0 (80 km/h at μ 0.4) for tests.

Each run is one 15 s closed-loop episode (`ClosedLoop.run`); a constant tuner takes the
one-kernel fast path, the DDPG tuner picks W_df from the observation at every agent step. Every
condition also gets a row ``no_tv`` (torque vectoring off), and every row the episode's value
under the objective in use (``objective_name``, ``objective``: lower is better; the ``relative``
objective's reference is the manual run of the same condition, `tv_rl_tuner.env.objective`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop, Metrics, Trace
from tv_rl_tuner.domain_guard import guard_as_deployed
from tv_rl_tuner.env.objective import DEFAULT_OBJECTIVE, Reference, make_objective, trace_periods
from tv_rl_tuner.tuners import Tuner, schedule
from tv_sim.manoeuvres import SCENARIOS

PAPER_MUS = (0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7)
PAPER_V0S_KMH = (70.0, 80.0, 90.0, 100.0, 110.0, 120.0, 130.0)
BASE_MU = 0.4
BASE_V0_KMH = 100.0
PAPER_SCENARIO = "paper"
OOD_SCENARIO = "ood"
GRIDS = ("paper", "tiny")

#: Keys of every row of eval.json, in order.
ROW_KEYS = ("mu", "v0_kmh", "scenario", "tuner", "max_abs_ex", "rms_ex", "rms_ey", "rms_emz",
            "max_abs_beta_deg", "terminated", "t_end", "mean_P", "objective_name", "objective")
NO_TV = "no_tv"
#: The two figure cases: the base condition and the OOD case.
FIGURE_CASES = ("mu0.4_v100", "ood")


@dataclass(frozen=True)
class EvalCondition:
    mu: float
    v0_kmh: float
    scenario: str = PAPER_SCENARIO

    @property
    def key(self) -> tuple[float, float, str]:
        return (round(self.mu, 6), round(self.v0_kmh, 6), self.scenario)


@dataclass(frozen=True)
class Grid:
    """The μ sweep (at BASE_V0), the v0 sweep (at BASE_MU) and the OOD condition."""

    name: str
    mus: tuple[float, ...]
    v0s_kmh: tuple[float, ...]
    ood: EvalCondition

    def mu_conditions(self) -> list[EvalCondition]:
        return [EvalCondition(m, BASE_V0_KMH) for m in self.mus]

    def v0_conditions(self) -> list[EvalCondition]:
        return [EvalCondition(BASE_MU, v) for v in self.v0s_kmh]

    def base(self) -> EvalCondition:
        return EvalCondition(BASE_MU, BASE_V0_KMH)

    def conditions(self) -> list[EvalCondition]:
        """Unique conditions in table order, then the base condition (for the figures) if it
        is missing, then the OOD case."""
        out: dict[tuple, EvalCondition] = {}
        for c in [*self.mu_conditions(), *self.v0_conditions(), self.base(), self.ood]:
            out.setdefault(c.key, c)
        return list(out.values())


def make_grid(name: str = "paper") -> Grid:
    ood_sc = SCENARIOS[OOD_SCENARIO]
    ood = EvalCondition(float(ood_sc.mu), float(ood_sc.v0_kmh), OOD_SCENARIO)
    if name == "paper":
        return Grid(name, PAPER_MUS, PAPER_V0S_KMH, ood)
    if name == "tiny":
        return Grid(name, (BASE_MU,), (80.0,), ood)
    raise ValueError(f"unknown grid {name!r}; known: {', '.join(GRIDS)}")


def validation_conditions(mu_range: tuple[float, float] | None = None,
                          v0_kmh_range: tuple[float, float] | None = None,
                          ) -> list[EvalCondition]:
    """The 20 validation conditions that choose learner settings and shipped policies (never
    the test grid): the ``tv bench train`` evaluation episodes (10 (μ, v0) draws from the
    training distribution, seed 12345) plus 10 more (seed 54321), paper manoeuvre. The
    distribution defaults to the paper's; a wider training range (``tv train --mu-range
    --v0-range``) draws its validation conditions from that range with the same seeds."""
    from tv_rl_tuner.env.environment import MU_RANGE, V0_KMH_RANGE
    from tv_rl_tuner.training.returns import evaluation_conditions

    ranges = (mu_range or MU_RANGE, v0_kmh_range or V0_KMH_RANGE)
    pairs = evaluation_conditions(10, 12_345, *ranges) + evaluation_conditions(10, 54_321, *ranges)
    return [EvalCondition(mu, v0) for mu, v0 in pairs]


def beats_manual(metrics: Metrics, manual: Metrics) -> bool:
    """A validation win (the rule that chooses settings and policies, ``scripts/tuner_study.py``):
    max |e_x|, max |β| and RMS e_y each ≤ manual's, and the run did not terminate."""
    return bool(metrics.max_abs_ex <= manual.max_abs_ex
                and metrics.max_abs_beta_deg <= manual.max_abs_beta_deg
                and metrics.rms_ey <= manual.rms_ey and not metrics.terminated)


# ----------------------------------------------------------------------------- running
@dataclass
class Run:
    condition: EvalCondition
    tuner: str
    metrics: Metrics
    trace: Trace
    objective_name: str = ""
    objective: float = float("nan")

    def row(self) -> dict[str, Any]:
        m = self.metrics
        vals = {
            "mu": self.condition.mu,
            "v0_kmh": self.condition.v0_kmh,
            "scenario": self.condition.scenario,
            "tuner": self.tuner,
            "max_abs_ex": m.max_abs_ex,
            "rms_ex": m.rms_ex,
            "rms_ey": m.rms_ey,
            "rms_emz": m.rms_emz,
            "max_abs_beta_deg": m.max_abs_beta_deg,
            "terminated": bool(m.terminated),
            "t_end": m.t_end,
            "mean_P": m.mean_P,
            "objective_name": self.objective_name,
            "objective": self.objective,
        }
        return {k: _json_safe(vals[k]) for k in ROW_KEYS}


def _json_safe(v: Any) -> Any:
    if isinstance(v, float | np.floating):
        v = float(v)
        return v if math.isfinite(v) else None
    return v


def run_tuner(loop: ClosedLoop, tuner: Tuner, cond: EvalCondition) -> tuple[Trace, Metrics]:
    """One episode of ``tuner`` on ``cond`` (in the observation layout the tuner reads)."""
    return loop.run(cond.mu, kmh_to_mps(cond.v0_kmh), cond.scenario, w_df=schedule(tuner))


def versus_manual(loop: ClosedLoop, tuner: Tuner, conditions: Sequence[EvalCondition],
                  manual: Sequence[Metrics]) -> list[dict[str, Any]]:
    """``tuner`` on ``loop`` against the manual W_df's runs ``manual`` (one per condition): per
    condition the max |e_x| ratio, the change of max |β| (°) and of RMS e_y (N), whether max
    |e_x| ≤ manual's, a termination where manual completes, the periods ``loop``'s sideslip
    shield put on manual and the validation win (`beats_manual`) — the measurement that chooses
    settings, shipped policies (``scripts/tuner_study.py``) and ``tv train``'s checkpoints."""
    rows = []
    for cond, ref in zip(conditions, manual, strict=True):
        _, m = run_tuner(loop, tuner, cond)
        rows.append({"mu": cond.mu, "v0_kmh": cond.v0_kmh,
                     "ex_ratio": m.max_abs_ex / ref.max_abs_ex,
                     "dbeta_deg": m.max_abs_beta_deg - ref.max_abs_beta_deg,
                     "drms_ey": m.rms_ey - ref.rms_ey,
                     "terminated": m.terminated and not ref.terminated,
                     "ex_le_manual": m.max_abs_ex <= ref.max_abs_ex,
                     "shield_periods": loop.shield_periods, "win": beats_manual(m, ref)})
    return rows


@dataclass
class Evaluation:
    grid: Grid
    tuners: list[str]
    runs: list[Run] = field(default_factory=list)

    def get(self, cond: EvalCondition, tuner: str) -> Run:
        for r in self.runs:
            if r.tuner == tuner and r.condition.key == cond.key:
                return r
        raise KeyError((cond, tuner))

    def rows(self) -> list[dict[str, Any]]:
        return [r.row() for r in self.runs]

    def figure_traces(self) -> dict[str, dict[str, Trace]]:
        """{case: {tuner: trace}} for the two figure cases."""
        cases = {FIGURE_CASES[0]: self.grid.base(), FIGURE_CASES[1]: self.grid.ood}
        return {case: {t: self.get(c, t).trace for t in self.tuners} for case, c in cases.items()}


def evaluate(tuners: Sequence[Tuner], grid: Grid | str = "paper",
             loop: ClosedLoop | None = None, objective: str = DEFAULT_OBJECTIVE,
             shielded: Sequence[str] = (), shield_horizon: int = 1,
             guards: Mapping[str, Any] | None = None) -> Evaluation:
    """Run every tuner and no TV on every condition of the grid; each run's episode value under
    ``objective`` (the ``relative`` objective's reference: the manual run of the condition).
    The tuners named in ``shielded`` run behind the sideslip shield
    (`ClosedLoop.set_sideslip_shield`, beyond the paper) with ``shield_horizon``; a tuner named
    in ``guards`` behind both halves of its domain guard (`domain_guard.GuardBoxes`, as
    `domain_guard.guard_as_deployed` deploys them; beyond the paper)."""
    grid = make_grid(grid) if isinstance(grid, str) else grid
    names = [t.name for t in tuners]
    guards = dict(guards or {})
    if len(set(names + [NO_TV])) != len(names) + 1:
        raise ValueError(f"tuner names must be unique and not {NO_TV!r}, got {names}")
    loop = loop or ClosedLoop()
    for what, named in (("shielded", shielded), ("guarded", guards)):
        unknown = set(named) - set(names)
        if unknown:
            raise ValueError(f"{what} tuners {sorted(unknown)} are not among {names}")
    no_tv = ClosedLoop(loop.vehicle_params, loop.controller_params, loop.sim_config,
                       tv_enabled=False)
    own: dict[str, tuple[ClosedLoop, Tuner]] = {}  # tuners on a loop of their own
    for t in tuners:
        if t.name in shielded or t.name in guards:
            tl = ClosedLoop(loop.vehicle_params, loop.controller_params, loop.sim_config,
                            controller_vehicle_params=loop.controller_vehicle_params)
            if t.name in shielded:
                tl.set_sideslip_shield(horizon=shield_horizon)
            if t.name in guards:
                own[t.name] = (tl, guard_as_deployed(tl, t, guards[t.name]))
            else:
                own[t.name] = (tl, t)
    obj = make_objective(objective)
    ev = Evaluation(grid, [*names, NO_TV])
    per = loop.steps_per_agent
    for cond in grid.conditions():
        v0 = kmh_to_mps(cond.v0_kmh)
        ref = None
        if obj.needs_reference:
            ref = Reference.from_periods(*trace_periods(
                loop.run(cond.mu, v0, cond.scenario, w_df=None)[0], per))
        runs = [(t.name, *run_tuner(*own.get(t.name, (loop, t)), cond)) for t in tuners]
        runs.append((NO_TV, *no_tv.run(cond.mu, v0, cond.scenario)))
        for name, trace, metrics in runs:
            value = obj.episode_objective(trace_periods(trace, per)[0], ref)
            ev.runs.append(Run(cond, name, metrics, trace, obj.name, value))
    return ev


# ----------------------------------------------------------------------------- tables
def _cell(run: Run) -> str:
    v = run.metrics.max_abs_ex
    s = "nan" if not math.isfinite(v) else f"{v:.0f}"
    return s + (" †" if run.metrics.terminated else "")


def _ratio(num: Run, den: Run) -> str:
    a, b = num.metrics.max_abs_ex, den.metrics.max_abs_ex
    return f"{a / b:.2f}" if (math.isfinite(a) and math.isfinite(b) and b > 0) else "n/a"


def _table(header: str, labels: list[str], conds: list[EvalCondition], ev: Evaluation) -> str:
    lines = [f"| {header} | " + " | ".join(labels) + " |",
             "|---|" + "---|" * len(labels)]
    for t in ev.tuners:
        lines.append(f"| {t} | " + " | ".join(_cell(ev.get(c, t)) for c in conds) + " |")
    if "manual" in ev.tuners:
        for t in ev.tuners:
            if t != "manual":
                cells = [_ratio(ev.get(c, t), ev.get(c, "manual")) for c in conds]
                lines.append(f"| {t}/manual | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _fmt_num(v: float) -> str:
    return f"{v:g}"


def format_tables(ev: Evaluation) -> str:
    """Both paper tables (max |e_x| in N; † = terminated, |β| > 8°) plus the OOD case."""
    g = ev.grid
    mu_c, v0_c = g.mu_conditions(), g.v0_conditions()
    parts = [
        f"max |e_x| (N), manoeuvre paper, v0 = {_fmt_num(BASE_V0_KMH)} km/h",
        "",
        _table("μ", [_fmt_num(m) for m in g.mus], mu_c, ev),
        "",
        f"max |e_x| (N), manoeuvre paper, μ = {_fmt_num(BASE_MU)}",
        "",
        _table("v0 km/h", [_fmt_num(v) for v in g.v0s_kmh], v0_c, ev),
        "",
        f"out-of-distribution case (scenario {g.ood.scenario}: μ = {_fmt_num(g.ood.mu)}, "
        f"v0 = {_fmt_num(g.ood.v0_kmh)} km/h)",
        "",
        "| tuner | max abs e_x (N) | RMS e_x (N) | RMS e_y (N) | RMS e_Mz (N m) | "
        "max abs β (°) | terminated | t_end (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for t in ev.tuners:
        m = ev.get(g.ood, t).metrics
        parts.append(f"| {t} | {m.max_abs_ex:.0f} | {m.rms_ex:.0f} | {m.rms_ey:.0f} | "
                     f"{m.rms_emz:.0f} | {m.max_abs_beta_deg:.2f} | "
                     f"{'yes' if m.terminated else 'no'} | {m.t_end:.2f} |")
    parts += ["", "† terminated (|β| > 8°) before the end of the 15 s run"]
    return "\n".join(parts)
