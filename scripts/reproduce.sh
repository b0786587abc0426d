#!/usr/bin/env bash
# Regenerate the shipped DDPG policy, the GA baseline and the evaluation in docs/ (issue 6):
#   (every command with --controller-params paper: the paper's controller, not the default)
#   1. tv train  --objective paper --episodes 650 --seed $SEED --out runs/ddpg-$SEED      (~50 s on 2 cores)
#      → copies policy.pt to tv_rl_tuner/policies/ddpg_default.pt (+ ddpg_default.json)
#   2. tv ga     --objective paper --seed $SEED --out runs/ga-$SEED.json                  (~50 s)
#   3. tv eval   → docs/eval.json, docs/figures/*.png, the tables in runs/eval_tables.md (~10 s)
#   4. with BENCH=1: tv bench train --json docs/bench_train.json and, --objective paper,
#      docs/bench/train_paper.json                                      (~5 min, needs SB3:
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

tv train --controller-params paper --objective paper --episodes 650 --seed "$SEED" --out "$RUN" --quiet
mkdir -p "$POLICIES"
cp "$RUN/policy.pt" "$POLICIES/ddpg_default.pt"
python scripts/policy_meta.py "$RUN" "$POLICIES/ddpg_default.json"

tv ga --controller-params paper --objective paper --seed "$SEED" --out "runs/ga-$SEED.json" --quiet
tv eval --controller-params paper --objective paper --policy "$POLICIES/ddpg_default.pt" --ga "runs/ga-$SEED.json" --json docs/eval.json \
  --plots docs/figures --reward-csv "$RUN/returns.csv" | tee runs/eval_tables.md

if [[ "$BENCH" == 1 ]]; then
  tv bench train --json docs/bench_train.json
  tv bench train --objective paper --json docs/bench/train_paper.json
fi
echo "reproduce.sh: done in $(( $(date +%s) - start )) s" >&2
