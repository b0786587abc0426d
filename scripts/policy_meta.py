#!/usr/bin/env python3
"""Write the JSON that sits next to a shipped policy: how it was produced and its returns.

``python scripts/policy_meta.py RUN OUT.json [--objective paper]``: RUN is a ``tv train --out``
folder (config.json, policy.pt); the returns of the policy and of the manual W_df on the fixed
evaluation episodes of ``tv bench train`` (`tv_rl_tuner.training.returns`) under the objective
(default ``paper``: paper units, as scripts/reproduce.sh ships ``ddpg_default.pt``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from tv_rl_tuner.env.objective import OBJECTIVES
from tv_rl_tuner.env.spaces import layout_of
from tv_rl_tuner.rl.checkpoint import load_actor
from tv_rl_tuner.training.online import make_env
from tv_rl_tuner.training.returns import evaluate_returns, evaluation_conditions
from tv_rl_tuner.tuners import MANUAL_W_DF


def policy_meta(run: Path, objective: str = "paper") -> dict:
    """The description of the policy in ``run`` (a ``tv train --out`` folder)."""
    cfg = json.loads((run / "config.json").read_text())
    conds = evaluation_conditions()
    actor = load_actor(run / "policy.pt")
    env = make_env({"objective": objective,
                    "observation_layout": layout_of(actor.config.obs_scale)})
    ev = evaluate_returns(actor, conds, env)
    manual = evaluate_returns(lambda _o: np.asarray(MANUAL_W_DF), conds, env)
    chosen = (cfg.get("selection") or {}).get("chosen_episode")
    selected = {} if chosen is None else {  # tv train's checkpoint selection chose policy.pt
        "selected_episode": chosen, "selection": cfg["selection"]["candidates"]}
    return {
        **selected,
        "file": "policy.pt of the run (actor only, tv_rl_tuner.rl.checkpoint.save_actor format)",
        "command": cfg.get("command") or f"tv train --objective {objective} --episodes "
                                          f"{cfg['episodes']} --seed {cfg['seed']} --out {run}",
        "seed": cfg["seed"],
        "episodes": cfg["episodes"],
        "agent_steps": cfg["agent_steps"],
        "threads": cfg["threads"],
        "git_revision": cfg["git_revision"],
        "git_dirty": cfg.get("git_dirty"),
        "reward_scale": cfg["ddpg"]["reward_scale"],
        "training_wall_time_s": cfg["timing"]["total_s"],
        "training_time_split_s": cfg["timing"],
        "final_train_return": cfg["final_return"],
        "mean_train_return_last_50": cfg["mean_return_last_50"],
        "eval_conditions": [{"mu": m, "v0_kmh": v} for m, v in conds],
        "eval_objective": objective,
        "eval_returns": ev,
        "eval_mean_return": float(np.mean(ev)),
        "manual_eval_mean_return": float(np.mean(manual)),
        "returns_unit": "paper units (SPEC §5 reward summed over the 30 agent steps)"
                        if objective == "paper" else f"{objective} objective rewards, summed",
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="tv train --out folder")
    ap.add_argument("out", type=Path, help="JSON to write")
    ap.add_argument("--objective", choices=OBJECTIVES, default="paper")
    args = ap.parse_args()
    meta = policy_meta(args.run, args.objective)
    args.out.write_text(json.dumps(meta, indent=2) + "\n")
    print(f"wrote {args.out}: eval mean return {meta['eval_mean_return']:.4g} "
          f"(manual {meta['manual_eval_mean_return']:.4g})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
