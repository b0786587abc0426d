"""`tv run`: one scenario in-process (plant + manoeuvre + controller), metrics, traces and a plot.

Example::

    tv run --scenario paper --mu 0.4 --v0 100 --weights 100,100,100,100 \
        --traces out.csv --plot out.png --json metrics.json

Speeds are km/h and angles degrees only at this edge (flags and printed table); traces are SI.
Also runnable as ``python -m tv_bringup.commands.run``.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from tv_bringup.arguments import add_controller_params, controller_params, nonempty, output_file
from tv_bringup.errors import CliError
from tv_bringup.node_params import parameter_type
from tv_common.units import mps_to_kmh


def _weights(text: str) -> list[float]:
    try:
        vals = [float(v) for v in text.replace(" ", "").split(",") if v != ""]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--weights: not numbers: {text!r}") from None
    if len(vals) == 1:
        vals = vals * 4
    if len(vals) != 4:
        raise argparse.ArgumentTypeError(
            f"--weights needs 4 comma-separated values (FL,FR,RL,RR) or one, got {text!r}"
        )
    return vals


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the `tv run` options to ``parser``."""
    parser.add_argument("--scenario", type=nonempty, default="paper",
                        help="scenario preset (paper, ood) or manoeuvre name (default: paper)")
    parser.add_argument("--mu", type=parameter_type("tv_sim", "mu", exclusive_low=True),
                        default=None, help="road friction (default: the scenario's)")
    parser.add_argument("--v0", type=parameter_type("tv_sim", "v0_kmh", exclusive_low=True),
                        default=None, help="initial speed, km/h (default: the scenario's)")
    parser.add_argument("--weights", type=_weights, default=None, metavar="FL,FR,RL,RR",
                        help="constant W_df diagonal in [40, 1000] (default: manual 100 each)")
    parser.add_argument("--no-tv", action="store_true",
                        help="run without torque vectoring (T_cmd = T_ff)")
    parser.add_argument("--duration", type=parameter_type("tv_sim", "duration", exclusive_low=True),
                        default=None, metavar="S",
                        help="run length, s (default: the scenario's, 15 s)")
    parser.add_argument("--vehicle-params", type=nonempty, default="paper",
                        help="vehicle parameter set name or YAML path (default: paper)")
    parser.add_argument("--manoeuvre-arg", action="append", default=[], metavar="KEY=VALUE",
                        help="a parameter of the manoeuvre (repeatable), e.g. --scenario "
                        "sine_with_dwell --manoeuvre-arg amplitude_deg=180")
    add_controller_params(parser, "of the run")
    parser.add_argument("--traces", type=output_file, default=None, metavar="PATH",
                        help="write per-control-step traces (.csv, or .parquet with pyarrow)")
    parser.add_argument("--plot", type=output_file, default=None, metavar="PATH",
                        help="write a plot (png/pdf/svg)")
    parser.add_argument("--json", type=output_file, default=None, metavar="PATH",
                        help="write the metrics as JSON")
    return parser


def write_traces(trace: Any, path: Path) -> None:
    """Write a trace as CSV or Parquet (SI units, one row per control step)."""
    cols = trace.columns()
    suffix = path.suffix.lower()
    if suffix == ".parquet":
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise RuntimeError(
                "writing .parquet traces needs pyarrow (pip install pyarrow); "
                "use a .csv path instead"
            ) from None
        pq.write_table(pa.table({k: np.asarray(v) for k, v in cols.items()}), str(path))
    elif suffix == ".csv":
        data = np.column_stack(list(cols.values())) if len(trace) else np.empty((0, len(cols)))
        np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")
    else:
        raise RuntimeError(f"--traces: unsupported file type {path.suffix!r} (use .csv/.parquet)")


def plot_trace(trace: Any, path: Path, title: str = "") -> None:
    """Forces desired vs actual, e_x, torques, W_df and β over time (matplotlib, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tv_rl_tuner.evaluation.plots import save_figure

    t = trace.t
    fig, ax = plt.subplots(7, 1, figsize=(9, 15), sharex=True)
    labels = [("F_x", "N"), ("F_y", "N"), ("G_z", "N m")]
    for i, (name, unit) in enumerate(labels):
        ax[i].plot(t, trace.desired[:, i], "k--", lw=1, label=f"{name}* desired")
        ax[i].plot(t, trace.actual[:, i], lw=1, label=f"{name} actual")
        ax[i].set_ylabel(unit)
        ax[i].legend(loc="upper right", fontsize=8)
    ax[3].plot(t, trace.error[:, 0], lw=1)
    ax[3].set_ylabel("e_x, N")
    wheels = ("FL", "FR", "RL", "RR")
    for i, w in enumerate(wheels):
        ax[4].plot(t, trace.torque[:, i], lw=1, label=f"T_cmd {w}")
    ax[4].plot(t, trace.tff[:, 0], "k:", lw=1, label="T_ff")
    ax[4].set_ylabel("torque, N m")
    ax[4].legend(loc="upper right", fontsize=8, ncol=5)
    for i, w in enumerate(wheels):
        ax[5].plot(t, trace.w_df[:, i], lw=1, label=w)
    ax[5].set_ylabel("W_df")
    ax[5].legend(loc="upper right", fontsize=8, ncol=4)
    ax[6].plot(t, np.degrees(trace.beta), lw=1)
    ax[6].axhline(8.0, color="r", lw=0.5)
    ax[6].axhline(-8.0, color="r", lw=0.5)
    ax[6].set_ylabel("β, deg")
    ax[6].set_xlabel("t, s")
    for a in ax:
        a.grid(alpha=0.3)
    fig.suptitle(title)
    save_figure(fig, path, dpi=100)


def format_metrics(m: Any) -> str:
    """Human-readable metrics table."""
    rows = [
        ("max |e_x|", f"{m.max_abs_ex:.1f} N"),
        ("RMS e_x", f"{m.rms_ex:.1f} N"),
        ("RMS e_y", f"{m.rms_ey:.1f} N"),
        ("RMS e_Mz", f"{m.rms_emz:.1f} N m"),
        ("max |e_y|", f"{m.max_abs_ey:.1f} N"),
        ("RMS r_d - r", f"{math.degrees(m.rms_yaw_rate_error):.3f} deg/s"),
        ("max |beta|", f"{m.max_abs_beta_deg:.2f} deg"),
        ("terminated", "yes" if m.terminated else "no"),
        ("t_end", f"{m.t_end:.2f} s"),
        ("mean P", f"{m.mean_P:.1f}"),
    ]
    return "\n".join(f"  {k:<12} {v}" for k, v in rows)


def run_scenario(args: argparse.Namespace) -> Any:
    """The `Scenario` of ``--scenario``/``--manoeuvre-arg``/``--mu``/``--v0``/``--duration``,
    built as the sim node builds it from the same options of ``tv launch``
    (`tv_sim.manoeuvres.scenario_parameters`, `scenario_from_parameters`); ValueError for an
    unknown name, key or value."""
    from tv_sim.manoeuvres import scenario_from_parameters, scenario_parameters

    params = scenario_parameters(args.scenario, args.manoeuvre_arg)
    params.update(mu=args.mu or 0.0, v0_kmh=args.v0 or 0.0, duration=args.duration or 0.0)
    return scenario_from_parameters(params)


def main(args: argparse.Namespace) -> int:
    """Run one scenario; returns a process exit code (0 ok, 2 bad input / output error)."""
    from tv_controller.closed_loop import ClosedLoop
    from tv_controller.params import validate_w_df

    if args.traces is not None:
        suffix = args.traces.suffix.lower()
        if suffix not in (".csv", ".parquet"):
            raise CliError(f"--traces must end in .csv or .parquet, got {args.traces}")
        if suffix == ".parquet" and importlib.util.find_spec("pyarrow") is None:
            raise CliError("writing .parquet traces needs pyarrow (pip install pyarrow); "
                           "use a .csv path instead")
    if args.plot is not None and args.plot.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise CliError(f"--plot must end in .png, .pdf or .svg, got {args.plot}")
    try:
        from tv_sim.params import load_params

        vp = load_params(args.vehicle_params)
        cp = controller_params(args.controller_params)
        w = cp.w_df_manual if args.weights is None else args.weights
        w_arr, n_clip = validate_w_df(w, cp.w_df_min, cp.w_df_max)
        if n_clip:
            print(f"warning: {n_clip} W_df value(s) clipped to [{cp.w_df_min:g}, "
                  f"{cp.w_df_max:g}]: {w_arr.tolist()}", file=sys.stderr)
        cl = ClosedLoop(vp, cp, tv_enabled=not args.no_tv)
        trace, m = cl.run(None, None, run_scenario(args), w_df=w_arr)
    except (ValueError, FileNotFoundError) as exc:
        raise CliError(str(exc)) from exc
    sc = cl.scenario
    v0_kmh = mps_to_kmh(trace.v0)
    tv = "off" if args.no_tv else "on"
    head = (f"scenario {sc.name}  mu {trace.mu:g}  v0 {v0_kmh:.1f} km/h  "
            f"duration {cl.duration:g} s  TV {tv}  W_df {w_arr.tolist()}")
    print(head)
    print(format_metrics(m))
    try:
        if args.json is not None:
            doc = {"scenario": sc.name, "mu": trace.mu, "v0_kmh": v0_kmh,
                   "duration": cl.duration, "tv_enabled": not args.no_tv,
                   "w_df": w_arr.tolist(), "metrics": m.to_dict()}
            args.json.write_text(json.dumps(doc, indent=2) + "\n")
        if args.traces is not None:
            write_traces(trace, args.traces)
        if args.plot is not None:
            plot_trace(trace, args.plot, head)
    except (RuntimeError, OSError) as exc:
        raise CliError(str(exc)) from exc
    return 0


def cli(argv: list[str] | None = None) -> int:
    """Stand-alone entry point: ``tv run`` (one-line errors, exit 2 on bad input)."""
    from tv_bringup.cli import main as tv_main

    return tv_main(["run", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(cli())
