"""FMVSS 126 and ISO 7401 metrics against hand-built traces with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tv_controller.handling_metrics import sine_with_dwell_metrics, step_steer_metrics

DT = 0.001


def swd_trace(peak=-0.5, r_1s=-0.1, r_175s=-0.05, heading=0.0, lateral_speed=2.0):
    """Steering: +, then − from 1.714 s (BOS 1.0, COS 2.929). Yaw rate: a + bump, then a −
    bump with minimum ``peak`` at 2.3 s, then linear segments through r_1s at COS+1 and r_175s
    at COS+1.75. Position: straight along ``heading`` plus a lateral drift of lateral_speed."""
    t = np.arange(0.0, 5.0, DT)
    bos, cos = 1.0, 1.0 + 1 / 0.7 + 0.5
    steer = np.where((t >= bos) & (t < bos + 0.714), 1.0, np.where((t >= bos) & (t < cos), -1.0,
                                                                     0.0))
    r = np.where((t > bos) & (t < 1.7), 0.3 * np.sin(np.pi * (t - bos) / 0.7), 0.0)
    dip = (t >= 1.9) & (t <= 2.7)
    r = np.where(dip, peak * np.sin(np.pi * (t - 1.9) / 0.8), r)
    tail = t > 2.7
    r = np.where(tail, np.interp(t, [2.7, cos + 1.0, cos + 1.75, 5.0], [0.0, r_1s, r_175s,
                                                                          r_175s]), r)
    s = 25.0 * t
    lat = lateral_speed * np.clip(t - bos, 0.0, None)
    x = s * math.cos(heading) - lat * math.sin(heading)
    y = s * math.sin(heading) + lat * math.cos(heading)
    return t, r, steer, x, y, bos, cos


def test_sine_with_dwell_ratios_and_displacement_known():
    t, r, steer, x, y, bos, cos = swd_trace()
    m = sine_with_dwell_metrics(t, r, steer, x, y, 0.0, bos, cos)
    assert m.yaw_rate_peak == pytest.approx(-0.5, rel=1e-4)
    assert m.ratio_1s_pct == pytest.approx(20.0, rel=1e-3)
    assert m.ratio_175s_pct == pytest.approx(10.0, rel=1e-3)
    assert m.lateral_displacement_m == pytest.approx(2.0 * 1.07, rel=1e-6)
    assert m.stable and m.responsive


def test_sine_with_dwell_limits_and_heading():
    t, r, steer, x, y, bos, cos = swd_trace(r_1s=-0.2, r_175s=-0.05, heading=0.3,
                                           lateral_speed=1.5)
    m = sine_with_dwell_metrics(t, r, steer, x, y, 0.3, bos, cos)
    assert m.ratio_1s_pct == pytest.approx(40.0, rel=1e-3) and not m.stable  # > 35 %
    assert m.lateral_displacement_m == pytest.approx(1.5 * 1.07, rel=1e-6)  # along the heading
    assert not m.responsive  # < 1.83 m
    t, r, steer, x, y, bos, cos = swd_trace(r_1s=-0.1, r_175s=-0.11)
    assert not sine_with_dwell_metrics(t, r, steer, x, y, 0.0, bos, cos).stable  # 22 % > 20 %


def test_sine_with_dwell_run_that_ends_early_is_not_stable():
    t, r, steer, x, y, bos, cos = swd_trace()
    keep = t < 3.0
    m = sine_with_dwell_metrics(t[keep], r[keep], steer[keep], x[keep], y[keep], 0.0, bos, cos)
    assert math.isnan(m.ratio_1s_pct) and not m.stable


def test_step_steer_first_order_response_time():
    """r = r_ss (1 − exp(−(t − t50)/τ)) after the 50 % steer instant: t90 = τ ln 10."""
    tau, t50, r_ss = 0.12, 1.05, 0.3
    t = np.arange(0.0, 6.0, DT)
    steer = np.clip((t - 1.0) / 0.1, 0.0, 1.0)
    r = np.where(t >= t50, r_ss * (1 - np.exp(-(t - t50) / tau)), 0.0)
    m = step_steer_metrics(t, r, steer)
    assert m.response_time_s == pytest.approx(tau * math.log(10), abs=2 * DT)
    assert m.yaw_rate_steady == pytest.approx(r_ss, rel=1e-6)
    assert m.overshoot_pct == pytest.approx(0.0, abs=1e-6)


def test_step_steer_second_order_overshoot():
    """Underdamped second order: overshoot exp(−ζπ/√(1−ζ²)), peak at π/ω_d (ζ 0.4, ω_n 8)."""
    zeta, wn, t50 = 0.4, 8.0, 1.0
    wd = wn * math.sqrt(1 - zeta**2)
    t = np.arange(0.0, 8.0, DT)
    steer = np.where(t >= t50, 1.0, 0.0)
    s = np.clip(t - t50, 0.0, None)
    resp = 1 - np.exp(-zeta * wn * s) * (np.cos(wd * s) + zeta / math.sqrt(1 - zeta**2)
                                          * np.sin(wd * s))
    m = step_steer_metrics(t, -0.2 * resp, -steer)  # a right step: signs handled
    assert m.overshoot_pct == pytest.approx(100 * math.exp(-zeta * math.pi
                                                           / math.sqrt(1 - zeta**2)), rel=1e-3)
    assert m.peak_response_time_s == pytest.approx(math.pi / wd, abs=2 * DT)


def test_bad_arrays_are_refused():
    with pytest.raises(ValueError, match="one length"):
        sine_with_dwell_metrics([0, 1], [0], [0, 1], [0, 1], [0, 1], 0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="one length"):
        step_steer_metrics([0, 1, 2], [0, 1], [0, 1, 2])
