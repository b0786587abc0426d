"""`scripts/seed_table.py`'s counts of the issue-13 targets from `tv eval` rows."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
import seed_table  # noqa: E402  (a script module: importable once scripts/ is on the path)


def rows(mu, v0, ddpg, manual, ga):
    """One condition's rows; each tuner as (max |e_x|, max |β|, RMS e_y, objective)."""
    out = []
    for name, (ex, beta, ey, obj) in (("DDPG", ddpg), ("manual", manual), ("GA", ga)):
        out.append({"mu": mu, "v0_kmh": v0, "scenario": "paper", "tuner": name,
                    "max_abs_ex": ex, "max_abs_beta_deg": beta, "rms_ey": ey,
                    "objective": obj, "terminated": False})
    return out


def test_targets_count_the_shared_cell_twice_over_the_14():
    manual, ga = (200.0, 1.0, 100.0, 5.0), (190.0, 1.0, 100.0, 4.0)
    table = (rows(0.4, 100.0, (150.0, 0.9, 90.0, 3.0), manual, ga)      # a win, in both sweeps
             + rows(0.5, 100.0, (150.0, 1.1, 90.0, 3.0), manual, ga)    # β above manual
             + rows(0.4, 130.0, (250.0, 0.9, 90.0, 4.5), manual, ga))   # e_x above, obj > GA
    t = seed_table.targets(table)
    assert t["n"] == 3 and t["ex_le_manual"] == 2 and t["beta_le_manual"] == 2
    assert t["ey_le_manual"] == 3 and t["wins"] == 1
    assert t["wins_of_14"] == 2  # μ 0.4 / 100 km/h is a cell of both of the paper's sweeps
    assert t["objective_le_ga"] == 2 and t["wins_and_objective"] == 1
    assert t["wins_and_objective_of_14"] == 2
    assert abs(t["mean_ex_ratio"] - (0.75 + 0.75 + 1.25) / 3) < 1e-12
    # without GA rows there is no objective count
    assert "objective_le_ga" not in seed_table.targets([r for r in table if r["tuner"] != "GA"])
