"""What the standard inputs cost, on the paper's 14 conditions with manual and policy weights.

With the paper reproduction policy (``ddpg_default.pt``, pinned: the preset's shipped policy may
change). `StandardInputLoop` (the graph on odometry + IMU, equal to it bit for bit:
tests/graph/test_standard_inputs.py) against `ClosedLoop` (the graph on tyre forces, equal to it
bit for bit: tests/graph/test_lockstep_equivalence.py): max |e_x| and max |β| within 5 %, the
same termination.

Three policy runs miss 5 % (measured, docs/design.md "Standard inputs"): there the DDPG policy's
weights flip with small changes of its observation (at μ 0.4, 120 km/h a 0.1 % change of W_df
alone moves max |e_x| of the tyre-force loop by 40 %), and the yaw acceleration measured from
yaw rates cannot see the steering step the plant applies at the sample (even the exact
left-hand ṙ misses by 8–13 % there). They are strict xfails: if they start to pass, the
documentation is out of date.

The recommended configuration — what ``tv launch --inputs standard --weights policy`` runs by
default: preset ``envelope`` with its shipped policy behind the sideslip shield — meets 5 % in
every run on the paper's 14 conditions (SPEC §7: the 14 table cells, 13 distinct, manual and
policy: 26 runs, all within 1.1 %); the misses are the out-of-distribution case that SPEC §7
adds to them ("plus the out-of-distribution case"), with manual weights (max |e_x| +11.3 %:
decided in the step steer, where the wheel torques ring at ~25 Hz, beyond what 100 Hz yaw-rate
samples resolve) and with the policy (−7.3 %: the shield keeps the policy's W_df in one period
more on standard inputs, 19 vetoes against 20 — its decision compares two predicted peaks, and
the two inputs start the model from slightly different states), strict xfails too: 26 of 28 with
it. The ``paper`` preset (no shield) with its shipped (``relative``-objective) policy: 28 of 28
with the policy shipped until session 12; 26 of 28 with the ones since (they read the driver's
inputs): session 13's missed at μ 0.4, 120 and 130 km/h, session 14's at μ 0.4, 70 and 80 km/h,
below its training speeds, where its weights flip with small changes of the observation as the
reproduction policy's do (docs/design.md); today's (session 19) at μ 0.4 / 100 km/h (+6.4 %,
still far below manual) and in the OOD case (+11.1 %, spinning on both inputs as manual does),
strict xfails.
"""

from __future__ import annotations

import pytest

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_controller.sideslip_shield import shield_by_default
from tv_controller.standard_loop import StandardInputLoop
from tv_rl_tuner.evaluation.evaluate import make_grid
from tv_rl_tuner.shipped import PAPER_REPRODUCTION_POLICY, shipped_policy
from tv_rl_tuner.tuners import DeployedPolicyTuner
from tv_rl_tuner.tuners import schedule as tuner_schedule

KNOWN_MISSES = {("paper", 0.4, 120.0, "policy"), ("paper", 0.4, 130.0, "policy"),
                ("ood", 0.3, 80.0, "policy")}
KNOWN_MISSES_RECOMMENDED = {("ood", 0.3, 80.0, "manual"), ("ood", 0.3, 80.0, "policy")}
KNOWN_MISSES_PAPER_PRESET = {("paper", 0.4, 100.0, "policy"), ("ood", 0.3, 80.0, "policy")}


def _cases(known: set[tuple], reason: str) -> list[object]:
    out = []
    for cond in make_grid("paper").conditions():
        for weights in ("manual", "policy"):
            key = (cond.scenario, cond.mu, cond.v0_kmh, weights)
            marks = [pytest.mark.xfail(strict=True, reason=reason)] if key in known else []
            out.append(pytest.param(*key, marks=marks, id="-".join(map(str, key))))
    return out


@pytest.fixture(scope="module")
def policy() -> DeployedPolicyTuner:
    return DeployedPolicyTuner.from_checkpoint(PAPER_REPRODUCTION_POLICY)  # pinned


@pytest.mark.parametrize(("scenario", "mu", "v0", "weights"),
                         _cases(KNOWN_MISSES, "policy flips: docs/design.md"))
def test_standard_inputs_within_5_percent(scenario: str, mu: float, v0: float, weights: str,
                                          policy: DeployedPolicyTuner) -> None:
    schedule = None if weights == "manual" else (lambda _j, obs: policy(obs))
    _, ref = ClosedLoop().run(mu, kmh_to_mps(v0), scenario, w_df=schedule)
    _, std = StandardInputLoop().run(mu, kmh_to_mps(v0), scenario, w_df=schedule)
    assert std.terminated == ref.terminated
    assert std.max_abs_ex == pytest.approx(ref.max_abs_ex, rel=0.05)
    assert std.max_abs_beta_deg == pytest.approx(ref.max_abs_beta_deg, rel=0.05)


@pytest.fixture(scope="module")
def shipped_policies() -> dict[str, DeployedPolicyTuner]:
    return {p: DeployedPolicyTuner.from_checkpoint(shipped_policy(p))
            for p in ("envelope", "paper")}


def _preset_cases() -> list[object]:
    out = []
    for preset, known, reason in (
            ("envelope", KNOWN_MISSES_RECOMMENDED,
             "the step steer's torque ringing / a shield decision: docs/design.md"),
            ("paper", KNOWN_MISSES_PAPER_PRESET, "policy flips: docs/design.md")):
        for case in _cases(known, reason):
            out.append(pytest.param(preset, *case.values, marks=case.marks,
                                    id=f"{preset}-{case.id}"))
    return out


@pytest.mark.parametrize(("preset", "scenario", "mu", "v0", "weights"), _preset_cases())
def test_shipped_presets_within_5_percent(preset: str, scenario: str, mu: float, v0: float,
                                          weights: str,
                                          shipped_policies: dict[str, DeployedPolicyTuner]
                                          ) -> None:
    """Each preset with its shipped policy as ``tv launch --weights policy`` runs it: envelope
    (pose-free, behind the sideslip shield) and paper (its ``relative``-objective policy)."""
    cp = load_controller_params(preset)
    # in the policy's own observation layout (the paper preset's reads the driver's inputs)
    schedule = None if weights == "manual" else tuner_schedule(shipped_policies[preset])
    ref_loop, std_loop = ClosedLoop(controller_params=cp), StandardInputLoop(controller_params=cp)
    for loop in (ref_loop, std_loop):
        loop.set_sideslip_shield(shield_by_default(preset))
    _, ref = ref_loop.run(mu, kmh_to_mps(v0), scenario, w_df=schedule)
    _, std = std_loop.run(mu, kmh_to_mps(v0), scenario, w_df=schedule)
    assert std.terminated == ref.terminated
    assert std.max_abs_ex == pytest.approx(ref.max_abs_ex, rel=0.05)
    assert std.max_abs_beta_deg == pytest.approx(ref.max_abs_beta_deg, rel=0.05)


def test_without_the_wheel_model_the_anti_windup_is_missed() -> None:
    """T_act = the last command and no anti-windup (no wheel forces): at μ 0.4 max |e_x| grows
    by far more than 5 % — why the controller estimates T_act and f_x (wheel_model.py)."""
    _, ref = ClosedLoop().run(0.4, kmh_to_mps(100.0), "paper")
    _, lit = StandardInputLoop(yaw_acceleration="backward", wheel_model=False).run(
        0.4, kmh_to_mps(100.0), "paper")
    assert lit.max_abs_ex > 1.5 * ref.max_abs_ex
