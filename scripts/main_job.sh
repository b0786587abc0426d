#!/usr/bin/env bash
# The README's main job. Expects `source scripts/env.sh` (the Makefile does it).
set -euo pipefail
out=${1:-runs/main}
mkdir -p "$out"
if python -c 'import tv_rl_tuner.launch' 2>/dev/null; then
  exec tv launch --mode lockstep --scenario paper --mu 0.4 --v0 100 --weights policy \
    --record "$out/run.mcap" --summary-json "$out/summary.json"
fi
echo "main job: the ROS node graph (tv launch) has not landed yet (issue 5)."
if python -c 'import tv_controller.run_cli' 2>/dev/null; then
  echo "Running the default scenario in-process instead (paper manoeuvre, mu 0.4, 100 km/h, manual W_df):"
  exec tv run --scenario paper --mu 0.4 --v0 100 --weights 100,100,100,100 --json "$out/summary.json"
fi
echo "main job: nothing to run yet: the workspace is built and 'tv --help' works."
tv --help
