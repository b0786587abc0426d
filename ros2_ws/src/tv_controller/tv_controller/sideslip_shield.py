"""The sideslip shield (beyond the paper; on by default with the envelope preset): a one-period
model prediction that keeps a tuner's W_df from raising the sideslip above what the manual W_df
would give.

At the first control step of every agent period, before the step is computed, the controller
runs its own model of the car twice over the coming period: the nominal vehicle (the
controller's ``vehicle`` parameter set, not the plant) on its friction estimate μ̂ (never the
road's μ), started from the measured state (vx, vy, ψ, r, X, Y and the delivered torques
T_act) and its own correction and CIM state, with the driver's inputs held at their current
values (the controller cannot know the next half second of the driver) — once with the tuner's
W_df and once with the manual W_df. If the tuner's prediction reaches a larger peak sideslip
|β|, or leaves the model's 8° envelope, the period runs on the manual W_df. There is nothing to
tune: no margin, no threshold, the horizon is the agent period (``horizon`` > 1 looks further,
the manual W_df after the first period; measured on validation and not adopted: docs/results.md).

The model is the closed loop's own kernel (`loop_kernels.run_steps_nb`: tyre forces, controller
step, RK4) on copies of the state, so the in-process loop (`ClosedLoop.set_sideslip_shield`)
and the controller node (``sideslip_shield: enabled``) take the same decision from the same
numbers. Cost: two periods of the model, 1.4 ms together on the development machine, once per
agent period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tv_controller.loop_kernels import run_steps_nb
from tv_controller.params import E_MU
from tv_controller.trace import N_TRACE, T_BETA
from tv_sim.vehicle import N_STATE

#: the model's integration step, s (the simulator's default physics step)
MODEL_DT = 0.001
#: ``sideslip_shield`` of the controller node; ``auto``: on with a preset of `SHIELDED_PRESETS`
#: (not on/off: a ROS parameter file or ``-p`` reads those as YAML booleans)
SHIELD_MODES = ("auto", "enabled", "disabled")
#: the presets whose tuner runs behind the shield by default: the recommended ``envelope``,
#: chosen on validation conditions (docs/results.md: over 10 seeds the median wins on the
#: low-friction validation set 12.5 → 18 of 20, the standard set 19 → 19); never ``paper``, the
#: paper's configuration (where it does not help either: 15 → 15)
SHIELDED_PRESETS = ("envelope",)


def shield_by_default(preset: str | None) -> bool:
    """Whether a tuner's W_df runs behind the shield by default with controller preset
    ``preset`` (a name or a YAML path, whose stem names it)."""
    return Path(str(preset or "")).stem in SHIELDED_PRESETS


def shield_flag(flag: bool | None, preset: str | None, applies: bool = True) -> bool:
    """A command's ``--sideslip-shield`` / ``--no-sideslip-shield`` (``flag``; None: neither)
    resolved: the flag if given, else on where it ``applies`` (a policy runs) with a preset of
    `SHIELDED_PRESETS`."""
    if flag is not None:
        return bool(flag)
    return applies and shield_by_default(preset)


def shield_on(mode: str, preset: str | None) -> bool:
    """The controller node's ``sideslip_shield`` (`SHIELD_MODES`) resolved for ``preset``."""
    if mode not in SHIELD_MODES:
        raise ValueError(f"sideslip_shield {mode!r} is not one of {SHIELD_MODES}")
    return shield_by_default(preset) if mode == "auto" else mode == "enabled"


@dataclass
class SideslipShield:
    """The shield of one controller.

    p_model: the nominal vehicle's parameter array (``VehicleParams.as_array()``);
    c: the controller array (``params.controller_array``); manual: the manual W_df (4,);
    steps: control steps of an agent period; dt_control: control period, s;
    dt_model: the model's RK4 step, s (a divisor of dt_control);
    horizon: agent periods the model looks ahead — the tuner's W_df for the first, the manual
    W_df for the others, against the manual W_df throughout (1: the coming period only).
    ``periods_vetoed`` counts the periods it put on the manual W_df.
    """

    p_model: NDArray[np.float64]
    c: NDArray[np.float64]
    manual: NDArray[np.float64]
    steps: int
    dt_control: float
    dt_model: float = MODEL_DT
    horizon: int = 1
    periods_vetoed: int = 0
    last_vetoed: bool = False
    _n_sub: int = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.manual = np.array(self.manual, dtype=np.float64)
        if self.manual.shape != (4,) or self.steps < 1:
            raise ValueError("sideslip shield: manual W_df must have 4 entries and steps ≥ 1")
        if isinstance(self.horizon, bool) or int(self.horizon) != self.horizon \
                or self.horizon < 1:
            raise ValueError(f"sideslip shield: horizon must be a whole number of agent periods "
                             f"≥ 1, got {self.horizon!r}")
        self.horizon = int(self.horizon)
        n_sub = self.dt_control / self.dt_model
        if not (math.isfinite(n_sub) and n_sub >= 1 and abs(n_sub - round(n_sub)) < 1e-9):
            raise ValueError(f"sideslip shield: dt_control {self.dt_control} s is not a multiple "
                             f"of the model step {self.dt_model} s")
        self._n_sub = int(round(n_sub))
        n = self.steps * self.horizon
        self._buf = np.empty((n, N_TRACE))
        self._delta = np.empty(n + 1)
        self._tff = np.empty((n + 1, 4))

    def reset(self) -> None:
        """A new episode: no period vetoed yet."""
        self.periods_vetoed = 0
        self.last_vetoed = False

    def predicted_peak_beta(self, x: ArrayLike, u: ArrayLike, est: ArrayLike, delta: float,
                            tff: ArrayLike, w_df: ArrayLike) -> float:
        """Peak |β| (rad) of the model over ``horizon`` agent periods from state ``x`` (10,),
        correction ``u`` (4,) and CIM state ``est`` with the driver inputs (δ rad, T_ff (4,)
        N m) held, ``w_df`` (4,) in the first period and the manual W_df after it; inf if the
        model leaves its envelope (|β| > 8° or non-finite)."""
        xs = np.array(x, dtype=np.float64)
        if xs.shape != (N_STATE,):
            raise ValueError(f"sideslip shield: state must have {N_STATE} entries, got {xs.shape}")
        us = np.array(u, dtype=np.float64)
        es = np.array(est, dtype=np.float64)
        self._delta[:] = float(delta)
        self._tff[:] = np.asarray(tff, dtype=np.float64)
        w = np.ascontiguousarray(w_df, dtype=np.float64)
        mu_hat = float(es[E_MU])
        kn, term = run_steps_nb(xs, us, es, mu_hat, self.p_model, self.c, self._delta,
                                self._tff, w, 0, self.steps, self._n_sub, self.dt_model,
                                self.dt_control, True, self._buf)
        if not term and self.horizon > 1:  # the same steps as one call with the manual W_df
            kn, term = run_steps_nb(xs, us, es, mu_hat, self.p_model, self.c, self._delta,
                                    self._tff, self.manual, self.steps, len(self._buf),
                                    self._n_sub, self.dt_model, self.dt_control, True, self._buf)
        if term:
            return math.inf
        return float(np.max(np.abs(self._buf[: int(kn), T_BETA])))

    def choose(self, x: ArrayLike, u: ArrayLike, est: ArrayLike, delta: float, tff: ArrayLike,
               w_df: ArrayLike) -> NDArray[np.float64]:
        """The W_df of the period that starts now: ``w_df``, or the manual W_df if the model
        predicts a larger peak |β| with ``w_df`` than with it (``last_vetoed`` says which)."""
        w = np.asarray(w_df, dtype=np.float64)
        self.last_vetoed = False
        if np.array_equal(w, self.manual):
            return w
        tuned = self.predicted_peak_beta(x, u, est, delta, tff, w)
        manual = self.predicted_peak_beta(x, u, est, delta, tff, self.manual)
        if tuned > manual:  # inf > finite: the tuned run leaves the envelope, manual does not
            self.last_vetoed = True
            self.periods_vetoed += 1
            return self.manual
        return w
