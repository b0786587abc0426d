"""`scripts/guard_hold_check.py`'s decision (docs/study/guard_hold_rule.txt) on hand-made rows."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
import guard_hold_check  # noqa: E402  (a script module: importable once scripts/ is on the path)


def row(hold, wins, above, median, spins=0):
    return {"hold": hold, "validation_wins": wins, "held_out_above_manual": above,
            "held_out_median_ratio": median, "held_out_spins_where_manual_completes": spins}


def test_the_rule_takes_the_fewest_cases_above_then_the_lower_median_then_the_smaller_hold():
    base = row(0, 36, 1, 1.0)
    assert guard_hold_check.decide([base, row(1, 36, 0, 1.0), row(2, 36, 0, 1.0)]) == 1
    assert guard_hold_check.decide([base, row(1, 36, 0, 1.0), row(2, 36, 0, 0.99)]) == 2
    assert guard_hold_check.decide([base, row(1, 37, 0, 1.0), row(2, 36, 0, 1.0)]) == 1


def test_the_rule_keeps_no_hold_when_a_variant_loses_a_win_a_spin_or_removes_no_case():
    base = row(0, 36, 1, 1.0)
    assert guard_hold_check.decide([base, row(1, 35, 0, 1.0)]) == 0     # a validation win lost
    assert guard_hold_check.decide([base, row(1, 36, 0, 1.0, spins=1)]) == 0  # a spin more
    assert guard_hold_check.decide([base, row(1, 36, 1, 0.9)]) == 0     # not strictly fewer
    assert guard_hold_check.decide([row(0, 40, 0, 1.0), row(1, 40, 0, 1.0)]) == 0  # paper's case
