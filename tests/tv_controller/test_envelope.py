"""The ``envelope`` CIM and its friction estimate: formulas against a hand computation, the
estimator against the plant's own tyres, μ steps, and the paper preset left as it was."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tv_controller.allocation import cg_forces
from tv_controller.cim import desired_forces, desired_forces_envelope_nb
from tv_controller.closed_loop import ClosedLoop
from tv_controller.friction import observed_friction_nb
from tv_controller.params import (
    ControllerParams,
    controller_array,
    load_controller_params,
    understeer_gradient,
)
from tv_sim.manoeuvres import make_manoeuvre
from tv_sim.plant import tyre_forces
from tv_sim.vehicle import initial_state

T0 = np.zeros(4)


@pytest.fixture(scope="module")
def env_params() -> ControllerParams:
    return load_controller_params("envelope")


@pytest.fixture(scope="module")
def earr(vp, env_params):
    return controller_array(vp, env_params)


def hand_envelope(vp, cp, delta, vx, vy, r, mu_hat):
    """The envelope CIM written out from docs/design.md (no shared code)."""
    k_us = understeer_gradient(vp, cp)
    r_ss = vx * delta / (vp.lf + vp.lr + k_us * vx * vx)
    a = min(abs(r_ss), cp.yaw_bound_factor * mu_hat * vp.g / vx)
    beta_lim = math.atan(cp.beta_limit_gain * mu_hat * vp.g)
    x = abs(math.atan2(vy, vx)) / beta_lim
    gamma = 1.0 if x <= cp.beta_guard_start else max(0.0, (1 - x) / (1 - cp.beta_guard_start))
    r_d = math.copysign(a * gamma, r_ss)
    fy = max(-mu_hat * vp.m * vp.g, min(mu_hat * vp.m * vp.g, vp.m * vx * r_d))
    return np.array([0.0, fy, vp.iz * (r_d - r) / cp.tau_r]), r_d


@pytest.mark.parametrize("delta,vy,mu_hat", [
    (0.002, 0.0, 1.0),     # linear range, no guard: the paper's r_ss
    (0.05, 0.0, 0.4),      # friction bound k μ̂ g / vx binds
    (0.05, -0.3, 0.4),     # inside the guard ramp
    (0.05, -1.5, 0.4),     # beyond β_lim: no yaw demand, Gz* opposes r
    (-0.03, 0.6, 0.7),     # right turn, guard ramp
])
def test_envelope_cim_equals_hand_computation(vp, env_params, earr, delta, vy, mu_hat):
    vx, r = 25.0, 0.2
    out = np.empty(3)
    r_d = desired_forces_envelope_nb(delta, T0, vx, vy, r, mu_hat, earr, out)
    want, want_rd = hand_envelope(vp, env_params, delta, vx, vy, r, mu_hat)
    assert r_d == pytest.approx(want_rd, rel=1e-12, abs=1e-15)
    np.testing.assert_allclose(out, want, rtol=1e-12, atol=1e-9)


def test_envelope_without_guard_or_bound_is_the_paper_cim(vp, env_params, carr):
    """With μ̂ = μ_nom, k = 1 and the guard out of reach, the envelope reference is the paper's."""
    cp = env_params.replace(yaw_bound_factor=1.0, beta_limit_gain=1e3, beta_guard_start=0.99)
    c = controller_array(vp, cp)
    for delta in (0.001, 0.01, 0.2):
        out = np.empty(3)
        r_d = desired_forces_envelope_nb(delta, T0, 27.0, 0.0, 0.1, 1.0, c, out)
        paper, rd_paper = desired_forces(delta, T0, 27.0, 0.1, carr)
        assert r_d == pytest.approx(rd_paper, rel=1e-12)
        np.testing.assert_allclose(out, paper, rtol=1e-12)


@pytest.mark.parametrize("mu", [0.3, 0.5, 0.8])
@pytest.mark.parametrize("t_act", [(0.0, 0.0, 0.0, 0.0), (150.0, -150.0, 200.0, -200.0)])
def test_observed_friction_inverts_the_plant_tyres(vp, earr, mu, t_act):
    """The plant's own tyre forces at a cornering state (drive torques included) give back μ
    (to the small-angle approximations of the single-track form: track width, cos δ)."""
    x = initial_state(22.0)
    x[1], x[3] = -0.6, 0.25  # vy m/s, r rad/s: front and rear tyres well into their curves
    x[6:10] = t_act
    delta = 0.06
    fx, fy = tyre_forces(x, delta, mu, vp)
    act = cg_forces(fx, fy, delta, earr)
    got = observed_friction_nb(delta, x[0], x[1], x[3], act[1], np.array(t_act), earr)
    assert got == pytest.approx(mu, rel=0.03)


def test_friction_is_not_observable_in_straight_driving(earr):
    assert observed_friction_nb(0.0, 25.0, 0.0, 0.0, 0.0, T0, earr) == -1.0


def _mu_step(cp, mu0, mu1, t_step=4.0, duration=8.0):
    """Cornering at 80 km/h with a constant 60° steering-wheel angle; μ changes at t_step."""
    loop = ClosedLoop(controller_params=cp)
    loop.reset(mu0, 80 / 3.6, make_manoeuvre("constant", delta=math.radians(60 / 16)), duration)
    while not loop.done:
        if loop.k * loop.dt_control >= t_step:
            loop.mu = mu1
        loop.run_agent_period()
    return loop.trace()


SETTLE_S = 0.3  # stated settling time of the estimate after a step in μ (±10 %)


@pytest.mark.parametrize("mu0,mu1", [(1.0, 0.4), (0.4, 1.0), (0.8, 0.5)])
def test_estimate_settles_after_a_step_in_mu(env_params, mu0, mu1):
    tr = _mu_step(env_params, mu0, mu1)
    assert not tr.terminated
    before = (tr.t > 1.0) & (tr.t < 4.0)
    assert np.all(np.abs(tr.mu_hat[before] - mu0) <= 0.1 * mu0)
    settled = tr.t >= 4.0 + SETTLE_S
    assert np.all(np.abs(tr.mu_hat[settled] - mu1) <= 0.1 * mu1)


def test_paper_preset_has_no_estimator(carr):
    cl = ClosedLoop()
    tr, _ = cl.run(0.4, 100 / 3.6, "paper")
    assert np.all(tr.mu_hat == 1.0)  # μ_nom: the paper's CIM never estimates


def test_envelope_preset_loads_and_paper_is_untouched():
    paper = load_controller_params("paper")
    assert paper == ControllerParams()
    assert paper.cim == "paper"
    env = load_controller_params("envelope")
    assert env.cim == "envelope"
    assert env.replace(cim="paper") == paper  # only the interpreter differs
