#!/usr/bin/env python3
"""What a W_df *schedule* can do on one condition: the headroom a tuner could reach (issue 13).

For each validation condition (`tv_rl_tuner.evaluation.evaluate.validation_conditions`, drawn
from the training distribution, disjoint from the test table) the genetic algorithm of the GA
baseline's library (pygad) searches an open-loop schedule — one W_df diagonal per agent period,
30 × 4 genes, log-spaced in [40, 1000], the initial population around the manual W_df — for the
lowest max |e_x| with max |β| and RMS e_y not above the manual run's (a penalty per excess,
termination costs most). The whole population runs in one `BatchClosedLoop` per generation.

A schedule knows the condition and the time, which a tuner does not, so this is an upper
reference, not a tuner: if it finds "wins without a trade" far below the trained policies'
e_x ratios, the misses are the learner's, not the physics'. Prints and writes JSON.

Usage: ``python scripts/schedule_bound.py --preset envelope --conditions 3 --json out.json``
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import pygad
from tqdm import tqdm

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import BatchClosedLoop, ClosedLoop
from tv_controller.params import load_controller_params
from tv_rl_tuner.env.spaces import W_MAX, W_MIN
from tv_rl_tuner.evaluation.evaluate import validation_conditions


def search(preset: str, mu: float, v0_kmh: float, generations: int, population: int,
           seed: int) -> dict:
    """The best schedule pygad finds on (μ, v0 km/h) and its metrics against manual."""
    cp = load_controller_params(preset)
    loop = ClosedLoop(controller_params=cp)
    _, ref = loop.run(mu, kmh_to_mps(v0_kmh), "paper")
    n_periods = loop.n_agent_steps
    batch = BatchClosedLoop(controller_params=cp)
    manual = np.tile(np.log(np.asarray(cp.w_df_manual, dtype=np.float64)), n_periods)

    def evaluate(genes: np.ndarray) -> tuple[np.ndarray, list]:
        w = np.exp(genes.reshape(len(genes), n_periods, 4))
        _, ms = batch.run(np.full(len(genes), mu), np.full(len(genes), kmh_to_mps(v0_kmh)),
                          "paper", w_df=np.transpose(w, (1, 0, 2)))
        ex = np.array([m.max_abs_ex for m in ms]) / ref.max_abs_ex
        db = np.array([m.max_abs_beta_deg for m in ms]) - ref.max_abs_beta_deg
        dy = np.array([m.rms_ey for m in ms]) - ref.rms_ey
        term = np.array([m.terminated for m in ms], dtype=np.float64)
        cost = ex + 100.0 * np.maximum(db, 0.0) + 0.1 * np.maximum(dy, 0.0) + 10.0 * term
        return cost, ms

    rng = np.random.default_rng(seed)
    init = manual + 0.3 * rng.standard_normal((population, n_periods * 4)) * \
        (np.arange(population) > 0)[:, None]  # row 0: the manual weights themselves
    bar = tqdm(total=generations, desc=f"μ {mu:.3f}, {v0_kmh:.1f} km/h", unit="gen")
    ga = pygad.GA(
        num_generations=generations, num_parents_mating=population // 4,
        sol_per_pop=population, num_genes=n_periods * 4, gene_type=float,
        initial_population=init, fitness_batch_size=population,
        gene_space={"low": math.log(W_MIN), "high": math.log(W_MAX)},
        fitness_func=lambda _ga, genes, _idx: -evaluate(np.asarray(genes))[0],
        parent_selection_type="sss", crossover_type="uniform", mutation_type="random",
        mutation_percent_genes=5, random_mutation_min_val=-0.3, random_mutation_max_val=0.3,
        keep_elitism=2, random_seed=seed, on_generation=lambda _ga: bar.update(1),
        suppress_warnings=True)
    ga.run()
    bar.close()
    best, _, _ = ga.best_solution(ga.last_generation_fitness)
    _, (m,) = evaluate(np.asarray(best)[None, :])
    ex, db, dy = (m.max_abs_ex / ref.max_abs_ex, m.max_abs_beta_deg - ref.max_abs_beta_deg,
                  m.rms_ey - ref.rms_ey)
    return {"mu": mu, "v0_kmh": v0_kmh, "ex_ratio": ex, "dbeta_deg": db, "drms_ey": dy,
            "terminated": bool(m.terminated),
            "win": bool(ex <= 1.0 and db <= 0.0 and dy <= 0.0 and not m.terminated),
            "schedule": np.exp(np.asarray(best).reshape(n_periods, 4)).round(1).tolist()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="envelope", help="controller preset (default envelope)")
    ap.add_argument("--conditions", type=int, default=3,
                    help="the first N validation conditions by ascending μ (default 3)")
    ap.add_argument("--generations", type=int, default=40)
    ap.add_argument("--population", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None, help="write the result here")
    args = ap.parse_args()
    conds = sorted(validation_conditions(), key=lambda c: c.mu)[:args.conditions]
    rows = [search(args.preset, c.mu, c.v0_kmh, args.generations, args.population, args.seed)
            for c in conds]
    for r in rows:
        print(f"μ {r['mu']:.3f} v0 {r['v0_kmh']:.1f} km/h: max |e_x| {r['ex_ratio']:.3f}× manual, "
              f"Δ max |β| {r['dbeta_deg']:+.3f}°, Δ RMS e_y {r['drms_ey']:+.1f} N, "
              f"win {r['win']}")
    out = {"preset": args.preset, "generations": args.generations,
           "population": args.population, "seed": args.seed, "library": "pygad " +
           pygad.__version__, "rows": rows}
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
