"""``tv launch``'s comparison: the graph's run next to the same scenario run in-process with the
manual weights and without torque vectoring, and a picture of the run.

The baselines use what the nodes were started with (`tv_bringup.supervisor.Child.parameters`):
the sim's scenario, μ, v0, duration, manoeuvre and timing (`tv_sim.manoeuvres.
scenario_from_parameters`, the function the sim node builds its scenario with), the sim's
vehicle as the plant and the controller's vehicle and preset as the controller. Each is one
in-process closed loop (a few milliseconds); with ``--weights manual`` in lockstep the graph's run
equals the first one bit for bit, so its ratios are exactly 1.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

BASELINES = ("manual", "no_tv")
LABELS = {"run": "this run", "manual": "manual W_df", "no_tv": "no TV"}
RATIO_LABELS = {"manual": "run/manual", "no_tv": "run/no TV"}
# metric key, label, unit, factor applied to the SI value for display
ROWS = (
    ("max_abs_ex", "max |e_x|", "N", 1.0),
    ("rms_ex", "RMS e_x", "N", 1.0),
    ("rms_ey", "RMS e_y", "N", 1.0),
    ("rms_emz", "RMS e_Mz", "N m", 1.0),
    ("max_abs_ey", "max |e_y|", "N", 1.0),
    ("rms_yaw_rate_error", "RMS r_d-r", "deg/s", math.degrees(1.0)),
    ("max_abs_beta_deg", "max |β|", "deg", 1.0),
)


def _parameters(children: list[Any], name: str) -> dict[str, Any]:
    return next((dict(c.parameters) for c in children if c.name == name), {})


def prepare(children: list[Any]) -> dict[str, Any]:
    """Everything the baselines need, built from the children's parameters (raises ValueError /
    FileNotFoundError for a bad scenario, vehicle or preset: call it before anything starts)."""
    from tv_controller.params import load_controller_params
    from tv_sim.manoeuvres import scenario_from_parameters
    from tv_sim.params import SimConfig, load_params

    sim, ctrl = _parameters(children, "sim"), _parameters(children, "controller")
    timing = SimConfig(dt_physics=float(sim.get("dt_physics", 1e-3)),
                       dt_control=float(sim.get("dt_control", 1e-2)),
                       dt_agent=float(ctrl.get("agent_period", 0.5)))
    return {
        "scenario": scenario_from_parameters(sim),
        "plant": load_params(str(sim.get("vehicle", "paper"))),
        "vehicle": load_params(str(ctrl.get("vehicle", "paper"))),
        "controller": load_controller_params(str(ctrl.get("preset", "paper"))),
        "timing": timing,
        "names": {"vehicle": str(sim.get("vehicle", "paper")),
                  "preset": str(ctrl.get("preset", "paper"))},
    }


def run_baselines(setup: dict[str, Any]) -> dict[str, tuple[Any, dict[str, Any], float]]:
    """``{name: (trace, metrics dict, wall s)}`` for ``manual`` (TV with the preset's manual
    W_df) and ``no_tv`` (T_cmd = T_ff), in-process."""
    from tv_controller.closed_loop import ClosedLoop

    out = {}
    for name in BASELINES:
        loop = ClosedLoop(setup["plant"], setup["controller"], setup["timing"],
                          tv_enabled=name != "no_tv", controller_vehicle_params=setup["vehicle"])
        loop.run(scenario=setup["scenario"], duration=setup["timing"].dt_control)  # kernels
        t0 = time.perf_counter()
        trace, metrics = loop.run(scenario=setup["scenario"])
        out[name] = (trace, metrics.to_dict(), time.perf_counter() - t0)
    return out


def _ratio(a: object, b: object) -> float | None:
    if isinstance(a, bool) or isinstance(b, bool) or not isinstance(a, int | float) \
            or not isinstance(b, int | float) or not math.isfinite(a) or not math.isfinite(b) \
            or b == 0:
        return None
    return float(a) / float(b)


def comparison(run: dict[str, Any], baselines: dict[str, tuple[Any, dict[str, Any], float]],
               setup: dict[str, Any]) -> dict[str, Any]:
    """The ``comparison`` entry of summary.json: each baseline's metrics, the run's ratio to
    each (None where undefined), and what the baselines ran with."""
    doc: dict[str, Any] = {"vehicle": setup["names"]["vehicle"],
                           "preset": setup["names"]["preset"]}
    for name, (_trace, metrics, wall) in baselines.items():
        doc[name] = {**metrics, "wall_s": round(wall, 6)}
        doc[f"ratio_to_{name}"] = {key: _ratio(run.get(key), metrics.get(key))
                                   for key, *_ in ROWS}
    return doc


def format_comparison(run: dict[str, Any], doc: dict[str, Any]) -> str:
    """The table ``tv launch`` prints: run, baselines, ratios (ratio < 1: the run is better)."""
    names = [n for n in BASELINES if n in doc]
    walls = ", ".join(f"{doc[n]['wall_s'] * 1e3:.0f} ms" for n in names)
    head = (f"  {'':<18}{LABELS['run']:>10}" + "".join(f"{LABELS[n]:>13}" for n in names)
            + "".join(f"{RATIO_LABELS[n]:>12}" for n in names))
    lines = [f"\ncomparison: the same scenario in-process, vehicle {doc['vehicle']}, controller "
             f"preset {doc['preset']} ({walls}); ratio < 1: this run is better", head]
    for key, label, unit, factor in ROWS:
        def cell(value: object, width: int, form: str = ".5g", factor: float = factor) -> str:
            ok = isinstance(value, int | float) and math.isfinite(value)
            return f"{value * factor:>{width}{form}}" if ok else f"{'-':>{width}}"

        row = f"  {label:<11}{unit:<7}{cell(run.get(key), 10)}"
        row += "".join(cell(doc[n].get(key), 13) for n in names)
        row += "".join(cell(doc[f"ratio_to_{n}"][key], 12, ".3f", 1.0) for n in names)
        lines.append(row)
    yes = {True: "yes", False: "no"}
    lines.append(f"  {'spun out':<18}{yes.get(run.get('terminated'), '-'):>10}"
                 + "".join(f"{yes.get(doc[n].get('terminated'), '-'):>13}" for n in names))
    return "\n".join(lines)


def plot_run(data: dict[str, np.ndarray], c: np.ndarray,
             baselines: dict[str, tuple[Any, dict[str, Any], float]], path: Path,
             title: str) -> Path:
    """PNG of the graph's run: e_x, β, yaw rate r against its reference r_d = r + Gz*·τ_r/I_z,
    the wheel torques and W_df over time; e_x and β of the in-process baselines in grey."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tv_controller.params import C_IZ, C_TAUR
    from tv_rl_tuner.evaluation.plots import save_figure

    t_state, steps = data["t"], data["state_step"]
    at = np.searchsorted(steps, data["step"])  # the state of each control step
    t = t_state[at]
    r = data["state"][at, 3]
    r_d = r + data["desired"][:, 2] * c[C_TAUR] / c[C_IZ]
    fig, ax = plt.subplots(5, 1, figsize=(9, 11), sharex=True)
    styles = {"manual": ("0.55", "--"), "no_tv": ("0.75", ":")}
    for name, (trace, _m, _w) in baselines.items():
        color, ls = styles[name]
        ax[0].plot(trace.t, trace.error[:, 0], color=color, ls=ls, lw=1, label=LABELS[name])
        ax[1].plot(trace.t, np.degrees(trace.beta), color=color, ls=ls, lw=1,
                   label=LABELS[name])
    ax[0].plot(t, data["error"][:, 0], "C0", lw=1.2, label=LABELS["run"])
    ax[0].set_ylabel("e_x, N")
    ax[1].plot(t_state, np.degrees(data["beta"]), "C0", lw=1.2, label=LABELS["run"])
    for limit in (8.0, -8.0):
        ax[1].axhline(limit, color="r", lw=0.5)
    ax[1].set_ylabel("β, deg")
    ax[2].plot(t, np.degrees(r_d), "k--", lw=1, label="r_d (reference)")
    ax[2].plot(t, np.degrees(r), "C0", lw=1.2, label="r")
    ax[2].set_ylabel("yaw rate, deg/s")
    for i, wheel in enumerate(("FL", "FR", "RL", "RR")):
        ax[3].plot(t_state, data["wheel_torque"][:, i], lw=1, label=f"T {wheel}")
        ax[4].plot(t, data["w_df"][:, i], lw=1, label=wheel)
    ax[3].set_ylabel("wheel torque, N m")
    ax[4].set_ylabel("W_df")
    ax[4].set_xlabel("t, s")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(loc="upper right", fontsize=8, ncol=4)
    fig.suptitle(title)
    return save_figure(fig, path, dpi=90)
