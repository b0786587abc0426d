"""The domain guard: its boxes and their file, the fallback to manual weights in the tuner (agent
periods) and in the controller (from a control step outside the box to the end of its period),
and what it does on manoeuvres the policy never saw (with the shipped envelope policy and the
envelope preset)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tv_bringup.cli import main as tv_main
from tv_controller.closed_loop import ClosedLoop
from tv_controller.controller import TorqueVectoringController
from tv_controller.observation_box import (
    MAX_HOLD,
    STEP_BOX_ENTRIES,
    STEP_ENTRIES,
    InPeriodGuard,
    check_hold,
    load_step_box,
)
from tv_controller.params import load_controller_params
from tv_controller.scenario import sample_driver_inputs
from tv_controller.trace import T_TORQUE, T_WDF
from tv_rl_tuner.domain_guard import (
    DEFAULT_STEER_BOX,
    GUARDED_INDEX,
    GuardBoxes,
    GuardedTuner,
    ObservationBox,
    calibrate_boxes,
    calibrate_for_policy,
    default_hold,
    guard_path,
    step_values,
    training_distribution,
)
from tv_rl_tuner.evaluation.handling import Case, run_case, steering_calibration
from tv_rl_tuner.shipped import shipped_policy
from tv_rl_tuner.tuners import MANUAL_W_DF, ConstantTuner, DeployedPolicyTuner
from tv_sim.integrate import advance_nb
from tv_sim.manoeuvres import make_manoeuvre
from tv_sim.params import load_params
from tv_sim.vehicle import S_R, S_TACT, S_VX, S_VY, initial_state, tyre_forces_nb


def tiny_run(out, *flags: str) -> int:
    """``tv train`` for two 1 s episodes into ``out`` with ``flags``: a real policy file and its
    record, in about a second."""
    return tv_main(["train", "--episodes", "2", "--duration", "1", "--out", str(out), "--quiet",
                    *flags])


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
    return cp, policy, calibrate_boxes(policy, cp, runs=40)


def _guarded_step_by_step(loop, vp, cp, box, manoeuvre, mu, v0, w_policy, n, hold=0):
    """The controller node's way: `TorqueVectoringController.step(choose=InPeriodGuard.choose)`
    and the plant stepped in Python. Returns (torques, weights, per step whether its values lie
    outside ``box`` (`ObservationBox.contains_step`, δ's rate by np.diff), the guard)."""
    delta_seq, tff_seq = sample_driver_inputs(manoeuvre, n, loop.dt_control)
    rate = np.concatenate([[0.0], np.diff(delta_seq[:n]) / loop.dt_control])
    ctrl = TorqueVectoringController(vp, cp, dt_control=loop.dt_control)
    guard = InPeriodGuard(box, cp.w_df_manual_array, loop.steps_per_agent, loop.dt_control,
                          hold)
    x, fx, fy, p = initial_state(v0), np.empty(4), np.empty(4), vp.as_array()
    torques, weights, outside = np.empty((n, 4)), np.empty((n, 4)), np.zeros(n, bool)
    for k in range(n):
        d = float(delta_seq[k])
        tyre_forces_nb(x, d, mu, p, fx, fy)
        vx, vy, r = x[S_VX], x[S_VY], x[S_R]
        out = ctrl.step(d, tff_seq[k], vx, vy, r, fx, fy, x[S_TACT:S_TACT + 4], w_policy,
                        choose=lambda e, m, w, k=k, vx=vx, vy=vy, r=r, d=d:
                        guard.choose(k, w, e, vx, vy, r, m, d))
        outside[k] = not box.contains_step(out.error, vx, vy, r, out.mu_hat, d, rate[k])
        torques[k], weights[k] = out.torque, out.w_df
        advance_nb(x, d, out.torque, mu, p, loop.dt_physics, loop.n_sub)
    return torques, weights, outside, guard


def _assert_fallback_from_first_step_outside(weights, outside, fallback, n_per, hold=0):
    """The rule: manual from the first step outside to the end of that period, the policy's
    weights before; with a hold, manual throughout any period one of whose ``hold`` periods
    before had a step outside."""
    n = len(weights)
    on_fallback = np.all(weights == fallback, axis=1)
    periods = -(-n // n_per)
    tripped = [outside[j * n_per:(j + 1) * n_per].any() for j in range(periods)]
    for j in range(periods):
        sl = slice(j * n_per, min((j + 1) * n_per, n))
        first = np.flatnonzero(outside[sl])
        expect = np.zeros(sl.stop - sl.start, bool)
        if any(tripped[max(j - hold, 0):j]):
            expect[:] = True
        elif len(first):
            expect[first[0]:] = True
        assert on_fallback[sl].tolist() == expect.tolist(), f"period {j}"
    assert not on_fallback[:n_per].all() and on_fallback.any()


def _kernel_equals_step_by_step(loop, vp, cp, box, manoeuvre, w_policy, hold=0, mu=0.8,
                                duration=3.0):
    """``loop`` behind ``box`` (and ``hold``) on ``manoeuvre`` (μ ``mu``, 25 m/s, ``duration``
    s) against `_guarded_step_by_step`: the same torques and weights bit for bit, some steps
    replaced, and the fallback from the first step outside to its period's end (and the held
    periods after it). Returns (the kernel's trace, per step whether it lies outside ``box``)."""
    loop.set_in_period_guard(box, hold=hold)
    ref, _ = loop.run(mu, 25.0, manoeuvre, w_df=w_policy, duration=duration)
    torques, weights, outside, guard = _guarded_step_by_step(
        loop, vp, cp, box, manoeuvre, mu, 25.0, w_policy, len(ref.data), hold)
    np.testing.assert_array_equal(torques, ref.data[:, T_TORQUE:T_TORQUE + 4])
    np.testing.assert_array_equal(weights, ref.data[:, T_WDF:T_WDF + 4])
    assert loop.guard_steps == guard.steps_replaced > 0
    _assert_fallback_from_first_step_outside(weights, outside, cp.w_df_manual_array,
                                             loop.steps_per_agent, hold)
    return ref, outside


def test_in_period_guard_kernel_equals_the_controller_driven_step_by_step():
    """`ClosedLoop.set_in_period_guard` (numba kernel) against the controller node's way: a
    Python loop calling `TorqueVectoringController.step(choose=InPeriodGuard.choose)` and the
    plant step by step. A box around a gentle sine leaves the steering step of a harsher one
    outside: both give the same trace bit for bit, the fallback starts at the first step outside
    and holds to the end of its period only, and a box that holds everything changes nothing."""
    cp = load_controller_params("envelope")
    vp = load_params("paper")
    loop = ClosedLoop(vp, cp)
    gentle, _ = loop.run(0.8, 25.0, make_manoeuvre("sine_with_dwell", amplitude_deg=20.0),
                         w_df=[300.0] * 4, duration=3.0)
    box = ObservationBox.of_values(step_values(gentle), STEP_ENTRIES)
    harsh = make_manoeuvre("sine_with_dwell", amplitude_deg=60.0)
    w_policy = np.array([300.0, 600.0, 900.0, 1000.0])
    ref, _ = _kernel_equals_step_by_step(loop, vp, cp, box, harsh, w_policy)
    # a box holding everything: bit for bit the unguarded run
    loop.set_in_period_guard(ObservationBox((-1e9,) * 7, (1e9,) * 7, STEP_ENTRIES))
    wide, _ = loop.run(0.8, 25.0, harsh, w_df=w_policy, duration=3.0)
    loop.set_in_period_guard(None)
    plain, _ = loop.run(0.8, 25.0, harsh, w_df=w_policy, duration=3.0)
    np.testing.assert_array_equal(wide.data, plain.data)
    assert not np.array_equal(plain.data, ref.data)


@pytest.mark.parametrize("hold", [1, 2])
def test_guard_hold_keeps_manual_for_the_periods_after_a_trip(hold):
    """With a hold of H agent periods, every period after one with a step outside the box runs
    on manual throughout, for H periods (a trip in a held period starts them again): the kernel
    in one call (a constant W_df), the kernel period by period (its latch carried between the
    calls) and the node's step-by-step `InPeriodGuard` give the same trace bit for bit, the
    rule checked per step against the steps outside; and the hold puts periods on manual that
    have no step outside, which the guard without it leaves to the policy."""
    cp = load_controller_params("envelope")
    vp = load_params("paper")
    loop = ClosedLoop(vp, cp)
    harsh = make_manoeuvre("sine_with_dwell", amplitude_deg=40.0)
    w_policy = np.array([300.0, 600.0, 900.0, 1000.0])
    own, _ = loop.run(0.8, 25.0, harsh, w_df=w_policy, duration=6.0)
    # the run's own box with half its e_x span: the sine's peaks trip it, the dwell's end not
    own_box = ObservationBox.of_values(step_values(own), STEP_ENTRIES)
    box = ObservationBox((own_box.low[0] / 2, *own_box.low[1:]),
                         (own_box.high[0] / 2, *own_box.high[1:]), STEP_ENTRIES)
    ref, outside = _kernel_equals_step_by_step(loop, vp, cp, box, harsh, w_policy, hold,
                                               duration=6.0)
    held_steps = loop.guard_steps
    per_period, _ = loop.run(0.8, 25.0, harsh, w_df=np.tile(w_policy, (100, 1)), duration=6.0)
    np.testing.assert_array_equal(per_period.data, ref.data)
    n_per = loop.steps_per_agent
    tripped = [outside[j * n_per:(j + 1) * n_per].any() for j in range(len(outside) // n_per)]
    assert any(tripped[j - 1] and not tripped[j] for j in range(1, len(tripped)))
    loop.set_in_period_guard(box)
    loop.run(0.8, 25.0, harsh, w_df=w_policy, duration=6.0)
    assert held_steps > loop.guard_steps


def test_in_period_guard_hold_counts_periods_it_did_not_see():
    """The node's latch over a gap (a state not received): a trip in period 0 holds periods 1
    and 2 with a hold of 2, so a step in period 2 gets manual, one in period 3 the policy's;
    without a hold period 1 is the policy's. A hold outside [0, MAX_HOLD] or not an integer is
    refused."""
    box = ObservationBox((-1.0,) * 7, (1.0,) * 7, STEP_ENTRIES)
    manual, w = np.full(4, 300.0), np.full(4, 40.0)

    def run(hold, steps):
        guard = InPeriodGuard(box, manual, 5, 0.01, hold)
        guard.choose(0, w, np.zeros(3), 5.0, 0.0, 0.0, 0.5)  # vx 5 > 1: trips period 0
        return [guard.choose(k, w, np.zeros(3), 0.0, 0.0, 0.0, 0.5)[0] for k in steps]

    assert run(2, [10, 11]) == [300.0, 300.0]
    assert run(2, [15]) == [40.0]
    assert run(2, [5, 10, 15]) == [300.0, 300.0, 40.0]
    assert run(0, [5]) == [40.0]
    for bad in (-1, 1.5, True, MAX_HOLD + 1, "1"):
        with pytest.raises(ValueError, match="hold"):
            check_hold(bad)


@pytest.mark.parametrize("steer_box", ["angle", "angle_rate"])
def test_steering_bounds_trip_the_guard_where_errors_and_state_stay_inside(steer_box):
    """A controller box whose error, state and μ̂ bounds hold every step of a sine with dwell
    (its own run's) but whose steering bounds are a gentler sine's: the guard trips on the
    driver's δ (and, with ``angle_rate``, its rate, a backward difference) alone — the kernel
    and the node's step-by-step way bit for bit, manual from the first step whose δ or rate
    leave the bounds (computed here from the manoeuvre's own δ) to the period's end; the rate
    bound trips earlier than the angle's."""
    cp = load_controller_params("envelope")
    vp = load_params("paper")
    loop = ClosedLoop(vp, cp)
    man = make_manoeuvre("sine_with_dwell", amplitude_deg=40.0)
    w_policy = np.array([300.0, 600.0, 900.0, 1000.0])
    entries = STEP_BOX_ENTRIES[steer_box]
    own, _ = loop.run(0.8, 25.0, man, w_df=w_policy, duration=3.0)
    gentle, _ = loop.run(0.8, 25.0, make_manoeuvre("sine_with_dwell", amplitude_deg=20.0),
                         w_df=[300.0] * 4, duration=3.0)
    own_box = ObservationBox.of_values(step_values(own, entries, loop.dt_control), entries)
    gentle_box = ObservationBox.of_values(step_values(gentle, entries, loop.dt_control), entries)
    box = ObservationBox((*own_box.low[:7], *gentle_box.low[7:]),
                         (*own_box.high[:7], *gentle_box.high[7:]), entries)
    _, outside = _kernel_equals_step_by_step(loop, vp, cp, box, man, w_policy)
    # the first step outside is the first at which the steering leaves the gentle sine's bounds
    delta = own.delta
    rate = np.concatenate([[0.0], np.diff(delta) / loop.dt_control])
    steer_out = (delta < gentle_box.low[7]) | (delta > gentle_box.high[7])
    if steer_box == "angle_rate":
        steer_out |= (rate < gentle_box.low[8]) | (rate > gentle_box.high[8])
    first = int(np.flatnonzero(steer_out)[0])
    assert int(np.flatnonzero(outside)[0]) == first
    angle_only = np.flatnonzero((delta < gentle_box.low[7]) | (delta > gentle_box.high[7]))[0]
    assert first < angle_only if steer_box == "angle_rate" else first == angle_only


def test_guard_file_round_trip_and_bad_files(tmp_path):
    lo, hi = (-1.0, -2.0, -3.0, 10.0, -1.0, -0.2), (1.0, 2.0, 3.0, 40.0, 1.0, 0.2)
    boxes = GuardBoxes(ObservationBox(lo, hi),
                       ObservationBox((*lo, 0.3), (*(2 * v for v in hi), 1.1), STEP_ENTRIES),
                       controller_params="envelope")
    path = guard_path(tmp_path / "policy.pt")
    assert path.name == "policy.guard.json"
    boxes.save(path)
    assert GuardBoxes.load(path) == boxes
    assert load_step_box(path) == (boxes.step, 0)  # the controller's reader (no tv_rl_tuner)
    assert "hold" not in json.loads(path.read_text())  # files from before the hold: unchanged
    held = boxes.with_hold(2)
    held.save(path)
    assert json.loads(path.read_text())["hold"] == 2
    assert GuardBoxes.load(path) == held and load_step_box(path) == (boxes.step, 2)
    assert not list(tmp_path.glob("*.tmp"))
    with pytest.raises(ValueError, match="not found"):
        GuardBoxes.load(tmp_path / "none.guard.json")
    bad = tmp_path / "bad.guard.json"
    for text in ("{", json.dumps({"format": "other"}),
                 json.dumps({**boxes.to_dict(), "step": {"entries": ["e_x"]}}),
                 json.dumps({**boxes.to_dict(), "hold": -1})):
        bad.write_text(text)
        with pytest.raises(ValueError, match="bad.guard.json"):
            GuardBoxes.load(bad)
        with pytest.raises(ValueError, match="bad.guard.json"):
            load_step_box(bad)


def test_calibrated_box_holds_the_training_distribution(envelope_policy):
    """Greedy runs of the policy on fresh draws of its training distribution stay inside the
    (widened) box nearly everywhere, so the guard leaves the trained behaviour alone."""
    cp, policy, boxes = envelope_policy
    box = boxes.period
    guard = GuardedTuner(policy, box)
    loop = ClosedLoop(controller_params=cp)
    loop.set_in_period_guard(boxes.step)
    rng = np.random.default_rng(3)
    steps = total = 0
    for mu, v0 in zip(rng.uniform(0.4, 0.6, 10), rng.uniform(80, 130, 10), strict=True):
        trace, _ = loop.run(mu, v0 / 3.6, "paper", w_df=lambda _j, o: guard(o))
        steps, total = steps + loop.guard_steps, total + len(trace.data)
    assert guard.replaced <= 0.02 * guard.periods
    assert steps <= 0.02 * total
    # the box covers the calibration observations' speed range and is no wider than margin says
    vx = GUARDED_INDEX.index(3)
    assert box.low[vx] < 80 / 3.6 and box.high[vx] > 125 / 3.6 and box.high[vx] < 45.0


def test_boxes_calibrated_on_standard_inputs_hold_those_runs(tmp_path):
    """``calibrate_boxes(inputs="standard")``: the boxes of what the policy meets on standard
    inputs hold every agent period of those same runs (margin 0), differ from the boxes of the
    same runs on tyre forces (the observation of the standard inputs is not the same), say so,
    and round-trip through their own file name."""
    from tv_common.units import kmh_to_mps
    from tv_controller.standard_loop import StandardInputLoop
    from tv_rl_tuner.domain_guard import CALIBRATION_SEED
    from tv_rl_tuner.env.environment import MU_RANGE, V0_KMH_RANGE
    from tv_rl_tuner.training.returns import evaluation_conditions
    from tv_rl_tuner.tuners import schedule

    cp = load_controller_params("paper")
    policy = DeployedPolicyTuner.from_checkpoint(shipped_policy("paper"))
    standard = calibrate_boxes(policy, cp, margin=0.0, runs=3, inputs="standard")
    tyre = calibrate_boxes(policy, cp, margin=0.0, runs=3)
    assert not np.array_equal(standard.period.low, tyre.period.low)
    assert (standard.inputs, tyre.inputs) == ("standard", "vehicle_state")
    path = guard_path(tmp_path / "p.pt", "standard")
    assert path.name == "p.standard.guard.json" and guard_path(path).name != path.name
    standard.save(path)
    assert GuardBoxes.load(path) == standard
    with pytest.raises(ValueError, match="inputs must be one of"):
        guard_path(path, "imu")
    guard = GuardedTuner(policy, standard.period)
    loop = StandardInputLoop(controller_params=cp)
    for mu, v0 in evaluation_conditions(3, CALIBRATION_SEED, MU_RANGE, V0_KMH_RANGE):
        loop.run(mu, kmh_to_mps(v0), "paper", w_df=schedule(guard))
    assert guard.periods > 0 and guard.replaced == 0


def test_guard_brings_unseen_manoeuvres_back_to_manual(envelope_policy):
    """Sine with dwell at μ 1 and a step steer at μ 0.5 (the policy saw only the paper manoeuvre
    at μ 0.4–0.6): unguarded their max |e_x| is well above manual's. The tuner's half alone
    brings the sine within 1 % of manual but not the step steer, which starts inside an agent
    period whose observation was inside the box; with the controller's half both come back to
    manual's max |e_x|."""
    cp, policy, boxes = envelope_policy
    vp = load_params("paper")
    cal = steering_calibration(vp)
    loop = ClosedLoop(vp, cp)
    both = ClosedLoop(vp, cp)
    both.set_in_period_guard(boxes.step)
    for case, period_alone_ok in ((Case("sine_with_dwell", 1.0, 80.0, 4.0 * cal["A_deg"], 4.0),
                                   True),
                                  (Case("step_steer", 0.5, 100.0, cal["step_deg"]), False)):
        manual = run_case(case, "manual", loop, vp).metrics["max_abs_ex"]
        raw = run_case(case, "ddpg", loop, vp, policy).metrics["max_abs_ex"]
        guard = GuardedTuner(policy, boxes.period)
        period = run_case(case, "ddpg", loop, vp, guard).metrics["max_abs_ex"]
        full = run_case(case, "ddpg", both, vp, GuardedTuner(policy, boxes.period))
        assert raw > 1.5 * manual, case.key
        assert (period <= 1.01 * manual) == period_alone_ok, (case.key, period / manual)
        assert both.guard_steps > 0
        assert full.metrics["max_abs_ex"] <= manual * (1 + 1e-9), case.key


def test_friction_estimate_in_the_box_catches_a_road_never_trained_on(envelope_policy):
    """The out-of-distribution case (μ 0.3, 80 km/h, 50° step; trained on μ 0.4–0.6): the car
    drives inside the error/state boxes for seconds on the policy's weights, which build up a
    correction the later step then starts from; without μ̂ in the controller's box max |e_x|
    stays well above manual's, with it (μ̂ 0.30 against a box from 0.34) the run is manual's."""
    cp, policy, boxes = envelope_policy
    vp = load_params("paper")
    case = Case("ood", 0.3, 80.0)
    loop = ClosedLoop(vp, cp)
    manual = run_case(case, "manual", loop, vp).metrics["max_abs_ex"]
    step = ObservationBox(boxes.step.low[:7], boxes.step.high[:7], STEP_ENTRIES)  # no steering
    no_mu = ObservationBox(step.low[:6], step.high[:6])
    results = {}
    for name, box in (("without", no_mu), ("with", step)):
        loop.set_in_period_guard(box)
        results[name] = run_case(case, "ddpg", loop, vp,
                                 GuardedTuner(policy, boxes.period)).metrics["max_abs_ex"]
    assert step.entries[-1] == "mu_hat" and step.low[-1] > 0.3
    assert results["without"] > 1.2 * manual
    assert results["with"] <= manual * (1 + 1e-9)


def test_tv_guard_writes_the_file_tv_handling_reads(tmp_path, capsys):
    policy = tmp_path / "p.pt"
    policy.write_bytes(shipped_policy("envelope").read_bytes())
    assert tv_main(["guard", str(policy), "--runs", "5"]) == 0
    boxes = GuardBoxes.load(guard_path(policy))
    assert boxes.runs == 5 and boxes.controller_params == "envelope"
    assert "wrote" in capsys.readouterr().err
    assert tv_main(["handling", "--fast", "--policy", str(policy), "--guard",
                    "--json", str(tmp_path / "h.json")]) == 0
    err = capsys.readouterr().err
    assert "calibrating" not in err  # it used the file
    rows = json.loads((tmp_path / "h.json").read_text())["rows"]
    # the envelope preset runs its policy behind the sideslip shield by default
    assert {r["variant"] for r in rows} >= {"ddpg_guarded_shielded", "envelope"}
    # a policy trained on a narrow range: its record gives the preset and the distribution
    run = tmp_path / "run"
    assert tiny_run(run, "--mu-range", "0.55,0.6", "--v0-range", "120,130") == 0
    assert tv_main(["guard", str(run / "policy.pt"), "--runs", "5", "--margin", "0"]) == 0
    narrow = GuardBoxes.load(run / "policy.guard.json")
    vx, mu_hat = GUARDED_INDEX.index(3), STEP_ENTRIES.index("mu_hat")
    assert narrow.period.low[vx] > 25.0 > boxes.period.low[vx]  # m/s: starts at 120-130 km/h
    assert narrow.step.low[mu_hat] > 0.5 > boxes.step.low[mu_hat]


def test_default_controller_box_bounds_the_training_manoeuvres_steering(envelope_policy,
                                                                        tmp_path, capsys):
    """The default box (`DEFAULT_STEER_BOX`) bounds the driver's δ and its rate by what the
    paper manoeuvre (δ = 1° sin(2π 0.2 Hz t)) gives, widened by the margin 0.1 of the span
    on each side: ±1.2° and ±1.2 × 2π 0.2 Hz × 1° per s. ``tv guard --steer-box none`` writes the
    box without them, which the controller reads as before."""
    from tv_bringup.arguments import STEER_BOXES

    _, _, boxes = envelope_policy
    step = boxes.step
    assert step.entries == STEP_BOX_ENTRIES[DEFAULT_STEER_BOX] == (*STEP_ENTRIES, "delta",
                                                                     "delta_rate")
    a = np.radians(1.0)
    assert step.low[7] == pytest.approx(-1.2 * a, rel=1e-9)
    assert step.high[7] == pytest.approx(1.2 * a, rel=1e-9)
    assert step.high[8] == pytest.approx(1.2 * a * 2 * np.pi * 0.2, rel=1e-3)
    assert step.low[8] == pytest.approx(-step.high[8], rel=1e-3)
    assert set(STEER_BOXES) == set(STEP_BOX_ENTRIES)
    policy = tmp_path / "p.pt"
    policy.write_bytes(shipped_policy("envelope").read_bytes())
    assert tv_main(["guard", str(policy), "--runs", "3", "--steer-box", "none"]) == 0
    assert load_step_box(guard_path(policy))[0].entries == STEP_ENTRIES
    assert tv_main(["guard", str(policy), "--runs", "3"]) == 0
    assert load_step_box(guard_path(policy))[0].entries == STEP_BOX_ENTRIES["angle_rate"]
    # the hold: the preset's by default (envelope 1, paper 0), --hold N otherwise
    assert GuardBoxes.load(guard_path(policy)).hold == default_hold("envelope") == 1
    assert tv_main(["guard", str(policy), "--runs", "3", "--hold", "3"]) == 0
    assert load_step_box(guard_path(policy)) == (GuardBoxes.load(guard_path(policy)).step, 3)
    assert tv_main(["guard", str(policy), "--runs", "3", "--controller-params", "paper"]) == 0
    assert GuardBoxes.load(guard_path(policy)).hold == default_hold("paper") == 0
    capsys.readouterr()


def test_input_names_are_the_nodes():
    """The guard's inputs and the CLI's ``--inputs`` are the nodes' ``inputs`` parameter values."""
    from tv_bringup.arguments import INPUTS
    from tv_controller.standard_inputs import INPUTS as NODE_INPUTS
    from tv_rl_tuner.domain_guard import GUARD_INPUTS

    assert INPUTS == NODE_INPUTS == GUARD_INPUTS


def test_standard_input_guard_file_is_made_by_tv_guard_and_preferred_on_standard_inputs(
        tmp_path, capsys):
    """``tv guard --inputs standard`` writes ``POLICY.standard.guard.json``; ``tv launch
    --inputs standard --domain-guard`` gives the nodes that file when there is one and the
    tyre-force file otherwise (saying so), ``--inputs vehicle_state`` always the tyre-force one."""
    from argparse import Namespace

    from tv_bringup.commands.launch import _check_guard_file
    from tv_bringup.supervisor import domain_guard_file

    policy = tmp_path / "p.pt"
    policy.write_bytes(shipped_policy("paper").read_bytes())
    args = Namespace(policy=policy, controller_params="paper", inputs="standard")
    tyre_args = Namespace(policy=policy, controller_params="paper", inputs="vehicle_state")
    assert tv_main(["guard", str(policy), "--controller-params", "paper", "--runs", "3"]) == 0
    assert domain_guard_file(args) == guard_path(policy)  # no standard file yet
    capsys.readouterr()
    assert _check_guard_file(args, policy) is None
    assert "calibrated on vehicle_state" in capsys.readouterr().err
    assert tv_main(["guard", str(policy), "--controller-params", "paper", "--runs", "3",
                    "--inputs", "standard"]) == 0
    standard = guard_path(policy, "standard")
    assert standard.is_file() and GuardBoxes.load(standard).inputs == "standard"
    assert GuardBoxes.load(guard_path(policy)).inputs == "vehicle_state"
    assert domain_guard_file(args) == standard
    assert domain_guard_file(tyre_args) == guard_path(policy)
    capsys.readouterr()
    assert _check_guard_file(args, policy) is None
    assert "calibrated on" not in capsys.readouterr().err


def test_tv_handling_guard_needs_a_policy(capsys):
    assert tv_main(["handling", "--fast", "--guard"]) == 2
    assert "--guard needs --policy" in capsys.readouterr().err


def test_tv_train_guard_writes_what_tv_guard_writes(tmp_path):
    """``tv train --guard``: the run folder gets ``policy.guard.json``, byte for byte the file
    ``tv guard`` makes of the same policy (same runs, margin, training distribution, preset)."""
    out = tmp_path / "run"
    assert tiny_run(out, "--mu-range", "0.5,0.6", "--guard") == 0
    written = out / "policy.guard.json"
    boxes = GuardBoxes.load(written)
    assert boxes.made_for("envelope") and boxes.runs == 200
    assert tv_main(["guard", str(out / "policy.pt"), "--out", str(tmp_path / "g.json")]) == 0
    assert written.read_bytes() == (tmp_path / "g.json").read_bytes()


def test_guard_calibrated_on_the_fly_uses_the_runs_training_distribution(tmp_path):
    """``tv handling --guard`` without a guard file calibrates as ``tv guard`` would: on the
    training distribution of the run (a narrow one here), not on the paper's."""
    from tv_bringup.arguments import guard_boxes, load_policy

    run = tmp_path / "run"
    assert tiny_run(run, "--mu-range", "0.55,0.6", "--v0-range", "120,130") == 0
    cp = load_controller_params("envelope")
    policy = load_policy(run / "policy.pt", cp)
    on_the_fly = guard_boxes(run / "policy.pt", policy, cp, "envelope")
    assert tv_main(["guard", str(run / "policy.pt")]) == 0
    assert on_the_fly.to_dict() == GuardBoxes.load(run / "policy.guard.json").to_dict()
    paper_range = calibrate_boxes(policy, cp, preset_name="envelope")
    assert on_the_fly.step.to_dict() != paper_range.step.to_dict()


def test_training_distribution_travels_with_the_policy_file(tmp_path):
    """A copied policy (a shipped one has no run folder) keeps its training distribution: it is
    read from the checkpoint's own record, and the run's config.json is only the fallback of a
    checkpoint without one (an unreadable policy file counts as one: its loader says what is
    wrong with it)."""
    run = tmp_path / "run"
    assert tiny_run(run, "--controller-params", "paper", "--mu-range", "0.4,0.7") == 0
    copy = tmp_path / "p.pt"
    copy.write_bytes((run / "policy.pt").read_bytes())
    assert training_distribution(copy) == {"controller_params": "paper", "mu_range": [0.4, 0.7],
                                           "v0_kmh_range": [80.0, 130.0]}
    (tmp_path / "config.json").write_text(json.dumps({"controller_params": "envelope", "env": {
        "mu_range": [0.55, 0.6]}}))
    assert training_distribution(copy)["mu_range"] == [0.4, 0.7]
    assert training_distribution(tmp_path / "none.pt") == {
        "controller_params": "envelope", "mu_range": [0.55, 0.6], "v0_kmh_range": None}
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    assert training_distribution(tmp_path / "bad.pt")["mu_range"] == [0.55, 0.6]


@pytest.mark.parametrize("preset", ["paper", "envelope"])
def test_shipped_guard_files_are_what_tv_guard_makes_of_the_shipped_policy(tmp_path, preset):
    """The shipped ``ddpg_<preset>.guard.json`` is what `calibrate_for_policy` (``tv guard``)
    gives for the shipped policy today, on its own training distribution: the boxes that
    studies calibrate in-process are the ones the nodes load. To 1e-4 relative: a file made on
    another CPU rounds the closed loop's last bits differently (docs/results.md, "Training");
    another range moves the bounds by percents (session 17's paper policy, trained on μ
    U[0.4, 0.7]: up to 13 % against the paper's U[0.4, 0.6])."""
    path = shipped_policy(preset)
    cp = load_controller_params(preset)
    boxes = calibrate_for_policy(path, DeployedPolicyTuner.from_checkpoint(path), cp, preset)
    boxes.save(tmp_path / "g.json")
    made, shipped = (GuardBoxes.load(p).to_dict() for p in (tmp_path / "g.json", guard_path(path)))
    for half in ("period", "step"):
        assert made[half]["entries"] == shipped[half]["entries"]
        for side in ("low", "high"):
            np.testing.assert_allclose(made[half][side], shipped[half][side], rtol=1e-4)
    assert {k: v for k, v in made.items() if k not in ("period", "step")} == {
        k: v for k, v in shipped.items() if k not in ("period", "step")}


@pytest.mark.parametrize("half", ["period", "step"])
def test_guard_as_deployed_falls_back_to_the_loops_preset_manual(half: str):
    """`guard_as_deployed` arms both halves with the manual W_df of the loop's preset (not the
    package default): with a preset whose manual W_df is 250 and a box that every observation
    (``period``) or every control step (``step``) leaves, the whole run runs on 250, where the
    tuner alone gives 1000."""
    from tv_common.units import kmh_to_mps
    from tv_rl_tuner.domain_guard import guard_as_deployed
    from tv_rl_tuner.tuners import schedule

    cp = load_controller_params("paper").replace(w_df_manual=(250.0,) * 4)
    loop = ClosedLoop(controller_params=cp)
    n_period, n_step = len(GUARDED_INDEX), len(STEP_ENTRIES)
    inside = {"period": ObservationBox((-1e12,) * n_period, (1e12,) * n_period),
              "step": ObservationBox((-1e12,) * n_step, (1e12,) * n_step, STEP_ENTRIES)}
    outside = {"period": ObservationBox((1e11,) * n_period, (1e12,) * n_period),
               "step": ObservationBox((1e11,) * n_step, (1e12,) * n_step, STEP_ENTRIES)}
    boxes = GuardBoxes(**{h: (outside if h == half else inside)[h] for h in ("period", "step")})
    inner = ConstantTuner([1000.0] * 4, name="DDPG")
    guard = guard_as_deployed(loop, inner, boxes)
    trace, _ = loop.run(0.5, kmh_to_mps(100.0), "paper", w_df=schedule(guard))
    w = trace.data[:, T_WDF:T_WDF + 4]
    np.testing.assert_array_equal(w, 250.0)
    assert guard.replaced == (guard.periods if half == "period" else 0) and guard.periods > 0
    loop.set_in_period_guard(None)
    alone, _ = loop.run(0.5, kmh_to_mps(100.0), "paper", w_df=schedule(inner))
    np.testing.assert_array_equal(alone.data[:, T_WDF:T_WDF + 4], 1000.0)
