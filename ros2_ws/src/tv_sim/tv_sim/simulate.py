"""Open-loop (driver only, no torque vectoring) simulation of a manoeuvre.

Inputs are sampled at the control instants t_k = k · dt_control and held over the control period
(T_cmd = T_ff). Used as the no-TV baseline, in tests and in the benchmark.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from tv_sim.integrate import advance_nb
from tv_sim.manoeuvres import Manoeuvre, Scenario
from tv_sim.params import SimConfig, VehicleParams, params_array, validate_mu
from tv_sim.vehicle import N_STATE, initial_state, is_terminated_nb

__all__ = ["OpenLoopResult", "run_inputs_nb", "simulate_open_loop"]


@numba.njit(cache=True, error_model="numpy")
def run_inputs_nb(
    x: np.ndarray,
    delta: np.ndarray,
    t_cmd: np.ndarray,
    mu: float,
    p: np.ndarray,
    dt: float,
    substeps: int,
    states: np.ndarray,
) -> int:
    """Apply inputs delta (K,), t_cmd (K, 4) one control period each, starting from x (10,).

    ``states`` (K + 1, 10) receives x at every control instant (row 0 = initial). Stops early
    when ``is_terminated_nb`` (|β| > 8° or a non-finite state); returns the number of control
    periods completed. ``x`` is updated in place.
    """
    states[0] = x
    n = delta.shape[0]
    for k in range(n):
        advance_nb(x, delta[k], t_cmd[k], mu, p, dt, substeps)
        states[k + 1] = x
        if is_terminated_nb(x):
            return k + 1
    return n


@dataclass(frozen=True)
class OpenLoopResult:
    """Trajectory at the control rate: t (K+1,), x (K+1, 10), inputs (K+1,), (K+1, 4)."""

    t: np.ndarray
    x: np.ndarray
    delta: np.ndarray
    t_cmd: np.ndarray
    terminated: bool


def simulate_open_loop(
    manoeuvre: Manoeuvre | Scenario,
    mu: float | None = None,
    v0: float | None = None,
    duration: float | None = None,
    params: VehicleParams | None = None,
    config: SimConfig | None = None,
) -> OpenLoopResult:
    """Simulate a manoeuvre (or a Scenario, whose μ, v0 and duration are the defaults).

    ``v0`` in m/s, ``duration`` in s. Stops early on |β| > 8° or a non-finite state
    (``terminated``).
    """
    if isinstance(manoeuvre, Scenario):
        sc = manoeuvre
        manoeuvre = sc.manoeuvre
        mu = sc.mu if mu is None else mu
        v0 = sc.v0 if v0 is None else v0
        duration = sc.duration if duration is None else duration
    if mu is None or v0 is None or duration is None:
        raise ValueError("simulate_open_loop: mu, v0 and duration are required for a Manoeuvre")
    mu_f = float(validate_mu(mu))
    cfg = config or SimConfig()
    p = params_array(params or VehicleParams())
    n = int(round(float(duration) / cfg.dt_control))
    if n < 1:
        raise ValueError(f"duration = {duration!r} is shorter than one control period")
    t = np.arange(n + 1) * cfg.dt_control
    delta, tff = manoeuvre.sample(t)
    x = initial_state(v0)
    states = np.zeros((n + 1, N_STATE))
    done = run_inputs_nb(
        x, delta[:n].copy(), tff[:n].copy(), mu_f, p, cfg.dt_physics, cfg.substeps, states
    )
    k = done + 1
    terminated = bool(is_terminated_nb(states[done]))
    return OpenLoopResult(t[:k], states[:k], delta[:k], tff[:k], terminated)
