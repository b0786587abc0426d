"""The agent's observation layout (SPEC §5), in a module without numba so that a numba-free
process (the tuner node, `tv_common.jit`) can use it: s = [e_x, e_y, e_Mz, vx, vy, ψ, r, X, Y],
the C.G. force error of the control step and the first six plant states, SI units.

Two layouts of the nine entries (`OBSERVATION_LAYOUTS`):

``pose`` (the paper's)
    ψ, X, Y in entries 5, 7, 8 (the ``paper`` and ``no_pose`` observations: ``no_pose`` masks
    them in the network's input scaling, `tv_rl_tuner.env.spaces`).
``driver`` (beyond the paper; ``tv train --observation driver``)
    the driver's inputs in their place: the road-wheel angle δ (rad), the mean driver torque
    T̄_ff = mean of the four T_ff (N m) and its backward rate mean(T_ff,k − T_ff,k−1) / Δt_control
    (N m/s; 0 at the first step) — what a tuner receives with ``/tv/driver_input``,
    independent of where an odometry frame starts, and the phase of the manoeuvre: the e_x
    peaks form at the driver's torque ramps (docs/results.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: the observation of the agent (SPEC §5): force error and the first six states, SI
OBS_NAMES = ("e_x", "e_y", "e_Mz", "vx", "vy", "psi", "r", "X", "Y")
N_OBS = len(OBS_NAMES)
#: the driver's inputs of the ``driver`` layout (rad, N m, N m/s) and the entries they take
DRIVER_NAMES = ("delta", "T_ff", "dT_ff")
DRIVER_SLOTS = (5, 7, 8)
OBSERVATION_LAYOUTS = ("pose", "driver")


def check_layout(layout: str) -> str:
    """``layout`` if it is one of `OBSERVATION_LAYOUTS`, else ValueError."""
    if layout not in OBSERVATION_LAYOUTS:
        raise ValueError(f"unknown observation layout {layout!r} (known: "
                         f"{', '.join(OBSERVATION_LAYOUTS)})")
    return layout


def layout_names(layout: str) -> tuple[str, ...]:
    """The names of the nine entries in ``layout``."""
    names = list(OBS_NAMES)
    if check_layout(layout) == "driver":
        for slot, name in zip(DRIVER_SLOTS, DRIVER_NAMES, strict=True):
            names[slot] = name
    return tuple(names)


def driver_features(delta: float, tff: ArrayLike, tff_prev: ArrayLike | None,
                    dt_control: float) -> tuple[float, float, float]:
    """(δ rad, T̄_ff N m, dT̄_ff/dt N m/s) of a control step from its inputs ``delta``, ``tff``
    (4,) and the previous step's ``tff_prev`` (4,; None at the first step: rate 0)."""
    tff = np.asarray(tff, dtype=np.float64)
    rate = 0.0 if tff_prev is None else \
        float(np.mean(tff - np.asarray(tff_prev, dtype=np.float64))) / dt_control
    return float(delta), float(np.mean(tff)), rate


def driver_table(delta_seq: ArrayLike, tff_seq: ArrayLike, dt_control: float
                 ) -> NDArray[np.float64]:
    """`driver_features` of every control step of sampled inputs: ``delta_seq`` (…, n) rad and
    ``tff_seq`` (…, n, 4) N m → (…, n, 3), the same numbers as step by step."""
    delta = np.asarray(delta_seq, dtype=np.float64)
    tff = np.asarray(tff_seq, dtype=np.float64)
    out = np.empty((*delta.shape, 3))
    out[..., 0] = delta
    out[..., 1] = np.mean(tff, axis=-1)
    out[..., 0:1, 2] = 0.0
    out[..., 1:, 2] = np.mean(tff[..., 1:, :] - tff[..., :-1, :], axis=-1) / dt_control
    return out


def with_layout(obs: ArrayLike, layout: str, driver: Sequence[float] | None = None
                ) -> NDArray[np.float64]:
    """The pose-layout observation ``obs`` (9,) in ``layout``: a copy, with `driver_features`
    ``driver`` in `DRIVER_SLOTS` for ``driver`` (required then)."""
    out = np.array(obs, dtype=np.float64)
    if check_layout(layout) == "driver":
        if driver is None:
            raise ValueError("the driver observation layout needs the driver's inputs")
        out[list(DRIVER_SLOTS)] = driver
    return out
