"""Fixed affine scalings between physical units and the networks' units (SPEC §5).

All scaling constants live here so the training code, the checkpoint and the deployed tuner
agree. The W_df bounds are the controller's (`tv_controller.params.ControllerParams`, the
``paper`` preset) and the observation names the closed loop's (`tv_controller.closed_loop`).

* Actions: the actor's tanh output ``a ∈ [-1, 1]^4`` maps affinely onto the four diagonal
  entries of W_df in ``[W_MIN, W_MAX]^4 = [40, 1000]^4`` (dimensionless weights):
  ``W = mid + half · a`` with ``mid = (W_MIN + W_MAX)/2`` and ``half = (W_MAX − W_MIN)/2``,
  so ``a = ±1`` gives exactly 40 / 1000.
* Observations: ``s = [e_x, e_y, e_Mz, vx, vy, ψ, r, X, Y]`` in SI units is fed to the
  networks as ``(s − OBS_OFFSET) / OBS_SCALE`` (forces and moment / 1e3, speeds / 30,
  angles and rates unscaled, positions / 500).
* Observation variants (`OBSERVATIONS`, ``tv train --observation``): ``paper`` feeds all nine;
  ``no_pose`` (beyond the paper) masks the pose ψ, X, Y with the scale `MASKED_SCALE`, so the
  networks see 0 there and the policy depends only on the force errors and the body motion —
  the pose of a real stack's odometry starts wherever its odom frame does, and the paper's
  policy reads it as an input (docs/design.md, "MDP and observation"); ``driver`` (beyond the
  paper) reads the loop's ``driver`` layout, the driver's inputs δ, T̄_ff, dT̄_ff/dt in the
  pose's entries (`tv_controller.observation`), scaled by 0.02 rad, 300 N m, 300 N m/s.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tv_controller.observation import OBS_NAMES, layout_names
from tv_controller.params import ControllerParams

ACTION_DIM = 4
#: W_df bounds of the actions: the controller's defaults (the ``paper`` preset).
W_MIN = ControllerParams().w_df_min
W_MAX = ControllerParams().w_df_max

OBS_UNITS = ("N", "N", "N*m", "m/s", "m/s", "rad", "rad/s", "m", "m")
OBS_SCALE = (1e3, 1e3, 1e3, 30.0, 30.0, 1.0, 1.0, 500.0, 500.0)
OBS_OFFSET = (0.0,) * 9
OBS_DIM = len(OBS_NAMES)
#: scale of a masked observation entry: (s − offset) / 1e300 is 0.0 in float32 for every
#: |s| < 1e255 (a finite number, so the scalings stay plain JSON)
MASKED_SCALE = 1e300
POSE = ("psi", "X", "Y")
DRIVER_SCALE = {"delta": 0.02, "T_ff": 300.0, "dT_ff": 300.0}
DRIVER_UNITS = {"delta": "rad", "T_ff": "N*m", "dT_ff": "N*m/s"}
OBSERVATIONS = {
    "paper": OBS_SCALE,
    "no_pose": tuple(MASKED_SCALE if name in POSE else scale
                     for name, scale in zip(OBS_NAMES, OBS_SCALE, strict=True)),
    # the driver layout's δ / 0.02 rad, T̄_ff / 300 N m, dT̄_ff/dt / 300 N m/s in ψ, X, Y's place
    "driver": tuple(DRIVER_SCALE.get(name, scale) for name, scale
                    in zip(layout_names("driver"), OBS_SCALE, strict=True)),
}
#: the loop's observation layout (`tv_controller.observation`) each variant reads
OBSERVATION_LAYOUT = {"paper": "pose", "no_pose": "pose", "driver": "driver"}


def observation_scale(name: str) -> tuple[float, ...]:
    """The observation scale of variant ``name`` (`OBSERVATIONS`); ValueError if unknown."""
    try:
        return OBSERVATIONS[name]
    except KeyError:
        raise ValueError(f"unknown observation {name!r} (known: "
                         f"{', '.join(OBSERVATIONS)})") from None


def observation_layout(name: str | None) -> str:
    """The loop's observation layout that variant ``name`` reads (None: the paper's)."""
    observation_scale(name or "paper")
    return OBSERVATION_LAYOUT[name or "paper"]


def layout_of(obs_scale: ArrayLike) -> str:
    """The observation layout an actor with input scaling ``obs_scale`` reads (``pose`` for a
    scaling that is none of `OBSERVATIONS`: refused elsewhere)."""
    name = observation_name(obs_scale)
    return "pose" if name is None else OBSERVATION_LAYOUT[name]


def observation_name(scale: ArrayLike) -> str | None:
    """The variant whose scale ``scale`` is (to float rounding), or None."""
    s = np.asarray(scale, dtype=np.float64)
    for name, ref in OBSERVATIONS.items():
        if s.shape == (len(ref),) and np.allclose(s, ref, rtol=1e-12, atol=0.0):
            return name
    return None


def action_to_weights(
    action: ArrayLike, low: float = W_MIN, high: float = W_MAX
) -> NDArray[np.float64]:
    """Map normalised actions in [-1, 1] to W_df entries in [low, high] (vectorised)."""
    mid, half = 0.5 * (low + high), 0.5 * (high - low)
    return mid + half * np.asarray(action, dtype=np.float64)


def weights_to_action(
    weights: ArrayLike, low: float = W_MIN, high: float = W_MAX
) -> NDArray[np.float64]:
    """Map W_df entries in [low, high] to normalised actions in [-1, 1] (inverse affine)."""
    mid, half = 0.5 * (low + high), 0.5 * (high - low)
    return (np.asarray(weights, dtype=np.float64) - mid) / half


def clip_weights(
    weights: ArrayLike, low: float = W_MIN, high: float = W_MAX
) -> NDArray[np.float64]:
    """Clip W_df entries to the action bounds [low, high]."""
    return np.clip(np.asarray(weights, dtype=np.float64), low, high)


def scale_observation(
    obs: ArrayLike,
    scale: ArrayLike = OBS_SCALE,
    offset: ArrayLike = OBS_OFFSET,
) -> NDArray[np.float32]:
    """Physical observation(s) (..., 9) in SI units → network input ``(s − offset) / scale``."""
    obs = np.asarray(obs, dtype=np.float64)
    return ((obs - np.asarray(offset)) / np.asarray(scale)).astype(np.float32)


def scaling_description(obs_scale: ArrayLike = OBS_SCALE, obs_offset: ArrayLike = OBS_OFFSET,
                        action_low: float = W_MIN,
                        action_high: float = W_MAX) -> dict[str, object]:
    """Plain-python record of an actor's scalings, e.g. for a checkpoint's ``extra``: the names
    and units of the observation layout that ``obs_scale`` reads (`layout_of`), both scalings
    and the W_df range the actor's tanh maps onto (defaults: the paper's)."""
    names = layout_names(layout_of(obs_scale))
    return {
        "obs_names": list(names),
        "obs_units": [DRIVER_UNITS.get(name, unit)
                      for name, unit in zip(names, OBS_UNITS, strict=True)],
        "obs_scale": [float(x) for x in np.asarray(obs_scale, dtype=np.float64)],
        "obs_offset": [float(x) for x in np.asarray(obs_offset, dtype=np.float64)],
        "action": "W_df diagonal = mid + half * tanh_output",
        "action_low": float(action_low),
        "action_high": float(action_high),
    }
