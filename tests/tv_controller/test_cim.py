"""Command interpreter: signs, saturation, reference sets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tv_controller.cim import desired_forces
from tv_controller.params import (
    ControllerParams,
    controller_array,
    critical_speed,
    understeer_gradient,
)

T0 = np.zeros(4)


def test_zero_steer_zero_lateral_and_yaw(carr):
    f, r_d = desired_forces(0.0, np.array([100.0, 100.0, 50.0, 50.0]), 27.0, 0.0, carr)
    assert f[1] == 0.0 and f[2] == 0.0 and r_d == 0.0
    assert f[0] == pytest.approx(300.0 / 0.3)


def test_left_steer_positive_yaw_rate(carr):
    f, r_d = desired_forces(0.01, T0, 25.0, 0.0, carr)
    assert r_d > 0 and f[1] > 0 and f[2] > 0
    f, r_d = desired_forces(-0.01, T0, 25.0, 0.0, carr)
    assert r_d < 0 and f[1] < 0 and f[2] < 0


def test_linear_steady_state_value(vp, carr):
    vx, d = 20.0, 0.002
    k = understeer_gradient(vp, ControllerParams())
    _, r_d = desired_forces(d, T0, vx, 0.0, carr)
    assert r_d == pytest.approx(vx * d / (vp.wheelbase + k * vx**2), rel=1e-12)


@pytest.mark.parametrize("vx", [10.0, 27.8, 36.1])
def test_yaw_rate_saturates_at_friction_limit(vp, carr, vx):
    f, r_d = desired_forces(0.5, T0, vx, 0.0, carr)
    assert r_d == pytest.approx(vp.g / vx, rel=1e-12)
    assert abs(f[1]) <= vp.m * vp.g * (1 + 1e-12)
    _, r_d = desired_forces(-0.5, T0, vx, 0.0, carr)
    assert r_d == pytest.approx(-vp.g / vx, rel=1e-12)


def test_yaw_moment_tracks_reference(vp, carr):
    f, r_d = desired_forces(0.01, T0, 25.0, 0.3, carr)
    assert f[2] == pytest.approx(vp.iz * (r_d - 0.3) / 0.1)


def test_low_speed_guard(carr):
    f, r_d = desired_forces(0.05, T0, 0.0, 0.0, carr)
    assert np.all(np.isfinite(f)) and math.isfinite(r_d)


def test_reference_sets(vp):
    k_plant = understeer_gradient(vp, ControllerParams())
    assert k_plant > 0  # plant linearisation understeers (B_r > B_f)
    paper = ControllerParams(reference="paper")
    assert understeer_gradient(vp, paper) < 0  # 16000 N/rad with lf > lr oversteers
    assert critical_speed(vp, paper) * 3.6 == pytest.approx(98.0, abs=1.0)
    # above the critical speed the oversteering reference falls back to the friction limit
    c = controller_array(vp, paper)
    _, r_d = desired_forces(0.005, T0, 30.0, 0.0, c)
    assert r_d == pytest.approx(vp.g / 30.0)
