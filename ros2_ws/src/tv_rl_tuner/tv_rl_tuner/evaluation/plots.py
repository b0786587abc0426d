"""The paper's figures as PNGs (matplotlib, Agg backend; SPEC §7).

* `plot_reward_curve` — episode return (paper units) vs episode, with a moving average;
* `plot_wdf` — W_df diagonal over time (the DDPG tuner's choice);
* `plot_torques` — commanded wheel torques;
* `plot_forces` — desired vs actual C.G. forces (F_x, F_y, G_z);
* `plot_compare` — e_x or P of several tuners over time;
* `make_figures` — all of them for the evaluation's two cases (μ 0.4 / 100 km/h and OOD).
"""

from __future__ import annotations

import csv
import os
from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tv_controller.trace import WHEELS, Trace  # noqa: E402

_RETURN_COLUMNS = ("return", "episode_return", "reward", "ep_return", "total_reward")
_DPI = 110


def save_figure(fig: plt.Figure, png: str | os.PathLike[str], dpi: float = _DPI) -> Path:
    """Lay ``fig`` out, write it to ``png`` (its folder made) and close it. Atomic: written to a
    temporary file beside it and renamed, so a reader never sees half a figure and a failed or
    interrupted write leaves none. Every figure of the project goes through here."""
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    tmp = png.with_name(png.stem + ".tmp" + png.suffix)
    try:
        fig.tight_layout()
        fig.savefig(tmp, dpi=dpi, format=png.suffix[1:] or plt.rcParams["savefig.format"])
        tmp.replace(png)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return png


def moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average (window shrinks at the start), same length as ``x``."""
    x = np.asarray(x, dtype=np.float64)
    if x.size == 0:
        return x
    c = np.cumsum(np.insert(x, 0, 0.0))
    idx = np.arange(1, x.size + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def read_returns(csv_path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """(episodes, returns) from a CSV with a header; the return column is the first of
    ``return, episode_return, reward, ep_return, total_reward`` present (else the last column),
    the episode column ``episode`` if present (else 1, 2, …)."""
    with open(csv_path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise ValueError(f"{csv_path}: no episodes")
    cols = list(rows[0].keys())
    ret_col = next((c for c in _RETURN_COLUMNS if c in cols), cols[-1])
    returns = np.array([float(r[ret_col]) for r in rows])
    if "episode" in cols:
        episodes = np.array([float(r["episode"]) for r in rows])
    else:
        episodes = np.arange(1, len(rows) + 1, dtype=np.float64)
    return episodes, returns


def plot_reward_curve(csv_path: str | os.PathLike[str], png: str | os.PathLike[str],
                      window: int = 20, title: str = "DDPG training") -> Path:
    """Episode return vs episode with a ``window``-episode moving average."""
    ep, ret = read_returns(csv_path)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(ep, ret, lw=0.8, alpha=0.5, label="episode return")
    ax.plot(ep, moving_average(ret, window), lw=2.0, label=f"moving average ({window})")
    ax.set_xlabel("episode")
    ax.set_ylabel("episode return (paper units)")
    if np.all(ret < 0) and ret.size and (ret.max() / ret.min()) < 1e-2:
        ax.set_yscale("symlog")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return save_figure(fig, png)


def plot_wdf(trace: Trace, png: str | os.PathLike[str], title: str) -> Path:
    """The applied W_df over time (top) against the driver's inputs (bottom: the mean driver
    torque T̄_ff, N m, and the road-wheel angle δ, °): what the tuner does at the torque ramps
    and in the steering."""
    fig, (ax, drv) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True,
                                  gridspec_kw={"height_ratios": [2.2, 1]})
    for i, w in enumerate(WHEELS):
        ax.step(trace.t, trace.w_df[:, i], where="post", label=w)
    ax.set_ylabel("W_df diagonal entry (-)")
    ax.set_ylim(0, 1050)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(ncol=4)
    drv.plot(trace.t, np.mean(trace.tff, axis=1), color="k", label="mean T_ff (N m)")
    drv.set_ylabel("mean T_ff (N m)")
    drv.set_xlabel("t (s)")
    drv.grid(True, alpha=0.3)
    steer = drv.twinx()
    steer.plot(trace.t, np.degrees(trace.delta), color="tab:red", ls="--", label="δ (°)")
    steer.set_ylabel("δ (°)", color="tab:red")
    return save_figure(fig, png)


def plot_torques(trace: Trace, png: str | os.PathLike[str], title: str) -> Path:
    fig, ax = plt.subplots(figsize=(7, 4))
    for i, w in enumerate(WHEELS):
        ax.plot(trace.t, trace.torque[:, i], label=w)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("wheel torque command (N m)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(ncol=4)
    return save_figure(fig, png)


def plot_forces(trace: Trace, png: str | os.PathLike[str], title: str) -> Path:
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    labels = (("F_x", "N"), ("F_y", "N"), ("G_z", "N m"))
    for a, (ax, (name, unit)) in enumerate(zip(axes, labels, strict=True)):
        ax.plot(trace.t, trace.desired[:, a], "--", label=f"desired {name}*")
        ax.plot(trace.t, trace.actual[:, a], label=f"actual {name}")
        ax.set_ylabel(f"{name} ({unit})")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right")
    axes[0].set_title(title)
    axes[-1].set_xlabel("t (s)")
    return save_figure(fig, png)


def plot_compare(traces: Mapping[str, Trace], quantity: str, png: str | os.PathLike[str],
                 title: str) -> Path:
    """``quantity`` ``"e_x"`` (longitudinal force error, N) or ``"P"`` (performance index)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    ys = []
    for name, tr in traces.items():
        y = tr.error[:, 0] if quantity == "e_x" else tr.P
        ys.append(y)
        ax.plot(tr.t, y, label=name + (" (terminated)" if tr.terminated else ""))
    if quantity == "e_x":
        ax.set_ylabel("e_x = F_x* − F_x (N)")
    elif quantity == "P":
        ax.set_ylabel("performance index P (-)")
        y = np.concatenate(ys) if ys else np.zeros(0)
        pos = y[np.isfinite(y) & (y > 0)]
        if pos.size and np.all(y[np.isfinite(y)] >= 0) and pos.max() > 100 * np.median(pos):
            ax.set_yscale("symlog", linthresh=float(np.percentile(pos, 5)))  # spans decades
    else:
        raise ValueError(f"quantity must be 'e_x' or 'P', got {quantity!r}")
    ax.set_xlabel("t (s)")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return save_figure(fig, png)


def make_figures(case_traces: Mapping[str, Mapping[str, Trace]], out_dir: str | os.PathLike[str],
                 case_titles: Mapping[str, str] | None = None,
                 primary: str | None = None) -> list[Path]:
    """All evaluation figures: for each case, W_df, torques and forces of the ``primary``
    tuner (DDPG if present, else the first) and e_x and P of every tuner."""
    out = Path(out_dir)
    paths: list[Path] = []
    for case, traces in case_traces.items():
        label = (case_titles or {}).get(case, case)
        prim = primary if primary in traces else (
            "DDPG" if "DDPG" in traces else next(iter(traces)))
        tr = traces[prim]
        paths.append(plot_wdf(tr, out / f"{case}_wdf.png", f"W_df over time, {prim}, {label}"))
        paths.append(plot_torques(tr, out / f"{case}_torques.png",
                                  f"wheel torques, {prim}, {label}"))
        paths.append(plot_forces(tr, out / f"{case}_forces.png",
                                 f"desired vs actual C.G. forces, {prim}, {label}"))
        paths.append(plot_compare(traces, "e_x", out / f"{case}_ex.png", f"e_x, {label}"))
        paths.append(plot_compare(traces, "P", out / f"{case}_P.png", f"P, {label}"))
    return paths
