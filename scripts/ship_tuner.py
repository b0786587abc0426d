#!/usr/bin/env python3
"""Ship a trained tuner for a controller preset: copy ``RUN/policy.pt`` to
``tv_rl_tuner/policies/ddpg_<preset>.pt`` (and a GA result to ``ga_<preset>.json``) and write
``ddpg_<preset>.json``: where it came from (run folder, seed, training settings, git revision)
and why it was chosen (its validation line of ``scripts/tuner_study.py``); and the policy's
domain-guard boxes, ``ddpg_<preset>.guard.json`` (as ``tv guard`` makes them, on the run's
training distribution; shipped for both presets since session 13, docs/results.md).

Usage: ``python scripts/ship_tuner.py --preset envelope --run RUN --ga GA.json --study S.json``
(``--rank R.json`` instead of ``--study``: chosen by `ship_rank.py`'s rule, recorded as such;
``--standard-guard``: also the boxes calibrated on standard inputs, ``.standard.guard.json``)
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from tv_controller.params import load_controller_params
from tv_rl_tuner.domain_guard import calibrate_for_policy, guard_path
from tv_rl_tuner.shipped import POLICY_DIR, ga_path
from tv_rl_tuner.tuners import DeployedPolicyTuner


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", required=True)
    ap.add_argument("--run", type=Path, required=True, help="tv train / tv sweep run folder")
    ap.add_argument("--ga", type=Path, default=None, help="tv ga result JSON")
    ap.add_argument("--study", type=Path, default=None, help="scripts/tuner_study.py --json")
    ap.add_argument("--standard-guard", action="store_true",
                    help="also write the guard boxes calibrated on standard inputs "
                         "(ddpg_<preset>.standard.guard.json; adopted where they cost no "
                         "validation win there: scripts/standard_inputs_guard_check.py)")
    ap.add_argument("--rank", type=Path, default=None,
                    help="scripts/ship_rank.py --json: chosen by that rule (its row is recorded)")
    args = ap.parse_args()
    cfg = json.loads((args.run / "config.json").read_text())
    if str(cfg.get("controller_params") or "paper") != args.preset:
        ap.error(f"{args.run} was trained with preset {cfg.get('controller_params')!r}")
    rank = row = None
    if args.rank is not None:  # checked before anything is copied
        try:
            rank = json.loads(args.rank.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            ap.error(f"--rank: {exc}")
        row = next((r for r in rank["ranked"] if Path(r["policy"]) == args.run / "policy.pt"),
                   None)
        if row is None:
            ap.error(f"{args.run} is not among the candidates of {args.rank}")
    shutil.copyfile(args.run / "policy.pt", POLICY_DIR / f"ddpg_{args.preset}.pt")
    validation = None
    if args.study is not None:
        study = json.loads(args.study.read_text())
        validation = next((r for r in study["runs"] if Path(r["run"]) == args.run), None)
        if validation is not None:
            validation = {k: v for k, v in validation.items() if k != "rows"}
    meta = {"file": f"ddpg_{args.preset}.pt", "controller_params": args.preset,
            "objective": (cfg.get("env") or {}).get("objective"), "seed": cfg.get("seed"),
            "episodes": cfg.get("episodes"),
            "ddpg": cfg.get("ddpg"), "git_revision": cfg.get("git_revision"),
            "command": cfg.get("command"), "timing": cfg.get("timing"),
            "chosen_by": "scripts/tuner_study.py: most validation wins, then the lowest mean "
                         "max|e_x| ratio (validation conditions only, never the test table)",
            "validation": validation}
    if rank is not None:
        ranking = rank.get("ranking", "most wins on the validation sets, then the lowest "
                                      "worst max|e_x| ratio, then the lowest standard mean ratio")
        seen = f"validation sets {', '.join(rank['sets'])}"
        if "fresh_ood" in rank:
            seen += " and the fresh out-of-distribution manoeuvres"
        meta["chosen_by"] = (f"scripts/ship_rank.py ({rank['rule']}): {ranking} ({seen} only, "
                             "never the test table)")
        meta["rank"] = {"place": rank["ranked"].index(row) + 1, "of": len(rank["ranked"]),
                        **{k: v for k, v in row.items() if k != "policy"}}
    (POLICY_DIR / f"ddpg_{args.preset}.json").write_text(json.dumps(meta, indent=1) + "\n")
    if args.ga is not None:
        shutil.copyfile(args.ga, ga_path(args.preset))
    shipped = POLICY_DIR / f"ddpg_{args.preset}.pt"
    tuner, cp = DeployedPolicyTuner.from_checkpoint(shipped), load_controller_params(args.preset)
    for inputs in ("vehicle_state", "standard") if args.standard_guard else ("vehicle_state",):
        # on the training distribution the copy's own record holds (= the run's config.json)
        calibrate_for_policy(shipped, tuner, cp, args.preset,
                             inputs=inputs).save(guard_path(shipped, inputs))
    print(f"shipped {args.run} as {POLICY_DIR / f'ddpg_{args.preset}.pt'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
