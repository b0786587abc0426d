"""The handling suite (`tv handling`): standard ESC and transient tests plus the paper's conditions,
run in-process for no torque vectoring, TV with manual weights (``paper`` and ``envelope``
presets, and any other preset) and, optionally, a tuner policy.

Cases (all at the speeds the standards prescribe; μ below 1 is our extension):

- FMVSS 126 sine with dwell at 80 km/h, coasting: A is the steering-wheel angle that gives
  0.3 g in the standard's slowly increasing steer (13.5 °/s ramp at 80 km/h, μ 1, no TV);
  amplitudes 1.5A, 2A, … in steps of 0.5A up to max(6.5A, 270°) (at most 300°), on μ 1.0, 0.8,
  0.6 and 0.4; metrics of `tv_controller.handling_metrics.sine_with_dwell_metrics`;
- ISO 7401 step steer at 80 km/h to the steering-wheel angle of 4 m/s² in the same ramp, on
  μ 1.0, 0.6 and 0.4 (500 °/s);
- the paper's manoeuvre on its 14 evaluation conditions, and the out-of-distribution case.

Every case records max |β|, termination (|β| > 8°, "spin") and its time. `check_targets` states
the stability-envelope targets (issue 11) as pass/fail with the numbers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_controller.handling_metrics import (
    FMVSS_LATERAL_M,
    sine_with_dwell_metrics,
    step_steer_metrics,
)
from tv_controller.metrics import Metrics
from tv_controller.params import ControllerParams, load_controller_params
from tv_controller.trace import Trace
from tv_rl_tuner.evaluation.evaluate import make_grid
from tv_rl_tuner.tuners import Tuner, schedule
from tv_sim.manoeuvres import make_manoeuvre
from tv_sim.params import VehicleParams, load_params

SWD_MUS = (1.0, 0.8, 0.6, 0.4)
STEP_MUS = (1.0, 0.6, 0.4)
SPEED_KMH = 80.0
SIS_RATE_DEG_S = 13.5  # FMVSS 126 slowly increasing steer
SIS_TARGET_G = 0.3
STEP_TARGET_MS2 = 4.0  # ISO 7401 steady-state lateral acceleration
SWD_T0 = 1.0
SWD_FREQ = 0.7
SWD_DWELL = 0.5
SWD_DURATION = 5.0  # COS + 1.75 s = 4.68 s
STEP_DURATION = 5.0
#: the variants of every case: no TV, the paper's controller, the envelope controller
BASE_VARIANTS = ("no_tv", "paper", "envelope")


@dataclass(frozen=True)
class Case:
    """One handling case: ``kind`` in {"sine_with_dwell", "step_steer", "paper", "ood"}."""

    kind: str
    mu: float
    v0_kmh: float
    amplitude_deg: float | None = None  # steering wheel
    factor: float | None = None  # amplitude / A (sine with dwell)

    @property
    def key(self) -> str:
        amp = "" if self.amplitude_deg is None else f"_A{self.amplitude_deg:.1f}"
        return f"{self.kind}_mu{self.mu:g}_v{self.v0_kmh:g}{amp}"


@dataclass
class CaseResult:
    case: Case
    variant: str
    trace: Trace
    metrics: dict[str, Any] = field(default_factory=dict)

    def row(self) -> dict[str, Any]:
        c = self.case
        return {"case": c.key, "kind": c.kind, "mu": c.mu, "v0_kmh": c.v0_kmh,
                "amplitude_deg": c.amplitude_deg, "factor": c.factor, "variant": self.variant,
                **{k: _json(v) for k, v in self.metrics.items()}}


def _json(v: Any) -> Any:
    if isinstance(v, bool | np.bool_):
        return bool(v)
    if isinstance(v, float | np.floating):
        v = float(v)
        return v if math.isfinite(v) else None
    return v


def _lateral_acceleration(trace: Trace, m: float) -> np.ndarray:
    return trace.actual[:, 1] / m  # m a_y = F_y (the C.G. lateral force of the tyres)


def steering_calibration(vp: VehicleParams) -> dict[str, float]:
    """FMVSS 126 slowly increasing steer at 80 km/h on μ 1 without TV: steering-wheel angles
    (deg) at 0.3 g (the characteristic amplitude A) and at 4 m/s² (the ISO 7401 step)."""
    ramp = make_manoeuvre("step_steer", amplitude_deg=270.0, t0=0.5, rate_deg_s=SIS_RATE_DEG_S,
                          steering_ratio=vp.steering_ratio)
    loop = ClosedLoop(vehicle_params=vp, tv_enabled=False)
    trace, _ = loop.run(1.0, kmh_to_mps(SPEED_KMH), ramp, duration=10.0)
    ay = np.abs(_lateral_acceleration(trace, vp.m))
    swa = np.degrees(trace.delta) * vp.steering_ratio

    def at(level: float) -> float:
        k = int(np.argmax(ay >= level))
        if ay[k] < level:
            raise RuntimeError(f"the ramp steer never reached {level:.2f} m/s^2")
        return float(np.interp(level, ay[k - 1 : k + 1], swa[k - 1 : k + 1]))

    return {"A_deg": round(at(SIS_TARGET_G * vp.g), 1), "step_deg": round(at(STEP_TARGET_MS2), 1)}


def swd_amplitudes(a_deg: float) -> list[tuple[float, float]]:
    """(factor, steering-wheel amplitude deg): 1.5A, 2A, … up to max(6.5A, 270°), ≤ 300°."""
    top = min(max(6.5 * a_deg, 270.0), 300.0)
    out, k = [], 1.5
    while k * a_deg <= top + 1e-9:
        out.append((k, round(k * a_deg, 1)))
        k += 0.5
    if out[-1][1] < top - 1e-9:
        out.append((round(top / a_deg, 2), round(top, 1)))
    return out


def make_cases(calibration: dict[str, float], fast: bool = False) -> list[Case]:
    """Every case of the suite; ``fast`` keeps a subset for tests (μ 0.6 and 0.4 sine with
    dwell at 2A and the largest amplitude, step steer on μ 0.4, two paper conditions, OOD)."""
    amps = swd_amplitudes(calibration["A_deg"])
    cases: list[Case] = []
    swd_mus = (0.6, 0.4) if fast else SWD_MUS
    if fast:
        amps = [a for a in amps if a[0] == 2.0] + [amps[-1]]
    for mu in swd_mus:
        cases += [Case("sine_with_dwell", mu, SPEED_KMH, a, k) for k, a in amps]
    for mu in ((0.4,) if fast else STEP_MUS):
        cases.append(Case("step_steer", mu, SPEED_KMH, calibration["step_deg"]))
    grid = make_grid("paper")
    conds = [grid.base(), *grid.mu_conditions()[-1:]] if fast else \
        [c for c in grid.conditions() if c.scenario == "paper"]
    cases += [Case("paper", c.mu, c.v0_kmh) for c in conds]
    cases.append(Case("ood", grid.ood.mu, grid.ood.v0_kmh))
    return cases


def _manoeuvre(case: Case, vp: VehicleParams) -> tuple[Any, float | None]:
    if case.kind == "sine_with_dwell":
        return make_manoeuvre("sine_with_dwell", amplitude_deg=case.amplitude_deg, t0=SWD_T0,
                              frequency=SWD_FREQ, dwell=SWD_DWELL,
                              steering_ratio=vp.steering_ratio), SWD_DURATION
    if case.kind == "step_steer":
        return make_manoeuvre("step_steer", amplitude_deg=case.amplitude_deg, t0=SWD_T0,
                              steering_ratio=vp.steering_ratio), STEP_DURATION
    return case.kind, None  # the scenario names "paper" and "ood"


def case_metrics(case: Case, trace: Trace, m: Metrics) -> dict[str, Any]:
    """The metrics of one run of ``case`` (its trace and `compute_metrics`)."""
    out: dict[str, Any] = {
        "max_abs_beta_deg": m.max_abs_beta_deg, "terminated": m.terminated,
        "t_end": m.t_end, "max_abs_ex": m.max_abs_ex, "rms_ey": m.rms_ey,
        "rms_yaw_rate_error": m.rms_yaw_rate_error,
    }
    st = trace.state
    if case.kind == "sine_with_dwell":
        cos = SWD_T0 + 1.0 / SWD_FREQ + SWD_DWELL
        r = sine_with_dwell_metrics(trace.t, st[:, 3], trace.delta, st[:, 4], st[:, 5], 0.0,
                                    SWD_T0, cos)
        out.update(r.to_dict())
        out["passed"] = bool(r.stable and not m.terminated)
    elif case.kind == "step_steer":
        out.update(step_steer_metrics(trace.t, st[:, 3], trace.delta).to_dict())
    return out


def run_case(case: Case, variant: str, loop: ClosedLoop, vp: VehicleParams,
             tuner: Tuner | None = None) -> CaseResult:
    """One run of ``case`` on ``loop`` (a `ClosedLoop` or a `StandardInputLoop`; weights:
    manual, or ``tuner`` per agent period)."""
    man, duration = _manoeuvre(case, vp)
    w = None if tuner is None else schedule(tuner)
    trace, m = loop.run(case.mu, kmh_to_mps(case.v0_kmh), man, w_df=w, duration=duration)
    return CaseResult(case, variant, trace, case_metrics(case, trace, m))


@dataclass
class HandlingSuite:
    """Results of the suite: ``results[(case key, variant)]``."""

    calibration: dict[str, float]
    preset: str
    variants: list[str]
    cases: list[Case]
    results: dict[tuple[str, str], CaseResult] = field(default_factory=dict)

    def get(self, case: Case, variant: str) -> CaseResult:
        return self.results[(case.key, variant)]

    def rows(self) -> list[dict[str, Any]]:
        return [r.row() for r in self.results.values()]


def run_suite(preset: str = "envelope", vehicle: str = "paper", tuner: Tuner | None = None,
              fast: bool = False, progress: Any = None,
              calibration: dict[str, float] | None = None,
              guard: Any = None, sideslip_shield: bool = False) -> HandlingSuite:
    """Run every case for no TV (with ``preset``'s reference for the yaw-rate error), the
    ``paper`` and ``envelope`` presets and ``preset`` with manual weights, and ``tuner`` (named
    by its ``name``) with ``preset``. ``progress(n)`` is called after each run; ``calibration``
    is `steering_calibration` of the vehicle if the caller has it already; ``guard``
    (`domain_guard.GuardBoxes`) runs ``tuner`` behind the domain guard, in the tuner and in the
    controller; ``sideslip_shield`` behind the controller's sideslip shield
    (`ClosedLoop.set_sideslip_shield`) as well."""
    vp = load_params(vehicle)
    cal = calibration if calibration is not None else steering_calibration(vp)
    cases = make_cases(cal, fast)
    presets: dict[str, ControllerParams] = {
        name: load_controller_params(name) for name in ("paper", "envelope")}
    presets.setdefault(preset, load_controller_params(preset))
    loops: dict[str, tuple[ClosedLoop, Tuner | None]] = {
        "no_tv": (ClosedLoop(vp, presets[preset], tv_enabled=False), None),
        **{n: (ClosedLoop(vp, cp), None) for n, cp in presets.items()},
    }
    if tuner is not None:
        tuner_loop = ClosedLoop(vp, presets[preset])
        if guard is not None:
            from tv_rl_tuner.domain_guard import guard_as_deployed

            tuner = guard_as_deployed(tuner_loop, tuner, guard)
        if sideslip_shield:
            tuner_loop.set_sideslip_shield()
        loops[tuner.name] = (tuner_loop, tuner)
    suite = HandlingSuite(cal, preset, list(loops), cases)
    for case in cases:
        for variant, (loop, tn) in loops.items():
            suite.results[(case.key, variant)] = run_case(case, variant, loop, vp, tn)
            if progress is not None:
                progress(1)
    return suite


# ----------------------------------------------------------------------------- targets
@dataclass(frozen=True)
class Target:
    name: str
    passed: bool
    detail: str


def check_targets(suite: HandlingSuite, variant: str = "envelope",
                  lateral_where_reference_passes: bool = False) -> list[Target]:
    """The stability-envelope targets for ``variant`` against no TV (issue 11, 1–4).

    The lateral-displacement target counts every sine-with-dwell case in which no TV reaches
    1.83 m; with ``lateral_where_reference_passes`` only those in which no TV also passes (a car
    that reaches 1.83 m on its way to a spin is no reference for responsiveness)."""
    ref = "no_tv"
    out: list[Target] = []
    spins = [c.key for c in suite.cases
             if suite.get(c, variant).metrics["terminated"]
             and not suite.get(c, ref).metrics["terminated"]]
    out.append(Target("never spins where no TV completes", not spins,
                      f"{len(spins)} case(s): {', '.join(spins)}" if spins else
                      f"0 of {len(suite.cases)} cases"))
    swd = [c for c in suite.cases if c.kind == "sine_with_dwell"]
    ok_ref = [c for c in swd if suite.get(c, ref).metrics["passed"]]
    bad_ref = [c for c in swd if not suite.get(c, ref).metrics["passed"]]
    lost = [c.key for c in ok_ref if not suite.get(c, variant).metrics["passed"]]
    won = [c for c in bad_ref if suite.get(c, variant).metrics["passed"]]
    lat_ref = [c for c in (ok_ref if lateral_where_reference_passes else swd)
               if suite.get(c, ref).metrics["lateral_displacement_m"] >= FMVSS_LATERAL_M]
    lat_lost = [c.key for c in lat_ref
                if not suite.get(c, variant).metrics["lateral_displacement_m"]
                >= FMVSS_LATERAL_M]
    out.append(Target("FMVSS 126: passes wherever no TV passes", not lost,
                      f"no TV passes {len(ok_ref)}/{len(swd)}; lost: {lost or 'none'}"))
    out.append(Target("FMVSS 126: passes in ≥ half of the cases no TV fails",
                      2 * len(won) >= len(bad_ref), f"{len(won)} of {len(bad_ref)}"))
    where = "and passes" if lateral_where_reference_passes else "(passing or not)"
    out.append(Target(f"FMVSS 126: lateral displacement ≥ 1.83 m wherever no TV reaches it {where}",
                      not lat_lost, f"{len(lat_lost)} of {len(lat_ref)} lost"
                      + (f": {', '.join(lat_lost)}" if lat_lost else "")))
    ood = [c for c in suite.cases if c.kind == "ood"]
    ood_ok = all(not suite.get(c, variant).metrics["terminated"] for c in ood)
    out.append(Target("the out-of-distribution case completes", ood_ok,
                      ", ".join(f"max |β| {suite.get(c, variant).metrics['max_abs_beta_deg']:.2f}°"
                                for c in ood)))
    paper = [c for c in suite.cases if c.kind == "paper"]
    dbeta = [suite.get(c, variant).metrics["max_abs_beta_deg"]
             - suite.get(c, ref).metrics["max_abs_beta_deg"] for c in paper]
    ratio = [suite.get(c, variant).metrics["rms_yaw_rate_error"]
             / suite.get(c, ref).metrics["rms_yaw_rate_error"] for c in paper]
    out.append(Target("paper conditions: max |β| ≤ no TV + 1°", max(dbeta) <= 1.0,
                      f"worst {max(dbeta):+.2f}° over {len(paper)} conditions"))
    out.append(Target("paper conditions: RMS yaw-rate error ≤ 50 % of no TV's", max(ratio) <= 0.5,
                      f"worst {100 * max(ratio):.1f} % over {len(paper)} conditions"))
    return out


# ----------------------------------------------------------------------------- tables
def format_tables(suite: HandlingSuite, variants: Sequence[str] | None = None) -> str:
    """One markdown table per manoeuvre (spin = †), then the targets."""
    variants = list(variants or suite.variants)
    lines = [f"A = {suite.calibration['A_deg']}° (0.3 g), ISO 7401 step "
             f"{suite.calibration['step_deg']}° (4 m/s²), steering-wheel angles; "
             f"preset under test: {suite.preset}", ""]
    swd = [c for c in suite.cases if c.kind == "sine_with_dwell"]
    if swd:
        lines += ["FMVSS 126 sine with dwell, 80 km/h: yaw-rate ratio at COS+1 s / COS+1.75 s "
                  "(%), lateral displacement (m), max |β| (°); PASS/fail", "",
                  "| μ | SWA (°) | " + " | ".join(variants) + " |",
                  "|---|---|" + "---|" * len(variants)]
        for c in swd:
            cells = []
            for v in variants:
                m = suite.get(c, v).metrics
                if m["terminated"]:
                    cells.append(f"† spin at {m['t_end']:.2f} s")
                    continue
                cells.append(f"{_pct(m['ratio_1s_pct'])}/{_pct(m['ratio_175s_pct'])} "
                             f"{m['lateral_displacement_m']:.2f} m β{m['max_abs_beta_deg']:.1f} "
                             f"{'PASS' if m['passed'] else 'fail'}")
            lines.append(f"| {c.mu:g} | {c.amplitude_deg:g} ({c.factor:g}A) | "
                         + " | ".join(cells) + " |")
        lines.append("")
    steps = [c for c in suite.cases if c.kind == "step_steer"]
    if steps:
        lines += ["ISO 7401 step steer, 80 km/h: response time (s), overshoot (%), "
                  "max |β| (°)", "", "| μ | " + " | ".join(variants) + " |",
                  "|---|" + "---|" * len(variants)]
        for c in steps:
            cells = []
            for v in variants:
                m = suite.get(c, v).metrics
                cells.append(f"† spin at {m['t_end']:.2f} s" if m["terminated"] else
                             f"{m['response_time_s']:.3f} s, {m['overshoot_pct']:.1f} %, "
                             f"β{m['max_abs_beta_deg']:.1f}")
            lines.append(f"| {c.mu:g} | " + " | ".join(cells) + " |")
        lines.append("")
    paper = [c for c in suite.cases if c.kind in ("paper", "ood")]
    if paper:
        lines += ["paper manoeuvre (14 conditions) and OOD: max |e_x| (N), max |β| (°), "
                  "RMS yaw-rate error (rad/s)", "",
                  "| case | " + " | ".join(variants) + " |", "|---|" + "---|" * len(variants)]
        for c in paper:
            cells = []
            for v in variants:
                m = suite.get(c, v).metrics
                cells.append(("† " if m["terminated"] else "")
                             + f"{m['max_abs_ex']:.0f}, β{m['max_abs_beta_deg']:.2f}, "
                             f"{m['rms_yaw_rate_error']:.4f}")
            label = "ood" if c.kind == "ood" else f"μ {c.mu:g}, {c.v0_kmh:g} km/h"
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        lines.append("")
    lines.append(f"targets for {suite.preset if suite.preset in variants else 'envelope'} "
                 "with manual weights against no TV:")
    for t in all_targets(suite):
        lines.append(f"  [{'x' if t.passed else ' '}] {t.name}: {t.detail}")
    return "\n".join(lines)


def all_targets(suite: HandlingSuite) -> list[Target]:
    """`check_targets` of the preset under test, with both readings of the lateral target."""
    variant = suite.preset if suite.preset in suite.variants else "envelope"
    strict = check_targets(suite, variant)
    lenient = check_targets(suite, variant, lateral_where_reference_passes=True)
    return strict[:4] + lenient[3:4] + strict[4:]


def _pct(v: float) -> str:
    return "n/a" if not math.isfinite(v) else f"{v:.0f}"


def to_json(suite: HandlingSuite) -> dict[str, Any]:
    """Everything of the suite as plain JSON data."""
    return {
        "calibration": suite.calibration, "preset": suite.preset, "variants": suite.variants,
        "cases": [c.key for c in suite.cases], "rows": suite.rows(),
        "targets": [{"name": t.name, "passed": t.passed, "detail": t.detail}
                    for t in all_targets(suite)],
    }
