"""Where the shipped artefacts live (``tv_rl_tuner/policies/``, installed as package data).

- ``ddpg_<preset>.pt`` / ``ga_<preset>.json`` — the DDPG policy and the GA result of the default
  objective (``relative``) for each controller preset (``paper``, ``envelope``), chosen on
  validation conditions by ``scripts/tuner_study.py`` (docs/results.md); `tv eval
  --controller-params NAME`, `tv launch --weights policy|ga` and the tuner node (its ``preset``)
  use the pair of their preset unless a file is given;
- ``ddpg_default.pt`` — the literal paper configuration (``paper`` preset, ``paper`` objective):
  the reproduction of the paper (`SHIPPED_POLICY`, the default of a preset without a pair).
"""

from __future__ import annotations

from pathlib import Path

POLICY_DIR = Path(__file__).resolve().parent / "policies"
#: the paper's configuration (paper preset and objective): the reproduction policy
SHIPPED_POLICY = POLICY_DIR / "ddpg_default.pt"
PAPER_REPRODUCTION_POLICY = SHIPPED_POLICY


def _preset_name(preset: str | None) -> str:
    return Path(str(preset or "paper")).stem


def shipped_policy(preset: str | None = "paper") -> Path:
    """The shipped DDPG policy of controller preset ``preset`` (a name or a YAML path, whose
    stem names it); the paper reproduction policy for a preset without its own."""
    path = POLICY_DIR / f"ddpg_{_preset_name(preset)}.pt"
    return path if path.is_file() else SHIPPED_POLICY


def ga_path(preset: str | None = "paper") -> Path:
    """Where the GA result of ``preset`` is shipped (``scripts/ga_study.py --ship`` writes it)."""
    return POLICY_DIR / f"ga_{_preset_name(preset)}.json"


def shipped_ga(preset: str | None = "paper") -> Path | None:
    """The shipped GA result of ``preset``, or None if there is none."""
    path = ga_path(preset)
    return path if path.is_file() else None
