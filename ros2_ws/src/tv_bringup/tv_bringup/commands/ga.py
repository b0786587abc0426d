"""``tv ga``: tune one constant W_df with the genetic-algorithm baseline (SPEC §5).

Example: ``tv ga --seed 0 --out runs/ga-0.json`` (defaults take ~1–2 min on 2 cores).
Writes a JSON with best_w_df, best_cost, manual_cost, the library name and version, every GA
setting, the conditions, the per-generation best cost, the seed and the wall time.
``--cost-weights WX,WY,WMZ`` replaces the paper's error weights (10, 5, 5) of the cost
(docs/beyond_paper.md); they are recorded as ``cost_weights`` in the JSON.
"""

from __future__ import annotations

import argparse
import json
import sys

from tv_bringup.arguments import (
    add_controller_params,
    controller_params,
    error_weights_arg,
    nonnegative_float,
    nonnegative_int,
    output_file,
    positive_int,
    probability,
)
from tv_rl_tuner.baselines.ga import TERMINATION_PENALTY, GAConfig, format_cost, run_ga
from tv_rl_tuner.env.reward import ERROR_WEIGHTS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = GAConfig()
    parser.add_argument("--seed", type=nonnegative_int, default=d.seed,
                        help="GA and conditions seed")
    parser.add_argument("--out", type=output_file, required=True, help="result JSON path")
    parser.add_argument("--generations", type=positive_int, default=d.generations)
    parser.add_argument("--population", type=positive_int, default=d.population)
    parser.add_argument("--conditions", type=positive_int, default=d.conditions,
                        help="number of (mu, v0) training conditions")
    parser.add_argument("--parents", type=positive_int, default=d.parents_mating,
                        help="parents mating per generation")
    parser.add_argument("--elitism", type=nonnegative_int, default=d.keep_elitism)
    parser.add_argument("--mutation-probability", type=probability,
                        default=d.mutation_probability)
    parser.add_argument("--termination-penalty", type=nonnegative_float,
                        default=TERMINATION_PENALTY)
    parser.add_argument("--cost-weights", type=error_weights_arg, default=ERROR_WEIGHTS,
                        metavar="WX,WY,WMZ",
                        help="error weights of the cost (default 10,5,5 = the paper's; beyond "
                             "the paper: docs/beyond_paper.md)")
    parser.add_argument("--serial", action="store_true",
                        help="one thread (default: numba threads over all cores; same result)")
    parser.add_argument("--objective", choices=("relative", "paper"), default="relative",
                        help="the cost: relative (improvement over manual, docs/design.md) or "
                        "paper (the paper's cost; --cost-weights apply to it) "
                        "(default: %(default)s)")
    add_controller_params(parser, "the weights are tuned for")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    if args.objective != "paper" and tuple(args.cost_weights) != tuple(ERROR_WEIGHTS):
        print("tv ga: --cost-weights applies to --objective paper only", file=sys.stderr)
        return 2
    controller_params(args.controller_params)
    try:
        cfg = GAConfig(
            seed=args.seed,
            generations=args.generations,
            population=args.population,
            parents_mating=min(args.parents, args.population),
            keep_elitism=min(args.elitism, args.population),
            mutation_probability=args.mutation_probability,
            conditions=args.conditions,
            termination_penalty=args.termination_penalty,
            parallel=not args.serial,
            cost_weights=args.cost_weights,
            controller_params=args.controller_params,
            objective=args.objective,
        )
    except (ValueError, FileNotFoundError) as exc:
        print(f"tv ga: {exc}", file=sys.stderr)
        return 2
    from tqdm import tqdm

    bar = tqdm(total=cfg.generations, desc="GA", unit="gen", disable=args.quiet,
               file=sys.stderr, dynamic_ncols=True)

    def progress(gen: int, best: float) -> None:
        bar.set_postfix_str(f"gen {gen} best cost {format_cost(best)}", refresh=False)
        bar.update(1)

    try:
        result = run_ga(cfg, on_generation=progress)
    finally:
        bar.close()
    data = result.to_json()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(data, indent=2) + "\n")
    w = ", ".join(f"{v:.1f}" for v in result.best_w_df)
    ratio = result.best_cost / result.manual_cost if result.manual_cost else float("nan")
    print(f"best W_df = [{w}]  cost {format_cost(result.best_cost)} "
          f"(initial best {format_cost(result.initial_best_cost)}, manual "
          f"{format_cost(result.manual_cost)}, ratio to manual {ratio:.3f}); "
          f"{result.n_evaluations} evaluations in {result.wall_time_s:.1f} s → {args.out}")
    return 0
