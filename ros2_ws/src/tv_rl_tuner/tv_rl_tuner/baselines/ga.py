"""Genetic-algorithm baseline (SPEC §5): one constant W_df diagonal in [40, 1000]^4.

Objective (minimised): the mean over a fixed, seeded set of conditions (μ, v0) drawn from the
training distribution (μ ~ U[0.4, 0.6], v0 ~ U[80, 130] km/h, manoeuvre ``paper``) of the
**episode cost**

    J = Σ_periods 0.01 (10 ē_x² + 5 ē_y² + 5 ē_Mz²)  [+ P_term (1 + n_lost / n_periods)]

i.e. exactly the environment's per-period cost (`tv_rl_tuner.env.reward.period_cost`, ē² the
mean of the squared error over each 0.5 s agent period) summed over the episode, plus, for an
episode that terminated (|β| > 8°), a large penalty P_term (default 1e9, orders of magnitude
above any surviving episode's cost) that grows with the number of agent periods n_lost the
episode did not reach, so that surviving longer still ranks better among terminated episodes.
``GAConfig.cost_weights`` (``tv ga --cost-weights WX,WY,WMZ``) replaces the paper's error weights
(10, 5, 5) for the experiment beyond the paper (docs/beyond_paper.md).

The GA is **pygad** (maintained library; real-valued genes, ``gene_space`` = [40, 1000] per gene,
steady-state parent selection, uniform crossover, per-gene replacement mutation, elitism). Its
fitness is −J.

Evaluation: pygad's ``fitness_batch_size`` = population size hands the whole population to one
fitness call, which runs population × conditions vehicles in **one** `BatchClosedLoop` (constant
W_df → one numba call per batch). That removes the per-solution Python/process overhead entirely
(a run is ~15 ms of numba time; process-pool pickling and start-up would cost as much as the
work on 2 cores). ``parallel=True`` additionally spreads the vehicles of the batch over numba
threads (all cores); the numbers are identical either way, so the result depends on the seed only.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import T_ERR, BatchClosedLoop
from tv_controller.params import ControllerParams, load_controller_params
from tv_rl_tuner.env.environment import (
    EPISODE_DURATION_S,
    MU_RANGE,
    TRAIN_SCENARIO,
    V0_KMH_RANGE,
)
from tv_rl_tuner.env.objective import DEFAULT_OBJECTIVE, Reference, make_objective, trace_periods
from tv_rl_tuner.env.reward import ERROR_WEIGHTS, check_error_weights, period_cost
from tv_rl_tuner.env.spaces import W_MAX, W_MIN
from tv_rl_tuner.tuners import MANUAL_W_DF
from tv_sim.params import SimConfig

TERMINATION_PENALTY = 1e9


@dataclass(frozen=True)
class GAConfig:
    """GA settings (pygad names in parentheses). Defaults: ~1–2 min on a 2-core laptop."""

    seed: int = 0  # pygad random_seed and the conditions' seed
    generations: int = 30  # num_generations
    population: int = 20  # sol_per_pop
    parents_mating: int = 8  # num_parents_mating
    keep_elitism: int = 2  # keep_elitism
    parent_selection_type: str = "sss"  # steady-state selection
    crossover_type: str = "uniform"
    crossover_probability: float = 0.9
    mutation_type: str = "random"
    mutation_probability: float = 0.25  # per gene; replacement by U[40, 1000]
    conditions: int = 8  # number of (μ, v0) training conditions
    termination_penalty: float = TERMINATION_PENALTY
    scenario: str = TRAIN_SCENARIO
    duration: float = EPISODE_DURATION_S
    parallel: bool = True  # numba threads over the batch's vehicles
    cost_weights: tuple[float, float, float] = ERROR_WEIGHTS  # (w_x, w_y, w_Mz); paper: 10, 5, 5
    controller_params: str = "paper"  # controller preset name or YAML path
    objective: str = DEFAULT_OBJECTIVE  # the cost: "relative" or "paper" (env.objective)
    # beyond the paper: one member of the initial population is the manual W_df (the incumbent
    # a tuning must beat); None = yes, except for the paper objective (its GA stays the paper's)
    include_manual: bool | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "cost_weights", check_error_weights(self.cost_weights))
        for name in ("generations", "population", "parents_mating", "conditions"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"GA {name} must be >= 1, got {getattr(self, name)}")
        if self.parents_mating > self.population:
            raise ValueError("parents_mating must be <= population")
        if not 0 <= self.keep_elitism <= self.population:
            raise ValueError("keep_elitism must be in [0, population]")


@dataclass(frozen=True)
class Condition:
    """One training condition: friction μ (-), initial speed (km/h), scenario name."""

    mu: float
    v0_kmh: float
    scenario: str = TRAIN_SCENARIO

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def draw_conditions(n: int, seed: int, scenario: str = TRAIN_SCENARIO,
                    mu_range: tuple[float, float] = MU_RANGE,
                    v0_kmh_range: tuple[float, float] = V0_KMH_RANGE) -> list[Condition]:
    """``n`` conditions from the training distribution, reproducible for ``seed``."""
    rng = np.random.default_rng(seed)
    mu = rng.uniform(*mu_range, size=n)
    v0 = rng.uniform(*v0_kmh_range, size=n)
    return [Condition(float(m), float(v), scenario) for m, v in zip(mu, v0, strict=True)]


# ----------------------------------------------------------------------------- cost
class EpisodeCost:
    """Episode costs of constant W_df candidates on fixed conditions, batched.

    ``costs(W (S, 4)) -> (S, C)``: the S × C vehicles run in one `BatchClosedLoop`.
    """

    def __init__(self, conditions: list[Condition], termination_penalty: float =
                 TERMINATION_PENALTY, duration: float = EPISODE_DURATION_S,
                 parallel: bool = False, controller_params: ControllerParams | None = None,
                 sim_config: SimConfig | None = None,
                 weights: ArrayLike = ERROR_WEIGHTS,
                 objective: str = DEFAULT_OBJECTIVE) -> None:
        if not conditions:
            raise ValueError("at least one condition is required")
        scenarios = {c.scenario for c in conditions}
        if len(scenarios) != 1:
            raise ValueError(f"all conditions must share one scenario, got {sorted(scenarios)}")
        self.conditions = list(conditions)
        self.scenario = scenarios.pop()
        self.termination_penalty = float(termination_penalty)
        self.weights = check_error_weights(weights)
        self.duration = float(duration)
        self.loop = BatchClosedLoop(controller_params=controller_params, sim_config=sim_config,
                                    parallel=parallel)
        self.mu = np.array([c.mu for c in conditions])
        self.v0 = kmh_to_mps(np.array([c.v0_kmh for c in conditions]))
        self.n_evaluations = 0
        self.objective = make_objective(objective, self.weights)
        self.refs: list[Reference] | None = None
        if self.objective.needs_reference:  # the manual run of every condition, once
            traces, _ = self.loop.run(self.mu, self.v0, self.scenario, w_df=None,
                                      duration=self.duration)
            self.refs = [Reference.from_periods(*trace_periods(tr, self.loop.steps_per_agent))
                         for tr in traces]

    def costs(self, w_df: ArrayLike) -> NDArray[np.float64]:
        """(S, C) episode costs J of the S candidate W_df rows on the C conditions: the
        ``paper`` cost (module docstring) or the ``relative`` objective's −Σ r_j."""
        w = np.atleast_2d(np.asarray(w_df, dtype=np.float64))
        s, c = w.shape[0], len(self.conditions)
        loop = self.loop
        traces, _ = loop.run(np.tile(self.mu, s), np.tile(self.v0, s), self.scenario,
                             w_df=np.repeat(w, c, axis=0), duration=self.duration)
        self.n_evaluations += s
        if self.refs is not None:
            per = loop.steps_per_agent
            return np.array([self.objective.episode_objective(
                trace_periods(tr, per)[0], self.refs[i % c])
                for i, tr in enumerate(traces)]).reshape(s, c)
        per = loop.steps_per_agent
        n_periods = loop.n_agent_steps
        out = np.empty(s * c)
        for i in range(s * c):
            k = int(loop.k_next[i])
            e2 = loop.buf[i, :k, T_ERR : T_ERR + 3] ** 2
            starts = np.arange(0, k, per)
            counts = np.minimum(starts + per, k) - starts
            msq = np.add.reduceat(e2, starts, axis=0) / counts[:, None]
            cost = float(np.sum(period_cost(msq, self.weights)))
            if loop.terminated[i]:
                lost = n_periods - len(starts)
                cost += self.termination_penalty * (1.0 + lost / n_periods)
            out[i] = cost
        return out.reshape(s, c)

    def mean_cost(self, w_df: ArrayLike) -> NDArray[np.float64]:
        """(S,) mean episode cost over the conditions (the GA objective)."""
        return self.costs(w_df).mean(axis=1)


# ----------------------------------------------------------------------------- GA
@dataclass
class GAResult:
    best_w_df: list[float]
    best_cost: float
    initial_best_cost: float
    manual_cost: float
    history: list[float]  # best cost per generation; [0] = initial population
    best_condition_costs: list[float]
    best_terminated: int  # conditions on which the best W_df terminated
    n_evaluations: int
    wall_time_s: float
    config: GAConfig
    conditions: list[Condition]
    initial_population: list[list[float]]

    def to_json(self) -> dict[str, Any]:
        import pygad

        wx, wy, wz = self.config.cost_weights
        return {
            "best_w_df": self.best_w_df,
            "best_cost": self.best_cost,
            "initial_best_cost": self.initial_best_cost,
            "manual_w_df": list(MANUAL_W_DF),
            "manual_cost": self.manual_cost,
            "cost": ("mean over conditions of sum over agent periods of "
                     f"0.01 ({wx:g} mean(e_x^2) + {wy:g} mean(e_y^2) + {wz:g} mean(e_Mz^2)) "
                     "+ termination_penalty (1 + lost_periods / periods) if terminated")
            if self.config.objective == "paper" else
            "mean over conditions of the relative objective -sum_j r_j "
            "(tv_rl_tuner.env.objective)",
            "objective": self.config.objective,
            "cost_weights": list(self.config.cost_weights),
            "best_condition_costs": self.best_condition_costs,
            "best_terminated": self.best_terminated,
            "library": {"name": "pygad", "version": pygad.__version__},
            "settings": dataclasses.asdict(self.config),
            "bounds": [W_MIN, W_MAX],
            "conditions": [c.as_dict() for c in self.conditions],
            "history_best_cost": self.history,
            "initial_population": self.initial_population,
            "seed": self.config.seed,
            "n_evaluations": self.n_evaluations,
            "wall_time_s": self.wall_time_s,
        }


def run_ga(config: GAConfig | None = None,
           on_generation: Callable[[int, float], None] | None = None,
           conditions: list[Condition] | None = None) -> GAResult:
    """Run the pygad GA; ``on_generation(generation, best_cost)`` is called after each one."""
    import pygad

    cfg = config or GAConfig()
    t0 = time.perf_counter()
    conds = conditions or draw_conditions(cfg.conditions, cfg.seed, cfg.scenario)
    cost = EpisodeCost(conds, cfg.termination_penalty, cfg.duration, cfg.parallel,
                       weights=cfg.cost_weights,
                       controller_params=load_controller_params(cfg.controller_params),
                       objective=cfg.objective)

    def fitness(_ga: Any, solutions: NDArray, _idx: Any) -> NDArray[np.float64]:
        return -cost.mean_cost(solutions)

    def generation_done(ga: Any) -> None:
        if on_generation is not None:
            on_generation(int(ga.generations_completed), -float(np.max(ga.last_generation_fitness)))

    include_manual = cfg.objective != "paper" if cfg.include_manual is None else cfg.include_manual
    extra: dict[str, Any] = {}
    if include_manual:  # uniform population (seeded) with the manual weights as its first member
        pop = np.random.default_rng(cfg.seed).uniform(W_MIN, W_MAX, size=(cfg.population, 4))
        pop[0] = MANUAL_W_DF
        extra["initial_population"] = pop
    ga = pygad.GA(
        **extra,
        num_generations=cfg.generations,
        num_parents_mating=cfg.parents_mating,
        sol_per_pop=cfg.population,
        num_genes=4,
        gene_type=float,
        gene_space={"low": W_MIN, "high": W_MAX},
        init_range_low=W_MIN,
        init_range_high=W_MAX,
        fitness_func=fitness,
        fitness_batch_size=cfg.population,
        parent_selection_type=cfg.parent_selection_type,
        keep_elitism=cfg.keep_elitism,
        crossover_type=cfg.crossover_type,
        crossover_probability=cfg.crossover_probability,
        mutation_type=cfg.mutation_type,
        mutation_probability=cfg.mutation_probability,
        mutation_by_replacement=True,
        random_seed=cfg.seed,
        on_generation=generation_done,
        suppress_warnings=True,
    )
    ga.run()
    best, best_fit, _ = ga.best_solution(pop_fitness=ga.last_generation_fitness)
    history = [-float(f) for f in ga.best_solutions_fitness[: cfg.generations + 1]]
    best = np.clip(np.asarray(best, dtype=np.float64), W_MIN, W_MAX)
    per_cond = cost.costs(best[None, :])[0]
    manual = float(cost.mean_cost(np.array([MANUAL_W_DF]))[0])
    n_term = int(np.sum(per_cond >= cfg.termination_penalty))
    return GAResult(
        best_w_df=[float(v) for v in best],
        best_cost=-float(best_fit),
        initial_best_cost=history[0],
        manual_cost=manual,
        history=history,
        best_condition_costs=[float(v) for v in per_cond],
        best_terminated=n_term,
        n_evaluations=int(cost.n_evaluations),
        wall_time_s=time.perf_counter() - t0,
        config=cfg,
        conditions=conds,
        initial_population=np.asarray(ga.initial_population, dtype=np.float64).tolist(),
    )


def format_cost(cost: float) -> str:
    """Compact cost for progress lines."""
    return "nan" if not math.isfinite(cost) else f"{cost:.4g}"
