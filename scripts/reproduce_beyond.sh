#!/usr/bin/env bash
# Beyond the paper (docs/beyond_paper.md): the same training / GA / evaluation as
# scripts/reproduce.sh, with other error weights of the reward and the GA cost. Nothing else
# changes (W_E, W_df bounds, M/N terms, DDPG and GA settings, reward scale are the defaults).
#   1. (10, 0, 5)            "controllable errors only"             → docs/beyond/eval.json + figures
#   2. (10000, 0, 5000)      the same, ×1000 (the paper's reward magnitude) → docs/beyond/eval_x1000.json
#   3. (3880, 1.67, 93400)   each term normalised by the manual run's mean square at μ 0.4 /
#                            100 km/h, summing to the paper's manual cost  → docs/beyond/eval_equal.json
# Each step is ~1 min on 2 cores (1 torch thread); total ~7 min. The shipped ddpg_default.pt is
# not touched. Usage: scripts/reproduce_beyond.sh   (SEED=0 by default)
set -eo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
# shellcheck disable=SC1091
source scripts/env.sh  # before set -u: the colcon setup scripts read unset variables
set -u
SEED=${SEED:-0}
start=$(date +%s)
mkdir -p docs/beyond
# the paper's controller and objective: the reward weights replace the paper objective's (the
# defaults are the envelope preset and the relative objective, which have no reward weights)
PAPER=(--controller-params paper --objective paper)

run() {  # name weights eval-json [plots]
  local name=$1 weights=$2 json=$3
  tv train "${PAPER[@]}" --episodes 650 --seed "$SEED" --reward-weights "$weights" \
    --out "runs/ddpg-$name-$SEED" --quiet
  tv ga "${PAPER[@]}" --seed "$SEED" --cost-weights "$weights" --out "runs/ga-$name-$SEED.json" --quiet
  if [[ $# -ge 4 ]]; then
    tv eval "${PAPER[@]}" --policy "runs/ddpg-$name-$SEED/policy.pt" --ga "runs/ga-$name-$SEED.json" \
      --json "$json" --plots "$4" --reward-csv "runs/ddpg-$name-$SEED/returns.csv" \
      | tee "runs/eval_tables_$name.md"
  else
    tv eval "${PAPER[@]}" --policy "runs/ddpg-$name-$SEED/policy.pt" --ga "runs/ga-$name-$SEED.json" \
      --json "$json" | tee "runs/eval_tables_$name.md"
  fi
}

run ctrl 10,0,5 docs/beyond/eval.json docs/beyond/figures
run ctrlx1000 10000,0,5000 docs/beyond/eval_x1000.json
run eq 3880,1.67,93400 docs/beyond/eval_equal.json
echo "reproduce_beyond.sh: done in $(( $(date +%s) - start )) s" >&2
