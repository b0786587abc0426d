"""Shipping rules v4 and v5 (`scripts/ship_rank.py`): the order they rank candidates in, and the
fresh out-of-distribution set rule v5 draws (`ood_validation.drawn_held_out_cases`), against the
set its committed ranking file records."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"
RANKING = SCRIPTS.parent / "docs/study/shipping_paper_fresh_ood.json"
sys.path.insert(0, str(SCRIPTS))

import ship_rank  # noqa: E402  (a script module: importable once scripts/ is on the path)
from ood_validation import drawn_held_out_cases  # noqa: E402


def row(name: str, wins: int, worst: float, ood: tuple[int, int] | None = None,
        mean: float = 0.9) -> dict:
    """A candidate's scores: ``ood`` = (spins, cases above manual) on the fresh set, None: no
    policy file."""
    r = {"policy": name, "wins": wins, "worst_ex_ratio": worst,
         "validation": {"mean_ex_ratio": mean}}
    if ood is not None:
        r["fresh_ood"] = {"spins": ood[0], "above_manual": ood[1]}
    return r


ROWS = [row("within, 3 above", 40, 0.90, (0, 3)), row("within, clean", 38, 0.95, (0, 0)),
        row("within, file gone", 40, 0.80), row("beyond the bound", 40, 1.20, (0, 0)),
        row("within, one spin", 39, 0.97, (1, 0)),
        row("within, clean, fewer wins", 36, 0.85, (0, 0))]


def names(rows: list[dict]) -> list[str]:
    return [r["policy"] for r in rows]


def test_rule_v5_puts_the_fresh_set_between_the_bound_and_the_wins() -> None:
    assert names(ship_rank.rank(ROWS, bound_worst=True, fresh_ood=True)) == [
        "within, clean", "within, clean, fewer wins", "within, 3 above", "within, one spin",
        "within, file gone", "beyond the bound"]


def test_rule_v4_ranks_the_same_rows_by_the_bound_then_the_wins() -> None:
    assert names(ship_rank.rank(ROWS, bound_worst=True)) == [
        "within, file gone", "within, 3 above", "within, one spin", "within, clean",
        "within, clean, fewer wins", "beyond the bound"]
    # no candidate within the bound: v4's fallback (lowest worst ratio first), v5 too
    beyond = [row("a", 40, 1.5, (0, 0)), row("b", 30, 1.1, (2, 9))]
    for fresh in (False, True):
        assert names(ship_rank.rank(beyond, bound_worst=True, fresh_ood=fresh)) == ["b", "a"]


def test_fresh_ood_set_is_the_one_the_ranking_file_records() -> None:
    """The committed v5 ranking was made on exactly the cases the code draws from `FRESH_OOD`."""
    recorded = json.loads(RANKING.read_text())["fresh_ood"]
    cases = ship_rank.fresh_ood_cases()
    assert [c.__dict__ for c in cases] == recorded["cases"]
    assert recorded["set"]["seed"] == ship_rank.FRESH_OOD["seed"]


def test_drawn_cases_follow_their_ranges_and_share() -> None:
    cal = {"A_deg": 20.0, "step_deg": 30.0}
    spec = {"mu_range": (0.3, 1.0), "v0_kmh_range": (60.0, 120.0),
            "swd_factor_range": (1.0, 5.0), "step_fraction_range": (0.4, 1.0),
            "swd_share": 2.0 / 3.0}
    cases = drawn_held_out_cases(cal, 600, 7, **spec)
    assert [c.__dict__ for c in cases] == [c.__dict__ for c in drawn_held_out_cases(cal, 600, 7,
                                                                                     **spec)]
    assert cases != drawn_held_out_cases(cal, 600, 8, **spec)
    swd = [c for c in cases if c.kind == "sine_with_dwell"]
    step = [c for c in cases if c.kind == "step_steer"]
    assert len(swd) + len(step) == 600
    # binomial(600, 2/3): sd 11.5, so ±60 is > 5 sd
    assert abs(len(swd) - 400) < 60
    assert all(0.3 <= c.mu <= 1.0 and 60 <= c.v0_kmh <= 120 for c in cases)
    assert all(1.0 <= c.factor <= 5.0 and c.amplitude_deg == pytest.approx(c.factor * 20.0,
                                                                           abs=0.05)
               for c in swd)
    assert all(12.0 - 0.05 <= c.amplitude_deg <= 30.0 + 0.05 and c.factor is None for c in step)
