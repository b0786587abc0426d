#!/usr/bin/env python3
"""The spread over seeds of seed-study settings, as a figure: per setting, every run's total wins
on the four validation sets (of 80) and its worst max |e_x| ratio to manual, with the median and
quartiles (box) — from `scripts/edge_validation.py --json` files.

Usage: ``python scripts/study_figure.py STUDY.json[:FOLDER_SUBSTRING=LABEL] … --out FIG.png``
(e.g. docs/figures/study/paper_preset_seeds.png: the session-23 studies, results.md)
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tv_rl_tuner.evaluation.plots import save_figure  # noqa: E402


def settings(spec: str) -> list[tuple[str, list[dict]]]:
    """``FILE`` (every folder, labelled by its last path part) or ``FILE:SUBSTRING=LABEL`` (the
    folder whose key holds SUBSTRING; LABEL is what follows the last "="): [(label, runs)]."""
    path, _, pick = spec.partition(":")
    folders = json.loads(Path(path).read_text())["folders"]
    if not pick:
        return [(key.rstrip("/").rsplit("/", 1)[-1], f["runs"]) for key, f in folders.items()]
    sub, _, label = pick.rpartition("=") if "=" in pick else (pick, "", "")
    hits = [f["runs"] for key, f in folders.items() if sub in key]
    if len(hits) != 1:
        raise ValueError(f"{spec}: {len(hits)} folders match {sub!r} (need exactly one)")
    return [(label or sub, hits[0])]


def draw(groups: list[tuple[str, list[dict]]], out: Path, title: str) -> None:
    """Two panels (wins of 80, worst ratio), one box and its runs per setting."""
    rng = np.random.default_rng(0)  # the points' horizontal jitter only
    fig, axes = plt.subplots(1, 2, figsize=(4.0 + 1.6 * len(groups), 4.2))
    for ax, key, ylabel in ((axes[0], "total_wins", "validation wins (of 80), per seed"),
                            (axes[1], "worst_ex_ratio", "worst max |e_x| / manual, per seed")):
        data = [[r[key] for r in runs] for _, runs in groups]
        ax.boxplot(data, widths=0.5, showfliers=False, medianprops={"color": "C3", "lw": 2})
        for i, ys in enumerate(data, 1):
            ax.scatter(i + rng.uniform(-0.15, 0.15, len(ys)), ys, s=14, alpha=0.7, color="C0")
        ax.set_xticks(range(1, len(groups) + 1), [g for g, _ in groups], rotation=15)
        ax.set_ylabel(ylabel)
        ax.grid(axis="y", alpha=0.3)
    axes[1].axhline(1.0, color="k", lw=0.8, ls="--")
    axes[1].set_yscale("log")
    axes[1].yaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
    axes[1].yaxis.set_minor_formatter(matplotlib.ticker.FormatStrFormatter("%.1f"))
    fig.suptitle(title)
    save_figure(fig, out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("studies", nargs="+", help="FILE or FILE:SUBSTRING=LABEL")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--title", default="seed study: the spread over seeds")
    args = p.parse_args(argv)
    try:
        groups = [g for spec in args.studies for g in settings(spec)]
    except (OSError, ValueError, KeyError) as exc:
        print(f"study_figure: {exc}", file=sys.stderr)
        return 2
    draw(groups, args.out, args.title)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
