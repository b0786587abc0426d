#!/usr/bin/env python3
"""Benchmark of the tv_sim plant (issue 3); prints JSON to stdout (and to --json PATH).

Measures, after a numba warm-up, the median wall time of:
- one vehicle, ``paper`` manoeuvre, 15 s at 1 ms physics / 10 ms control, driven from a numba
  loop (as the closed loop does) and from a Python loop (one ``advance_nb`` call per period);
- a batch of N vehicles (default 64, per-vehicle μ and v0) over the same 15 s on one core.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import numba
import numpy as np

from tv_bringup.commands.bench import report
from tv_sim.integrate import advance_batch_nb, advance_nb
from tv_sim.manoeuvres import make_manoeuvre
from tv_sim.params import SimConfig, load_params
from tv_sim.simulate import run_inputs_nb
from tv_sim.vehicle import N_STATE, initial_state, initial_state_batch


@numba.njit(cache=True, error_model="numpy")
def _batch_loop(
    x: np.ndarray,
    delta: np.ndarray,
    tff: np.ndarray,
    mu: np.ndarray,
    p: np.ndarray,
    dt: float,
    sub: int,
) -> None:
    n_vehicles = x.shape[0]
    d_k = np.empty(n_vehicles)
    t_k = np.empty((n_vehicles, 4))
    for k in range(delta.shape[0]):
        for i in range(n_vehicles):
            d_k[i] = delta[k]
            for j in range(4):
                t_k[i, j] = tff[k, j]
        advance_batch_nb(x, d_k, t_k, mu, p, dt, sub)


def _median_ms(fn: object, repeats: int) -> tuple[float, list[float]]:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()  # type: ignore[operator]
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times), times


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """Options of ``tv bench plant``."""
    ap.add_argument("--json", type=Path, help="also write the JSON result to this file")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--duration", type=float, default=15.0, help="simulated seconds")


def main(args: argparse.Namespace) -> int:

    cfg = SimConfig()
    p = load_params("paper").as_array()
    n_ctrl = int(round(args.duration / cfg.dt_control))
    n_rk4 = n_ctrl * cfg.substeps
    t = np.arange(n_ctrl) * cfg.dt_control
    delta, tff = make_manoeuvre("paper").sample(t)
    mu, v0 = 0.4, 100 / 3.6
    states = np.empty((n_ctrl + 1, N_STATE))

    def single_numba() -> None:
        run_inputs_nb(initial_state(v0), delta, tff, mu, p, cfg.dt_physics, cfg.substeps, states)

    def single_python() -> None:
        x = initial_state(v0)
        for k in range(n_ctrl):
            advance_nb(x, delta[k], tff[k], mu, p, cfg.dt_physics, cfg.substeps)

    rng = np.random.default_rng(0)
    mus = rng.uniform(0.4, 0.6, args.batch)
    v0s = rng.uniform(80, 130, args.batch) / 3.6

    def batch() -> None:
        x = initial_state_batch(v0s)
        _batch_loop(x, delta, tff, mus, p, cfg.dt_physics, cfg.substeps)

    t_warm = time.perf_counter()
    single_numba()
    single_python()
    batch()
    warmup_s = time.perf_counter() - t_warm

    med_nb, all_nb = _median_ms(single_numba, args.repeats)
    med_py, _ = _median_ms(single_python, args.repeats)
    med_b, all_b = _median_ms(batch, max(3, args.repeats))
    sim_s = n_ctrl * cfg.dt_control
    result = {
        "benchmark": "tv_sim plant",
        "manoeuvre": "paper",
        "sim_seconds": sim_s,
        "dt_physics": cfg.dt_physics,
        "dt_control": cfg.dt_control,
        "rk4_steps": n_rk4,
        "warmup_s_incl_compile_or_cache": round(warmup_s, 3),
        "single": {
            "driver": "numba loop over control periods (run_inputs_nb)",
            "median_wall_ms": round(med_nb, 3),
            "min_wall_ms": round(min(all_nb), 3),
            "x_real_time": round(sim_s * 1e3 / med_nb, 1),
            "x_real_time_best": round(sim_s * 1e3 / min(all_nb), 1),
            "ns_per_rk4_step": round(med_nb * 1e6 / n_rk4, 1),
            "target_ms": 15.0,
            "meets_target": med_nb <= 15.0,
        },
        "single_python_loop": {
            "driver": "Python loop, one advance_nb call per control period",
            "median_wall_ms": round(med_py, 3),
            "x_real_time": round(sim_s * 1e3 / med_py, 1),
        },
        "batch": {
            "n_vehicles": args.batch,
            "threads": 1,
            "median_wall_ms": round(med_b, 3),
            "min_wall_ms": round(min(all_b), 3),
            "aggregate_x_real_time_per_core_best": round(args.batch * sim_s * 1e3 / min(all_b), 1),
            "aggregate_x_real_time_per_core": round(args.batch * sim_s * 1e3 / med_b, 1),
            "ns_per_vehicle_rk4_step": round(med_b * 1e6 / (n_rk4 * args.batch), 1),
            "target_x_real_time": 2000.0,
            "meets_target": args.batch * sim_s * 1e3 / med_b >= 2000.0,
        },
        "machine": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "numba": numba.__version__,
            "cpu_count": os.cpu_count(),
            "load_avg_1min": round(os.getloadavg()[0], 2),
        },
    }
    report(result, args.json)
    return 0


if __name__ == "__main__":
    _parser = argparse.ArgumentParser(prog="tv bench plant", description=__doc__)
    add_arguments(_parser)
    raise SystemExit(main(_parser.parse_args()))
