"""Manoeuvre library (SPEC.md §6): values at known times, CSV errors, scenarios."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tv_sim.manoeuvres import SCENARIOS, CsvManoeuvre, make_manoeuvre, make_scenario
from tv_sim.plant import sideslip
from tv_sim.simulate import simulate_open_loop
from tv_sim.vehicle import BETA_MAX

DEG = math.pi / 180


def test_paper_values() -> None:
    m = make_manoeuvre("paper")
    expect = {  # t: (road-wheel deg, torque per wheel N m)
        0.0: (0.0, 0.0),
        1.0: (0.0, 0.0),
        2.25: (1.0, 37.5),  # sine peak after a quarter period of 5 s
        2.5: (math.sin(2 * math.pi * 0.2 * 1.5), 75.0),
        3.5: (0.0, 150.0),
        4.75: (-1.0, 150.0),
        8.5: (math.sin(2 * math.pi * 0.2 * 7.5), -75.0),
        10.0: (math.sin(2 * math.pi * 0.2 * 9.0), -300.0),
        11.0: (0.0, -150.0),
        11.5: (0.0, 0.0),
        14.0: (0.0, 0.0),
    }
    for t, (d_deg, tq) in expect.items():
        delta, tff = m(t)
        assert delta == pytest.approx(d_deg * DEG, abs=1e-12), t
        np.testing.assert_allclose(tff, [tq] * 4, atol=1e-9, err_msg=str(t))
    ts = np.array(sorted(expect))
    d, tff = m.sample(ts)
    assert d.shape == (len(ts),) and tff.shape == (len(ts), 4)
    np.testing.assert_allclose(d, [expect[t][0] * DEG for t in ts], atol=1e-12)


def test_step_steer_iso7401() -> None:
    m = make_manoeuvre("step_steer", amplitude_deg=50.0, t0=1.0, torque=[10, 20, 30, 40])
    a = 50.0 * DEG / 16.0
    assert m(0.99)[0] == 0.0
    assert m(1.05)[0] == pytest.approx(a / 2)  # 25° of steering wheel after 50 ms at 500 °/s
    assert m(1.1)[0] == pytest.approx(a)
    assert m(5.0)[0] == pytest.approx(a)
    np.testing.assert_array_equal(m(3.0)[1], [10, 20, 30, 40])
    m2 = make_manoeuvre("step_steer", amplitude_deg=-80.0, steering_ratio=20.0, rate_deg_s=400)
    assert m2(1.1)[0] == pytest.approx(-40.0 * DEG / 20.0)
    assert m2(2.0)[0] == pytest.approx(-80.0 * DEG / 20.0)


def test_sine_with_dwell_fmvss126() -> None:
    a_deg, f = 90.0, 0.7
    m = make_manoeuvre("sine_with_dwell", amplitude_deg=a_deg, t0=1.0)
    a = a_deg * DEG / 16.0
    period = 1 / f
    assert m(1.0)[0] == pytest.approx(0.0, abs=1e-12)
    assert m(1.0 + period / 4)[0] == pytest.approx(a)
    assert m(1.0 + period / 2)[0] == pytest.approx(0.0, abs=1e-12)
    assert m(1.0 + 0.75 * period)[0] == pytest.approx(-a)
    assert m(1.0 + 0.75 * period + 0.25)[0] == pytest.approx(-a)  # dwell 500 ms
    assert m(1.0 + 0.75 * period + 0.499)[0] == pytest.approx(-a)
    t_last = 1.0 + 0.75 * period + 0.5 + period / 8
    assert m(t_last)[0] == pytest.approx(-a * math.sin(math.pi / 4))
    assert m(1.0 + period + 0.5 + 1e-9)[0] == 0.0
    assert m(10.0)[0] == 0.0
    np.testing.assert_array_equal(m(2.0)[1], np.zeros(4))


def test_constant_and_registry_errors() -> None:
    m = make_manoeuvre("constant", delta=0.01, torque=50.0)
    d, tff = m.sample(np.linspace(0, 10, 5))
    np.testing.assert_array_equal(d, np.full(5, 0.01))
    np.testing.assert_array_equal(tff, np.full((5, 4), 50.0))
    with pytest.raises(ValueError, match="unknown manoeuvre 'nope'"):
        make_manoeuvre("nope")
    with pytest.raises(ValueError, match="bad arguments"):
        make_manoeuvre("constant", amplitude=3)
    with pytest.raises(ValueError, match="torque"):
        make_manoeuvre("constant", torque=[1, 2, 3])
    with pytest.raises(ValueError, match="torque"):
        make_manoeuvre("constant", torque="sport")


def _write(tmp_path: Path, text: str) -> Path:
    f = tmp_path / "m.csv"
    f.write_text(text)
    return f


def test_csv_interpolates(tmp_path: Path) -> None:
    f = _write(
        tmp_path,
        "# comment\nt,delta,tff_fl,tff_fr,tff_rl,tff_rr\n0,0,0,0,0,0\n1,0.02,100,50,0,-10\n"
        "3,0.0,100,50,0,-10\n",
    )
    m = make_manoeuvre("csv", path=f)
    assert isinstance(m, CsvManoeuvre)
    d, tff = m(0.5)
    assert d == pytest.approx(0.01)
    np.testing.assert_allclose(tff, [50, 25, 0, -5])
    assert m(2.0)[0] == pytest.approx(0.01)
    assert m(10.0)[0] == 0.0  # held beyond the last row
    np.testing.assert_allclose(m(10.0)[1], [100, 50, 0, -10])


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("time,delta,tff_fl,tff_fr,tff_rl,tff_rr\n0,0,0,0,0,0\n1,0,0,0,0,0\n", "bad header"),
        ("t,delta,tff_fl,tff_fr,tff_rl\n0,0,0,0,0\n1,0,0,0,0\n", "bad header"),
        ("t,delta,tff_fl,tff_fr,tff_rl,tff_rr\n0,0,0,0,0,0\n1,0,0,0,0\n", r"m\.csv:3: expected 6"),
        ("t,delta,tff_fl,tff_fr,tff_rl,tff_rr\n0,0,0,0,0,0\n1,nan,0,0,0,0\n", "'delta' is not fin"),
        ("t,delta,tff_fl,tff_fr,tff_rl,tff_rr\n0,0,0,0,0,0\n1,0,x,0,0,0\n", "'tff_fl' is not a n"),
        ("t,delta,tff_fl,tff_fr,tff_rl,tff_rr\n0,0,0,0,0,0\n2,0,0,0,0,0\n1,0,0,0,0,0\n", "increas"),
        ("t,delta,tff_fl,tff_fr,tff_rl,tff_rr\n0,0,0,0,0,0\n0,0,0,0,0,0\n", "increasing"),
        ("t,delta,tff_fl,tff_fr,tff_rl,tff_rr\n0,0,0,0,0,0\n", "at least 2"),
        ("", "empty file"),
    ],
)
def test_csv_errors(tmp_path: Path, text: str, pattern: str) -> None:
    f = _write(tmp_path, text)
    with pytest.raises(ValueError, match=pattern):
        make_manoeuvre("csv", path=f)


def test_csv_missing_file(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="nothere.csv"):
        make_manoeuvre("csv", path=tmp_path / "nothere.csv")


def test_scenarios() -> None:
    paper = SCENARIOS["paper"]
    assert (paper.mu, paper.v0_kmh, paper.duration) == (0.4, 100.0, 15.0)
    ood = SCENARIOS["ood"]
    assert (ood.mu, ood.v0_kmh, ood.duration) == (0.3, 80.0, 15.0)
    assert ood.v0 == pytest.approx(80 / 3.6)
    d, tff = ood.manoeuvre(5.0)
    assert math.degrees(d) == pytest.approx(3.125)  # 50° steering wheel / 16
    np.testing.assert_allclose(tff, [150.0] * 4)  # paper torque pulses
    assert make_scenario("paper", mu=0.7).mu == 0.7
    with pytest.raises(ValueError, match="mu"):
        make_scenario("paper", mu=2.0)
    with pytest.raises(ValueError, match="unknown scenario"):
        make_scenario("x")


def test_driver_only_completes_ood_case() -> None:
    """SPEC §4: without torque vectoring the car completes the out-of-distribution case."""
    res = simulate_open_loop(SCENARIOS["ood"])
    assert not res.terminated and res.t[-1] == pytest.approx(15.0)
    beta = np.abs(sideslip(res.x))
    assert 1.0 * DEG < beta.max() < BETA_MAX  # it does slide, but within the limit
