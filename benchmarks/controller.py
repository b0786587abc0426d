#!/usr/bin/env python3
"""Benchmark of the tv_controller core (issue 4 targets): prints JSON.

- one 15 s closed-loop run (15,000 RK4 physics steps, 1,500 allocations), `paper`, μ 0.4,
  100 km/h, W_df = 100: median wall time after warm-up (target ≤ 30 ms), as one kernel call
  (constant W_df) and as 30 agent periods (the Gymnasium env's path); plus the plant alone
  (open loop, same inputs) for reference;
- one allocation: `allocate_nb` and `controller_step_nb` called from Python, and
  `TorqueVectoringController.step` (the ROS node's call), median µs (target ≤ 20 µs);
- a batch of 64 vehicles (serial and threaded kernels): wall time and simulated s per wall s.

Run: ``tv bench controller`` (or ``python benchmarks/controller.py`` after sourcing env.sh).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from tv_bringup.commands.bench import report
from tv_controller.allocation import allocate_nb
from tv_controller.closed_loop import BatchClosedLoop, ClosedLoop
from tv_controller.controller import TorqueVectoringController, controller_step_nb
from tv_controller.params import initial_estimate


def _median_time(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def _per_call_us(fn, n: int, repeats: int = 5) -> float:
    def block():
        for _ in range(n):
            fn()

    return _median_time(block, repeats) / n * 1e6


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """Options of ``tv bench controller``."""
    ap.add_argument("--repeats", type=int, default=7, help="timed repeats (median), default 7")
    ap.add_argument("--batch", type=int, default=64, help="batch size, default 64")
    ap.add_argument("--calls", type=int, default=20000, help="calls per allocation timing block")
    ap.add_argument("--json", type=Path, default=None, help="also write the JSON here")


def main(args: argparse.Namespace) -> int:

    mu, v0, w = 0.4, 100.0 / 3.6, np.full(4, 100.0)
    t_warm = time.perf_counter()
    cl = ClosedLoop()
    cl.run(mu, v0, "paper", w_df=w)
    compile_s = time.perf_counter() - t_warm

    run_s = _median_time(lambda: cl.run(mu, v0, "paper", w_df=w), args.repeats)

    def periods():
        cl.reset(mu, v0, "paper")
        while not cl.done:
            cl.run_agent_period(w)

    periods()
    periods_s = _median_time(periods, args.repeats)

    # plant alone with the same driver inputs (open loop)
    from tv_sim.simulate import run_inputs_nb
    from tv_sim.vehicle import initial_state

    cl.reset(mu, v0, "paper")
    d, tff = cl.delta_seq[:-1].copy(), cl.tff_seq[:-1].copy()
    states = np.empty((d.size + 1, 10))

    def plant():
        run_inputs_nb(initial_state(v0), d, tff, mu, cl.p, cl.dt_physics, cl.n_sub, states)

    plant()
    plant_s = _median_time(plant, args.repeats)

    # allocation / controller step from Python
    c = cl.c
    rng = np.random.default_rng(0)
    E = rng.normal(0.0, 1000.0, 3)
    dF = np.empty(4)
    allocate_nb(E, 0.01, w, c, dF)
    alloc_us = _per_call_us(lambda: allocate_nb(E, 0.01, w, c, dF), args.calls)
    u = np.zeros(4)
    est = initial_estimate(c)
    tq, des, act, err = np.empty(4), np.empty(3), np.empty(3), np.empty(3)
    fx, fy, ta, tffv = (rng.normal(0, 500, 4) for _ in range(4))

    def kstep():
        u[:] = 0.0
        controller_step_nb(0.01, tffv, 27.0, 0.0, 0.05, fx, fy, ta, w, u, est, c, True, tq, des,
                           act, err)

    kstep()
    kstep_us = _per_call_us(kstep, args.calls)
    ctl = TorqueVectoringController(cl.vehicle_params)
    ctl.step(0.01, tffv, 27.0, 0.0, 0.05, fx, fy, ta, w)
    cstep_us = _per_call_us(lambda: ctl.step(0.01, tffv, 27.0, 0.0, 0.05, fx, fy, ta, w),
                            max(1, args.calls // 4))

    # batch
    n = args.batch
    mus = np.linspace(0.4, 0.6, n)
    v0s = np.linspace(80.0, 130.0, n) / 3.6
    batch = {}
    for name, par in (("serial", False), ("threaded", True)):
        bl = BatchClosedLoop(parallel=par)
        bl.run(mus, v0s, "paper", w_df=w)
        s = _median_time(lambda bl=bl: bl.run(mus, v0s, "paper", w_df=w), max(1, args.repeats // 2))
        batch[name] = {
            "wall_s": s,
            "per_vehicle_ms": s / n * 1e3,
            "sim_s_per_wall_s": n * cl.duration / s,
        }

    result = {
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "platform": platform.platform()},
        "warmup_incl_compile_s": compile_s,
        "closed_loop_15s": {
            "one_call_ms": run_s * 1e3,
            "agent_periods_ms": periods_s * 1e3,
            "plant_only_ms": plant_s * 1e3,
            "real_time_factor": cl.duration / run_s,
            "target_ms": 30.0,
            "ok": run_s * 1e3 <= 30.0,
        },
        "allocation_us": {
            "allocate_nb_from_python": alloc_us,
            "controller_step_nb_from_python": kstep_us,
            "TorqueVectoringController.step": cstep_us,
            "target_us": 20.0,
            "ok": alloc_us <= 20.0,
        },
        f"batch_{n}": batch,
    }
    report(result, args.json)
    return 0


if __name__ == "__main__":
    _parser = argparse.ArgumentParser(prog="tv bench controller", description=__doc__)
    add_arguments(_parser)
    sys.exit(main(_parser.parse_args()))
