"""Where the shipped artefacts live: the trained DDPG policy that `tv eval`, `tv launch` and the
tuner node use by default (``tv_rl_tuner/policies/``, installed as package data)."""

from __future__ import annotations

from pathlib import Path

POLICY_DIR = Path(__file__).resolve().parent / "policies"
SHIPPED_POLICY = POLICY_DIR / "ddpg_default.pt"
