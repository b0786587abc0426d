#!/usr/bin/env bash
# The README's main job: the ROS 2 node graph (sim, controller, tuner as separate processes, and
# the MCAP recorder) on the default scenario -- lockstep, paper manoeuvre, mu 0.4, 100 km/h --
# with the recommended controller preset (envelope: docs/design.md, chosen by `tv handling`) and
# its shipped DDPG policy behind the domain guard and (the envelope preset's default) the
# controller's sideslip shield; prints the run's summary. Expects
# `source scripts/env.sh`.
set -euo pipefail
out=${1:-runs/main}
mkdir -p "$out"
preset=envelope
args=(--mode lockstep --scenario paper --mu 0.4 --v0 100 --controller-params "$preset"
      --summary-json "$out/summary.json" --log-dir "$out/logs")
policy=$(python -c "from tv_rl_tuner.shipped import shipped_policy; print(shipped_policy('$preset'))")
if [[ -f "$policy" ]]; then
  args+=(--weights policy)
  # behind the domain guard when the policy has its boxes (tv guard; docs/results.md)
  if [[ -f "${policy%.pt}.guard.json" ]]; then
    args+=(--domain-guard)
  fi
else
  echo "main job: no shipped DDPG policy yet ($policy): using the manual weights" >&2
  args+=(--weights manual)
fi
if command -v tv_recorder >/dev/null; then
  args+=(--record "$out/run.mcap")
else
  echo "main job: the MCAP recorder has not landed yet: not recording" >&2
fi
echo "+ tv launch ${args[*]}" >&2
tv launch "${args[@]}"
echo "summary: $out/summary.json"
