#!/usr/bin/env python3
"""Checkpoint-selection variants re-run on kept candidates, without retraining.

``tv train --keep-candidates`` writes every scored candidate's actor as
``candidates/policy-epNNNN.pt``. For each run below the given folders this script scores the
candidates of a variant on that run's selection conditions (`training.selection`: drawn from the
run's training distribution, config.json, with `SELECTION_SEED`; ``--conditions N`` of them),
behind the sideslip shield where the run's preset deploys behind it (``--select-shield``, as
``tv train``), and picks one by `selection_key` (``--key``: ``wins``, `Score.key`, the rule
``tv train`` uses; or ``bounded_worst``) — then links it as
``OUT/seed-S/policy.pt``, so `edge_validation.py OUT` measures the variant on the validation
sets. A variant: ``--episodes`` (the candidate episodes, e.g. ``250,350,450,550,650``, tv train's
default), ``--conditions`` (20, tv train's default; 40 with the paper preset since session 22),
``--low-mu N`` (N more from the low-μ end of the training distribution,
`low_mu_selection_conditions`), ``--mu-range LO,HI`` / ``--v0-range LO,HI``
(draw the selection conditions from these ranges instead of the run's training distribution,
docs/study/selection_range_paper_rule.txt) and ``--key``. Every score goes to ``OUT/scores.json``.

Usage: ``python scripts/selection_study.py SWEEP --episodes 250,300,...,650 --conditions 20
--out runs/sel/B``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tqdm import tqdm

from tv_bringup.arguments import range_arg
from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_controller.sideslip_shield import SHIELD_MODES, shield_on
from tv_rl_tuner.rl.checkpoint import load_actor
from tv_rl_tuner.training.artefacts import candidate_path
from tv_rl_tuner.training.selection import (
    SELECTION_KEYS,
    CheckpointSelector,
    Score,
    low_mu_selection_conditions,
    selection_conditions,
    selection_key,
)


def episodes_arg(text: str) -> list[int]:
    try:
        episodes = sorted({int(t) for t in text.split(",") if t.strip()})
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected episodes like 250,350,450, got {text!r}") from None
    if not episodes or episodes[0] < 1:
        raise argparse.ArgumentTypeError("expected at least one episode >= 1")
    return episodes


def run_dirs(folder: Path) -> list[Path]:
    """The runs at or below ``folder`` that kept their candidates."""
    return sorted({p.parent.parent for p in folder.rglob("candidates/policy-ep*.pt")})


def select(run: Path, episodes: list[int], n_conditions: int, mode: str, key: str = "wins",
           low_mu: int = 0, mu_range: tuple[float, float] | None = None,
           v0_range: tuple[float, float] | None = None) -> dict:
    """Score the run's candidates ``episodes`` and pick one (`selection_key` ``key``); the
    selection conditions from ``mu_range`` × ``v0_range`` (km/h; None: the run's own)."""
    config = json.loads((run / "config.json").read_text())
    preset = config["controller_params"]
    env = config["env"]
    loop = ClosedLoop(controller_params=load_controller_params(preset))
    loop.set_sideslip_shield(shield_on(mode, preset))
    conds = selection_conditions(mu_range or tuple(env["mu_range"]),
                                 v0_range or tuple(env["v0_kmh_range"]), n=n_conditions)
    if low_mu:
        conds += low_mu_selection_conditions(tuple(env["mu_range"]), tuple(env["v0_kmh_range"]),
                                             n=low_mu)
    selector = CheckpointSelector(loop, conds, every=1, start=1)
    scores: list[Score] = []
    for episode in episodes:
        policy = load_actor(candidate_path(run, episode))
        c = policy.config
        scores.append(selector.score(policy.actor, (c.obs_scale, c.obs_offset),
                                     (c.action_low, c.action_high), episode))
    best = max(scores, key=lambda s: selection_key(s, key))
    return {"run": str(run), "shielded": loop.sideslip_shield is not None,
            "chosen_episode": best.episode, "scores": [s.as_dict() for s in scores]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folders", type=Path, nargs="+", help="tv sweep folders or tv train runs")
    ap.add_argument("--episodes", type=episodes_arg, required=True,
                    help="candidate episodes of the variant, e.g. 250,350,450,550,650")
    ap.add_argument("--conditions", type=int, default=20, help="selection conditions (20)")
    ap.add_argument("--low-mu", type=int, default=0,
                    help="selection conditions added from the low-mu end (0)")
    ap.add_argument("--mu-range", type=range_arg, default=None, metavar="LO,HI",
                    help="draw the selection conditions from this mu range (default: the run's)")
    ap.add_argument("--v0-range", type=range_arg, default=None, metavar="LO,HI",
                    help="... and this v0 range in km/h (default: the run's)")
    ap.add_argument("--key", choices=SELECTION_KEYS, default="wins",
                    help="how candidates are ranked (wins: tv train's)")
    ap.add_argument("--select-shield", choices=SHIELD_MODES, default="auto",
                    help="score behind the sideslip shield (auto: where the preset deploys "
                         "behind it, as tv train)")
    ap.add_argument("--out", type=Path, required=True, help="the variant's folder")
    args = ap.parse_args()
    if args.conditions < 1 or args.low_mu < 0:
        ap.error("--conditions must be >= 1 and --low-mu >= 0")
    for flag, given in (("--mu-range", args.mu_range), ("--v0-range", args.v0_range)):
        if given is not None and not 0 < given[0] < given[1]:
            ap.error(f"{flag} must be 0 < LO < HI, got {given[0]:g},{given[1]:g}")
    runs = [r for folder in args.folders for r in run_dirs(folder)]
    if not runs:
        ap.error("no run with candidates/ below " + ", ".join(map(str, args.folders)))
    missing = [str(candidate_path(r, e)) for r in runs for e in args.episodes
               if not candidate_path(r, e).is_file()]
    if missing:
        ap.error(f"{len(missing)} candidate files missing, e.g. {missing[0]} (was the run "
                 f"trained with --keep-candidates and --select-every for these --episodes?)")
    results = []
    for run in tqdm(runs, desc=str(args.out), unit="run"):
        r = select(run, args.episodes, args.conditions, args.select_shield, args.key,
                   args.low_mu, args.mu_range, args.v0_range)
        link = args.out / run.name / "policy.pt"
        link.parent.mkdir(parents=True, exist_ok=True)
        link.unlink(missing_ok=True)
        link.symlink_to(candidate_path(run, r["chosen_episode"]).resolve())
        results.append(r)
    summary = {"episodes": args.episodes, "conditions": args.conditions,
               "low_mu": args.low_mu, "key": args.key, "mu_range": args.mu_range,
               "v0_kmh_range": args.v0_range,
               "select_shield": args.select_shield, "runs": results}
    (args.out / "scores.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(f"{args.out}: {len(results)} runs, chosen episodes "
          + ", ".join(f"{Path(r['run']).name} {r['chosen_episode']}" for r in results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
