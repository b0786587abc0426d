"""The handling suite on its fast subset: the stability-envelope targets, the friction estimate
against the true μ, the paper preset unchanged, and `tv handling` writing its outputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tv_bringup.cli import main as tv_main
from tv_controller.friction import observed_friction_nb
from tv_rl_tuner.evaluation.handling import all_targets, check_targets, run_suite

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def suite():
    return run_suite("envelope", fast=True)


def test_fast_subset_covers_every_kind(suite):
    assert {c.kind for c in suite.cases} == {"sine_with_dwell", "step_steer", "paper", "ood"}
    assert suite.variants == ["no_tv", "paper", "envelope"]


@pytest.mark.parametrize("index", range(7))
def test_envelope_targets_on_the_fast_subset(suite, index):
    """Targets 1–4 of the stability envelope (lateral displacement where no TV passes)."""
    targets = check_targets(suite, "envelope", lateral_where_reference_passes=True)
    if index < len(targets):
        t = targets[index]
        assert t.passed, f"{t.name}: {t.detail}"


def test_lateral_displacement_is_lost_only_where_no_tv_spins(suite):
    """The strict reading of the lateral target misses only cases in which the car without TV
    reaches 1.83 m on its way to a spin (docs/design.md)."""
    strict = check_targets(suite, "envelope")[3]
    lost = [k.strip() for k in strict.detail.partition(":")[2].split(",") if k.strip()]
    for key in lost:
        case = next(c for c in suite.cases if c.key == key)
        assert suite.get(case, "no_tv").metrics["terminated"], key


def test_paper_controller_spins_where_the_envelope_holds(suite):
    """The reason for the envelope: the paper's CIM spins the car in the OOD case."""
    ood = next(c for c in suite.cases if c.kind == "ood")
    assert suite.get(ood, "paper").metrics["terminated"]
    assert not suite.get(ood, "no_tv").metrics["terminated"]
    assert not suite.get(ood, "envelope").metrics["terminated"]


def test_friction_estimate_never_overestimates_once_observed(suite):
    """In every envelope run of the subset: wherever the tyres make μ observable, and 0.3 s
    after they first did, μ̂ ≤ 1.1 μ (the car never believes in grip the road lacks)."""
    loop_c = None
    for case in suite.cases:
        res = suite.get(case, "envelope")
        tr = res.trace
        if loop_c is None:
            from tv_controller.params import controller_array, load_controller_params
            from tv_sim.params import load_params

            loop_c = controller_array(load_params("paper"), load_controller_params("envelope"))
        st = tr.state
        obs = np.array([observed_friction_nb(tr.delta[k], st[k, 0], st[k, 1], st[k, 3],
                                             tr.actual[k, 1], st[k, 6:10], loop_c) >= 0.0
                        for k in range(len(tr))])
        if not obs.any():
            continue
        t_first = tr.t[np.argmax(obs)]
        check = obs & (tr.t >= t_first + 0.3)
        # the estimate that the step used is the row's μ̂ (written after the update)
        assert np.all(tr.mu_hat[check] <= 1.1 * case.mu + 1e-12), case.key


def test_paper_preset_numbers_unchanged(suite):
    """The suite's `paper` variant on the paper manoeuvre equals the manual rows of
    docs/eval.json (the paper preset reproduces the committed evaluation bit for bit)."""
    rows = json.loads((ROOT / "docs" / "eval.json").read_text())["conditions"]
    manual = {(r["mu"], r["v0_kmh"], r["scenario"]): r for r in rows if r["tuner"] == "manual"}
    for case in suite.cases:
        if case.kind not in ("paper", "ood"):
            continue
        want = manual[(case.mu, case.v0_kmh, case.kind)]
        got = suite.get(case, "paper").metrics
        assert got["max_abs_ex"] == want["max_abs_ex"]
        assert got["max_abs_beta_deg"] == want["max_abs_beta_deg"]
        assert got["terminated"] == want["terminated"]


def test_all_targets_lists_both_lateral_readings(suite):
    names = [t.name for t in all_targets(suite)]
    assert sum("lateral displacement" in n for n in names) == 2


def test_tv_handling_writes_json_and_figures(tmp_path, capsys):
    rc = tv_main(["handling", "--fast", "--json", str(tmp_path / "h.json"), "--plots",
                  str(tmp_path / "fig")])
    assert rc == 0
    data = json.loads((tmp_path / "h.json").read_text())
    assert {"calibration", "preset", "variants", "cases", "rows", "targets"} <= set(data)
    assert len(data["rows"]) == len(data["cases"]) * len(data["variants"])
    assert all(r["max_abs_beta_deg"] is not None for r in data["rows"])
    pngs = sorted(p.name for p in (tmp_path / "fig").glob("*.png"))
    assert any(p.startswith("envelope_terms_") for p in pngs) and len(pngs) >= 5
    assert "FMVSS 126 sine with dwell" in capsys.readouterr().out


def test_tv_handling_refuses_an_unknown_preset(capsys):
    assert tv_main(["handling", "--fast", "--controller-params", "nope"]) == 2
    assert "nope" in capsys.readouterr().err
