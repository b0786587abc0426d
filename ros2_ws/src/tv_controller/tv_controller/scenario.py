"""Scenario resolution for the closed loop: a name, a tv_sim Scenario or a manoeuvre object →
manoeuvre plus default condition; driver inputs sampled at the control steps."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tv_common.units import kmh_to_mps


@dataclass(frozen=True)
class ResolvedScenario:
    """Manoeuvre plus default condition (mu, v0 m/s, duration s) of a scenario."""

    name: str
    manoeuvre: Any
    mu: float | None
    v0: float | None
    duration: float


def resolve_scenario(scenario: Any, duration: float | None = None) -> ResolvedScenario:
    """Accept a scenario name (tv_sim SCENARIOS registry, else a manoeuvre name for
    `make_manoeuvre`), a tv_sim Scenario, or any object with ``sample(t) -> (delta, tff)``."""
    if isinstance(scenario, str):
        from tv_sim import manoeuvres as mv

        reg = getattr(mv, "SCENARIOS", {})
        if scenario in reg:
            scenario = reg[scenario]
        else:
            man = mv.make_manoeuvre(scenario)
            return ResolvedScenario(scenario, man, None, None, duration or 15.0)
    if hasattr(scenario, "manoeuvre") and not hasattr(scenario, "sample"):
        v0_kmh = getattr(scenario, "v0_kmh", None)
        return ResolvedScenario(
            str(getattr(scenario, "name", "scenario")),
            scenario.manoeuvre,
            getattr(scenario, "mu", None),
            None if v0_kmh is None else kmh_to_mps(float(v0_kmh)),
            float(duration or getattr(scenario, "duration", None) or 15.0),
        )
    if hasattr(scenario, "sample"):
        return ResolvedScenario(
            str(getattr(scenario, "name", type(scenario).__name__)),
            scenario,
            None,
            None,
            float(duration or getattr(scenario, "duration", None) or 15.0),
        )
    raise ValueError(f"cannot interpret scenario {scenario!r}")


def sample_driver_inputs(manoeuvre: Any, n_steps: int, dt_control: float):
    """Driver inputs at t_k = k dt_control, k = 0 … n_steps: (delta (K+1,), tff (K+1, 4))."""
    t = np.arange(n_steps + 1, dtype=np.float64) * dt_control
    delta, tff = manoeuvre.sample(t)
    delta = np.ascontiguousarray(np.broadcast_to(np.asarray(delta, dtype=np.float64), t.shape))
    tff = np.ascontiguousarray(np.broadcast_to(np.asarray(tff, dtype=np.float64), (t.size, 4)))
    if not (np.all(np.isfinite(delta)) and np.all(np.isfinite(tff))):
        raise ValueError("manoeuvre produced non-finite driver inputs")
    return delta, tff
