"""The domain guard: its box, the fallback to manual weights, and what it does on a manoeuvre the
policy never saw (with the shipped envelope policy and the envelope preset)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tv_bringup.cli import main as tv_main
from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_rl_tuner.domain_guard import GUARDED_INDEX, GuardedTuner, ObservationBox, calibrate_box
from tv_rl_tuner.evaluation.handling import Case, run_case, steering_calibration
from tv_rl_tuner.shipped import shipped_policy
from tv_rl_tuner.tuners import MANUAL_W_DF, ConstantTuner, DeployedPolicyTuner
from tv_sim.params import load_params


def test_box_bounds_margin_and_contains():
    obs = np.zeros((3, 9))
    obs[:, 0] = [-10.0, 0.0, 30.0]  # e_x spans 40 N
    obs[:, 6] = [0.1, 0.2, 0.3]  # r
    obs[:, 5] = [1e6, -1e6, 0.0]  # ψ is not guarded
    box = ObservationBox.of(obs, margin=0.25)
    assert box.low[0] == pytest.approx(-20.0) and box.high[0] == pytest.approx(40.0)
    assert box.low[5] == pytest.approx(0.05) and box.high[5] == pytest.approx(0.35)
    assert np.all(box.contains(obs))
    probe = np.zeros((4, 9))
    probe[:, 6] = 0.2
    probe[1, 0] = 41.0  # e_x above the widened box
    probe[2, 6] = 0.04  # r below it
    probe[3, 5] = 1e9  # ψ: outside the data, but not guarded
    assert box.contains(probe).tolist() == [True, False, False, True]
    nan = probe[:1].copy()
    nan[0, 1] = np.nan
    assert not box.contains(nan)[0]
    assert ObservationBox.from_dict(json.loads(json.dumps(box.to_dict()))) == box
    with pytest.raises(ValueError):
        ObservationBox.of(np.zeros((0, 9)))
    with pytest.raises(ValueError):
        ObservationBox((0.0,) * 6, (-1.0,) * 6)
    with pytest.raises(ValueError):
        ObservationBox.from_dict({"entries": ["e_x"], "low": [0.0], "high": [1.0]})


def test_guarded_tuner_falls_back_to_manual_outside_only():
    inner = ConstantTuner([40.0, 500.0, 900.0, 1000.0], name="DDPG")
    obs = np.zeros((2, 9))
    obs[1, 3] = 30.0
    box = ObservationBox.of(obs, margin=0.0)  # vx in [0, 30]
    guard = GuardedTuner(inner, box)
    probe = np.zeros((3, 9))
    probe[1, 3] = 31.0
    probe[2, 3] = 15.0
    w = guard.batch(probe)
    np.testing.assert_array_equal(w[0], inner.w_df)
    np.testing.assert_array_equal(w[1], MANUAL_W_DF)
    np.testing.assert_array_equal(w[2], inner.w_df)
    assert (guard.periods, guard.replaced) == (3, 1)
    assert guard.name == "DDPG" and not guard.constant


@pytest.fixture(scope="module")
def envelope_policy():
    cp = load_controller_params("envelope")
    policy = DeployedPolicyTuner.from_checkpoint(shipped_policy("envelope"))
    return cp, policy, calibrate_box(policy, cp, runs=40)


def test_calibrated_box_holds_the_training_distribution(envelope_policy):
    """Greedy runs of the policy on fresh draws of its training distribution stay inside the
    (widened) box nearly everywhere, so the guard leaves the trained behaviour alone."""
    cp, policy, box = envelope_policy
    guard = GuardedTuner(policy, box)
    loop = ClosedLoop(controller_params=cp)
    rng = np.random.default_rng(3)
    for mu, v0 in zip(rng.uniform(0.4, 0.6, 10), rng.uniform(80, 130, 10), strict=True):
        loop.run(mu, v0 / 3.6, "paper", w_df=lambda _j, o: guard(o))
    assert guard.replaced <= 0.02 * guard.periods
    # the box covers the calibration observations' speed range and is no wider than margin says
    vx = GUARDED_INDEX.index(3)
    assert box.low[vx] < 80 / 3.6 and box.high[vx] > 125 / 3.6 and box.high[vx] < 45.0


def test_guard_brings_an_unseen_manoeuvre_back_to_manual(envelope_policy):
    """Sine with dwell at μ 1 (the policy saw only the paper manoeuvre at μ 0.4–0.6): unguarded
    its max |e_x| is well above manual's; guarded, the steering periods run on manual weights
    and max |e_x| comes within 1 % of manual's."""
    cp, policy, box = envelope_policy
    vp = load_params("paper")
    a = steering_calibration(vp)["A_deg"]
    case = Case("sine_with_dwell", 1.0, 80.0, 4.0 * a, 4.0)
    loop = ClosedLoop(vp, cp)
    manual = run_case(case, "manual", loop, vp).metrics["max_abs_ex"]
    raw = run_case(case, "ddpg", loop, vp, policy).metrics["max_abs_ex"]
    guard = GuardedTuner(policy, box)
    guarded = run_case(case, "ddpg", loop, vp, guard).metrics["max_abs_ex"]
    assert raw > 1.5 * manual
    assert guard.replaced > 0
    assert guarded <= 1.01 * manual


def test_tv_handling_guard_needs_a_policy(capsys):
    assert tv_main(["handling", "--fast", "--guard"]) == 2
    assert "--guard needs --policy" in capsys.readouterr().err
