#!/usr/bin/env python3
"""The guard's hold on one held-out case, as a figure: |e_x| over time of the manual weights and
of the preset's shipped policy as deployed (both halves of the domain guard, and the sideslip
shield where the preset has it) with each ``--holds`` value, and below the W_df each applied.
The default case is the one the hold was made for: step steer to half the ISO 7401 angle at
μ 0.9, 100 km/h (docs/results.md, "The hold"). It chooses nothing.

Usage: ``python scripts/guard_hold_figure.py [--controller-params envelope] [--holds 0,1]
[--kind step_steer --mu 0.9 --v0 100 --amplitude 16] [--until 4] --out FIG.png``
(docs/figures/study/guard_hold_step_steer.png)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tv_controller.closed_loop import ClosedLoop  # noqa: E402
from tv_controller.params import load_controller_params  # noqa: E402
from tv_controller.sideslip_shield import shield_by_default  # noqa: E402
from tv_rl_tuner.domain_guard import GuardBoxes, guard_as_deployed, guard_path  # noqa: E402
from tv_rl_tuner.evaluation.handling import Case, run_case  # noqa: E402
from tv_rl_tuner.evaluation.plots import save_figure  # noqa: E402
from tv_rl_tuner.shipped import shipped_policy  # noqa: E402
from tv_rl_tuner.tuners import DeployedPolicyTuner  # noqa: E402
from tv_sim.params import load_params  # noqa: E402


def case_runs(preset: str, case: Case, holds: list[int]) -> dict[str, dict]:
    """Per run ("manual", "hold H"): time t (s), |e_x| (N), the applied W_df (K, 4), the steps
    on the guard's manual weights (bool, K) and max |e_x| (N)."""
    path = shipped_policy(preset)
    policy = DeployedPolicyTuner.from_checkpoint(path)
    cp, vp = load_controller_params(preset), load_params("paper")
    boxes = GuardBoxes.load(guard_path(path))
    shield = shield_by_default(preset)
    runs = {}
    for name, hold in [("manual", None)] + [(f"hold {h}", h) for h in holds]:
        loop = ClosedLoop(vp, cp)
        loop.set_sideslip_shield(shield)
        tuner = None if hold is None else guard_as_deployed(loop, policy, boxes.with_hold(hold))
        res = run_case(case, "manual" if tuner is None else "DDPG", loop, vp, tuner)
        w = np.asarray(res.trace.w_df)
        runs[name] = {"t": np.asarray(res.trace.t), "abs_ex": np.abs(res.trace.error[:, 0]),
                      "w_df": w, "manual_steps": np.all(w == cp.w_df_manual_array, axis=1),
                      "max_abs_ex": float(res.metrics["max_abs_ex"])}
    return runs


def draw(runs: dict[str, dict], out: Path, title: str, until: float) -> None:
    """|e_x| of every run (top) and the applied W_df of the held runs (one panel each)."""
    held = [name for name in runs if name != "manual"]
    fig, axes = plt.subplots(1 + len(held), 1, figsize=(8.0, 2.6 + 1.9 * len(held)),
                             sharex=True, gridspec_kw={"height_ratios": [2.0] + [1.0] * len(held)})
    top = axes[0]
    for i, (name, r) in enumerate(runs.items()):
        keep = r["t"] <= until
        style = {"color": "0.35", "lw": 2.2} if name == "manual" else {"color": f"C{i}",
                                                                      "lw": 1.3}
        top.plot(r["t"][keep], r["abs_ex"][keep], label=f"{name}: max {r['max_abs_ex']:.1f} N",
                 **style)
    top.set_ylabel("|e_x| (N)")
    top.legend(loc="upper right", fontsize=8)
    top.grid(alpha=0.3)
    for ax, name in zip(axes[1:], held, strict=True):
        r = runs[name]
        keep = r["t"] <= until
        for j, wheel in enumerate(("FL", "FR", "RL", "RR")):
            ax.plot(r["t"][keep], r["w_df"][keep, j], lw=1.1, label=wheel)
        ax.fill_between(r["t"][keep], 0, 1, where=r["manual_steps"][keep], color="0.85",
                        transform=ax.get_xaxis_transform(), label="manual W_df")
        ax.set_ylabel(f"W_df, {name}")
        ax.legend(loc="upper right", fontsize=7, ncol=5)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(title, fontsize=10)
    save_figure(fig, out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--controller-params", default="envelope")
    ap.add_argument("--holds", default="0,1", help="holds to draw (agent periods)")
    ap.add_argument("--kind", default="step_steer", choices=("step_steer", "sine_with_dwell"))
    ap.add_argument("--mu", type=float, default=0.9)
    ap.add_argument("--v0", type=float, default=100.0, help="km/h")
    ap.add_argument("--amplitude", type=float, default=16.0, help="steering wheel, deg")
    ap.add_argument("--until", type=float, default=4.0, help="draw up to this time (s)")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    try:
        holds = [int(h) for h in args.holds.split(",")]
    except ValueError:
        ap.error(f"--holds: integers separated by commas, got {args.holds!r}")
    case = Case(args.kind, args.mu, args.v0, args.amplitude)
    runs = case_runs(args.controller_params, case, holds)
    for name, r in runs.items():
        print(f"{name}: max |e_x| {r['max_abs_ex']:.2f} N, {int(r['manual_steps'].sum())} "
              f"steps on manual weights")
    title = (f"{args.controller_params} policy as deployed, {args.kind} μ {args.mu:g}, "
             f"{args.v0:g} km/h, {args.amplitude:g}° at the wheel: the guard's hold")
    draw(runs, args.out, title, args.until)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
