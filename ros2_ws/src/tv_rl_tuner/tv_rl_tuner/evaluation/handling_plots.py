"""Figures of the handling suite (matplotlib, Agg): yaw rate and sideslip over time of no TV, the
``paper`` and the ``envelope`` controllers (and a tuner), and the envelope's terms one by one."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tv_controller.closed_loop import ClosedLoop  # noqa: E402
from tv_controller.params import ControllerParams, load_controller_params  # noqa: E402
from tv_controller.trace import Trace  # noqa: E402
from tv_rl_tuner.evaluation.handling import (  # noqa: E402
    Case,
    HandlingSuite,
    run_case,
)
from tv_rl_tuner.evaluation.plots import save_figure  # noqa: E402
from tv_sim.params import VehicleParams, load_params  # noqa: E402

BETA_SPIN_DEG = 8.0


def plot_yaw_and_beta(traces: Mapping[str, Trace], title: str, png: str | os.PathLike[str],
                      iz_over_taur: float | None = None) -> Path:
    """Two panels: yaw rate (deg/s; with the reference r_d of the first TV trace dashed when
    ``iz_over_taur`` = I_z/τ_r is given) and sideslip β (deg, ±8° spin limit) over time."""
    fig, (ax_r, ax_b) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for name, tr in traces.items():
        (line,) = ax_r.plot(tr.t, np.degrees(tr.state[:, 3]), label=name)
        ax_b.plot(tr.t, np.degrees(tr.beta), color=line.get_color(), label=name)
        if iz_over_taur and name != "no_tv":
            r_d = tr.state[:, 3] + tr.desired[:, 2] / iz_over_taur
            ax_r.plot(tr.t, np.degrees(r_d), "--", color=line.get_color(), lw=0.8,
                      label=f"{name} reference r_d")
        if tr.terminated:
            ax_b.plot(tr.t[-1], math.degrees(tr.beta[-1]), "x", color=line.get_color(), ms=9)
    for s in (-1, 1):
        ax_b.axhline(s * BETA_SPIN_DEG, color="k", lw=0.6, ls=":")
    ax_r.set_ylabel("yaw rate r (deg/s)")
    ax_b.set_ylabel("sideslip β (deg)")
    ax_b.set_xlabel("t (s)")
    ax_r.set_title(title + "  (× = spin, |β| > 8°)")
    ax_r.legend(fontsize=7, ncol=2)
    ax_r.grid(alpha=0.3)
    ax_b.grid(alpha=0.3)
    return save_figure(fig, png)


def figure_cases(suite: HandlingSuite) -> list[Case]:
    """The cases drawn: the sine with dwell at ~4A on μ 0.6 and 0.4, the step steer on μ 0.4,
    the paper manoeuvre at μ 0.4 / 100 km/h and the out-of-distribution case."""
    out: list[Case] = []
    for mu in (0.6, 0.4):
        swd = [c for c in suite.cases if c.kind == "sine_with_dwell" and c.mu == mu]
        if swd:
            out.append(min(swd, key=lambda c: abs((c.factor or 0.0) - 4.0)))
    out += [c for c in suite.cases if c.kind == "step_steer" and c.mu == 0.4]
    out += [c for c in suite.cases if c.kind == "paper" and c.mu == 0.4 and c.v0_kmh == 100.0]
    out += [c for c in suite.cases if c.kind == "ood"]
    return out


def suite_figures(suite: HandlingSuite, out_dir: str | os.PathLike[str],
                  vehicle: VehicleParams | None = None) -> list[Path]:
    """yaw rate / β figures of every variant of the suite for `figure_cases`."""
    vp = vehicle or load_params("paper")
    cp = load_controller_params("envelope")
    out = []
    for case in figure_cases(suite):
        traces = {v: suite.get(case, v).trace for v in suite.variants}
        out.append(plot_yaw_and_beta(traces, _title(case), Path(out_dir) / f"{case.key}.png",
                                     vp.iz / cp.tau_r))
    return out


def _title(case: Case) -> str:
    if case.kind in ("sine_with_dwell", "step_steer"):
        return (f"{case.kind} {case.amplitude_deg:g}° SWA, μ {case.mu:g}, "
                f"{case.v0_kmh:g} km/h")
    return f"{case.kind}, μ {case.mu:g}, {case.v0_kmh:g} km/h"


def envelope_terms(cp: ControllerParams) -> dict[str, ControllerParams]:
    """The envelope with its terms added one at a time: the paper's CIM; the yaw-rate bound with
    μ̂ held at μ_nom (no estimator: |r_d| ≤ k μ_nom g / vx); the bound with μ̂; the full
    envelope with the sideslip guard."""
    return {
        "paper CIM": cp.replace(cim="paper"),
        "bound, μ̂ = μ_nom": cp.replace(mu_excitation=1e9, beta_guard_start=0.999999,
                                        beta_limit_gain=1e3),
        "bound with μ̂": cp.replace(beta_guard_start=0.999999, beta_limit_gain=1e3),
        "envelope (bound + β guard)": cp,
    }


def plot_envelope_terms(case: Case, out_dir: str | os.PathLike[str],
                        vehicle: VehicleParams | None = None) -> Path:
    """What each term of the envelope does, on one case: no TV and `envelope_terms`."""
    vp = vehicle or load_params("paper")
    cp = load_controller_params("envelope")
    traces = {"no_tv": run_case(case, "no_tv", ClosedLoop(vp, cp, tv_enabled=False), vp).trace}
    for name, params in envelope_terms(cp).items():
        traces[name] = run_case(case, name, ClosedLoop(vp, params), vp).trace
    return plot_yaw_and_beta(traces, "envelope terms: " + _title(case),
                             Path(out_dir) / f"envelope_terms_{case.key}.png", vp.iz / cp.tau_r)
