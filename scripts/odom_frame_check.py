#!/usr/bin/env python3
"""Does a policy depend on where the odometry frame is? (deployment next to a vehicle stack)

The paper's observation holds the pose ψ, X, Y. Our simulator starts every run at the origin of
``odom`` heading along x, as the training did; a vehicle stack's odometry starts wherever the
car was switched on. This script runs each policy on the paper's manoeuvre with its pose input
shifted — odom origin 200 m behind or beside the car, heading offset 90° — and compares max |e_x|
with the manual W_df (which does not read the pose): a policy that does not depend on the frame
gives the same numbers in every row (`tv train --observation no_pose` masks the pose).

Conditions: the 20 validation conditions (`evaluation.evaluate.validation_conditions`, default)
or, with ``--test``, the paper's 13 distinct test conditions.

Usage: ``python scripts/odom_frame_check.py POLICY.pt [POLICY.pt …] [--test] [--json OUT]``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_controller.observation import OBS_NAMES
from tv_controller.params import load_controller_params
from tv_rl_tuner.evaluation.evaluate import make_grid, validation_conditions
from tv_rl_tuner.tuners import PolicyTuner

SHIFTS = {  # name: (ΔX m, ΔY m, Δψ rad) added to the observation the policy reads
    "as in training": (0.0, 0.0, 0.0),
    "odom origin 200 m behind (X + 200 m)": (200.0, 0.0, 0.0),
    "odom origin 200 m beside (Y + 200 m)": (0.0, 200.0, 0.0),
    "heading offset +90°": (0.0, 0.0, np.pi / 2),
}
IX, IY, IPSI = (OBS_NAMES.index(n) for n in ("X", "Y", "psi"))


def check(policy_path: Path, preset: str, conditions: list) -> dict:
    loop = ClosedLoop(controller_params=load_controller_params(preset))
    policy = PolicyTuner.from_checkpoint(policy_path)
    manual = [loop.run(c.mu, kmh_to_mps(c.v0_kmh), c.scenario)[1].max_abs_ex for c in conditions]
    out = {}
    for name, (dx, dy, dpsi) in SHIFTS.items():
        def shifted(_j: int, obs: np.ndarray, dx=dx, dy=dy, dpsi=dpsi) -> np.ndarray:
            obs = obs.copy()
            obs[IX] += dx
            obs[IY] += dy
            obs[IPSI] += dpsi
            return policy(obs)

        ratios = np.array([loop.run(c.mu, kmh_to_mps(c.v0_kmh), c.scenario, w_df=shifted)[1]
                           .max_abs_ex / m for c, m in zip(conditions, manual, strict=True)])
        out[name] = {"mean_ex_ratio": float(ratios.mean()), "max_ex_ratio": float(ratios.max()),
                     "at_most_manual": int((ratios <= 1.0).sum()), "n": len(ratios)}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policies", type=Path, nargs="+")
    ap.add_argument("--preset", default="envelope", help="controller preset (envelope)")
    ap.add_argument("--test", action="store_true", help="the paper's test conditions")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    conditions = [c for c in make_grid("paper").conditions() if c.scenario == "paper"] \
        if args.test else validation_conditions()
    result = {"conditions": "test" if args.test else "validation", "preset": args.preset,
              "policies": {}}
    for path in args.policies:
        rows = check(path, args.preset, conditions)
        result["policies"][str(path)] = rows
        for name, r in rows.items():
            print(f"{path}  {name:38s} max|e_x|/manual mean {r['mean_ex_ratio']:.3f}, "
                  f"max {r['max_ex_ratio']:.2f}, <= manual in {r['at_most_manual']}/{r['n']}")
    if args.json is not None:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
