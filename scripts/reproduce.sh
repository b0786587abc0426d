#!/usr/bin/env bash
# Regenerate the shipped DDPG policy, the GA baseline and the evaluation in docs/ (issue 6):
#   1. tv train  --episodes 650 --seed $SEED --out runs/ddpg-$SEED      (~50 s on 2 cores)
#      → copies policy.pt to tv_rl_tuner/policies/ddpg_default.pt (+ ddpg_default.json)
#   2. tv ga     --seed $SEED --out runs/ga-$SEED.json                  (~50 s)
#   3. tv eval   → docs/eval.json, docs/figures/*.png, the tables in runs/eval_tables.md (~10 s)
#   4. with BENCH=1: tv bench train --json docs/bench_train.json        (~3 min, needs SB3:
#      .venv/bin/pip install -r requirements-bench.txt -c constraints.txt)
# Total without the bench: about 2 minutes. docs/results.md quotes these outputs; update it by
# hand if the numbers change. Usage: scripts/reproduce.sh   (SEED=0 BENCH=0 by default)
set -eo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
# shellcheck disable=SC1091
source scripts/env.sh  # before set -u: the colcon setup scripts read unset variables
set -u
SEED=${SEED:-0}
BENCH=${BENCH:-0}
POLICIES=ros2_ws/src/tv_rl_tuner/tv_rl_tuner/policies
RUN=runs/ddpg-$SEED
start=$(date +%s)

tv train --objective paper --episodes 650 --seed "$SEED" --out "$RUN" --quiet
mkdir -p "$POLICIES"
cp "$RUN/policy.pt" "$POLICIES/ddpg_default.pt"
python - "$RUN" "$POLICIES/ddpg_default.json" <<'EOF'
"""ddpg_default.json: how the shipped policy was produced, and its returns."""
import json
import sys
from pathlib import Path

import numpy as np

from tv_rl_tuner.checkpoint import load_actor
from tv_rl_tuner.train import evaluate_returns, evaluation_conditions
from tv_rl_tuner.tuners import MANUAL_W_DF

run, out = Path(sys.argv[1]), Path(sys.argv[2])
cfg = json.loads((run / "config.json").read_text())
conds = evaluation_conditions()
policy = load_actor(run / "policy.pt")
ev = evaluate_returns(policy, conds)
manual = evaluate_returns(lambda _o: np.asarray(MANUAL_W_DF), conds)
meta = {
    "file": "ddpg_default.pt (actor only, tv_rl_tuner.checkpoint.save_actor format)",
    "command": f"tv train --objective paper --episodes {cfg['episodes']} --seed {cfg['seed']} --out {run}",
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
    "eval_returns": ev,
    "eval_mean_return": float(np.mean(ev)),
    "manual_eval_mean_return": float(np.mean(manual)),
    "returns_unit": "paper units (SPEC §5 reward summed over the 30 agent steps)",
}
out.write_text(json.dumps(meta, indent=2) + "\n")
print(f"wrote {out}: eval mean return {meta['eval_mean_return']:.4g} "
      f"(manual {meta['manual_eval_mean_return']:.4g})")
EOF

tv ga --objective paper --seed "$SEED" --out "runs/ga-$SEED.json" --quiet
tv eval --objective paper --policy "$POLICIES/ddpg_default.pt" --ga "runs/ga-$SEED.json" --json docs/eval.json \
  --plots docs/figures --reward-csv "$RUN/returns.csv" | tee runs/eval_tables.md

if [[ "$BENCH" == 1 ]]; then
  tv bench train --json docs/bench_train.json
fi
echo "reproduce.sh: done in $(( $(date +%s) - start )) s" >&2
