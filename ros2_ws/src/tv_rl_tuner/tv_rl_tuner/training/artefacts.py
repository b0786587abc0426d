"""The files of ``tv train --out DIR``: checkpoint.pt, policy.pt, returns.csv, reward_curve.png,
config.json (`write_outputs`), with the run's facts (`checkpoint_extra`: git revision, seed,
scalings, timing, …). Every file is written to a temporary sibling and renamed, so an
interruption never leaves a corrupt file.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

from tv_rl_tuner.env.spaces import scaling_description
from tv_rl_tuner.rl.checkpoint import save_actor, save_checkpoint
from tv_rl_tuner.training.online import CSV_COLUMNS, EpisodeRecord, TrainResult


def git_revision() -> str:
    """``git rev-parse HEAD`` of the source tree, or "unknown"."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5, cwd=Path(__file__).resolve().parent)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else "unknown"


def git_dirty() -> bool | None:
    """True if the source tree has uncommitted changes (None if git is unavailable)."""
    try:
        out = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                             capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
    except (OSError, subprocess.SubprocessError):
        return None
    return bool(out.stdout.strip()) if out.returncode == 0 else None


def checkpoint_extra(result: TrainResult, threads: int, **more: Any) -> dict[str, Any]:
    """The ``extra`` dict of the checkpoints (plain python only); ``reward_weights`` are the
    environment's error weights (w_x, w_y, w_Mz) of the reward, (10, 5, 5) = the paper's."""
    returns = result.returns
    c = result.agent.config
    return {
        "git_revision": git_revision(),
        "git_dirty": git_dirty(),
        "seed": result.seed,
        "episodes": len(result.records),
        "episodes_requested": result.episodes_requested,
        "interrupted": result.interrupted,
        "threads": threads,
        "agent_steps": result.agent_steps,
        "scaling": scaling_description(c.obs_scale, c.obs_offset, c.action_low, c.action_high),
        "env": result.env_settings,
        "reward_weights": result.env_settings.get("reward_weights"),
        "timing": result.timing.as_dict(),
        "final_return": returns[-1] if returns else None,
        "mean_return_last_50": float(np.mean(returns[-50:])) if returns else None,
        "selection": result.selector.describe() if result.selector is not None else None,
        **more,
    }


def write_csv(path: str | os.PathLike[str], records: list[EpisodeRecord]) -> Path:
    """returns.csv (`CSV_COLUMNS`, one row per episode), written atomically."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        w.writerows(r.row() for r in records)
    os.replace(tmp, path)
    return path


def write_json(path: str | os.PathLike[str], data: Any) -> Path:
    """Pretty JSON, written atomically."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(tmp, path)
    return path


def candidate_path(out: str | os.PathLike[str], episode: int, actor: str = "online") -> Path:
    """Where ``tv train --keep-candidates`` writes the candidate actor of ``episode`` (its
    ``target`` actor: ``policy-target-epNNNN.pt``)."""
    tag = "" if actor == "online" else f"{actor}-"
    name = f"policy-{tag}ep{episode:04d}.pt"
    return Path(out) / "candidates" / name


def write_outputs(out: str | os.PathLike[str], result: TrainResult, threads: int = 1,
                  plot: bool = True, **extra: Any) -> dict[str, Path]:
    """Write checkpoint.pt (the agent at the end, to resume from), policy.pt (its actor, or the
    actor the run's checkpoint selection chose), returns.csv, reward_curve.png, config.json into
    ``out``; with a selector that kept them, every candidate's actor as
    ``candidates/policy-epNNNN.pt`` (target actors ``policy-target-epNNNN.pt``; the same format as
    policy.pt)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    meta = checkpoint_extra(result, threads, **extra)
    selected = result.selector.best_actor_state if result.selector is not None else None
    paths = {
        "checkpoint": save_checkpoint(out / "checkpoint.pt", result.agent, meta),
        "policy": save_actor(out / "policy.pt", result.agent, meta, actor_state=selected),
        "returns": write_csv(out / "returns.csv", result.records),
        "config": write_json(out / "config.json", {
            "ddpg": dataclasses.asdict(result.agent.config), **meta}),
    }
    kept = result.selector.candidate_states if result.selector is not None else {}
    for (episode, actor), state in sorted(kept.items()):
        paths["candidates"] = save_actor(
            candidate_path(out, episode, actor), result.agent,
            {**meta, "candidate_episode": episode, "candidate_actor": actor},
            actor_state=state).parent
    if plot and result.records:
        from tv_rl_tuner.evaluation.plots import plot_reward_curve

        paths["reward_curve"] = plot_reward_curve(paths["returns"], out / "reward_curve.png",
                                                  title=f"DDPG training, seed {result.seed}")
    return paths
