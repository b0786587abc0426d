"""The three W_df tuners behind one interface: observation (9,) SI → W_df diagonal (4,).

* `ManualTuner` — the paper's hand-tuned diag(100, 100, 100, 100);
* `ConstantTuner` — one fixed W_df, e.g. the GA result (`load_ga_result`);
* `PolicyTuner` — a DDPG actor, deterministic (no exploration noise), under ``torch.no_grad``;
* `DeployedPolicyTuner` — the same actor as the tuner node runs it: a numpy forward pass
  (`tv_rl_tuner.rl.numpy_actor`), no torch in the process; equal to `PolicyTuner` to ~1e-7 in
  the normalised action (not bit for bit).

Every tuner has ``name``, ``constant`` (True when W_df does not depend on the observation, so a
run can take the closed loop's one-call fast path), ``__call__(obs) -> (4,)`` for one
observation and ``batch(obs (N, 9)) -> (N, 4)``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tv_controller.params import ControllerParams
from tv_rl_tuner.env.spaces import (
    ACTION_DIM,
    OBS_DIM,
    OBS_OFFSET,
    OBS_SCALE,
    W_MAX,
    W_MIN,
    action_to_weights,
    layout_of,
    observation_name,
    observation_scale,
    scale_observation,
)

#: The paper's manual tuning diag(100, 100, 100, 100): the controller's default (``paper`` preset).
MANUAL_W_DF = ControllerParams().w_df_manual


class GAResultError(ValueError):
    """A GA result file is missing, unreadable or malformed."""


class Tuner:
    """Base class: subclasses implement `batch`."""

    name = "tuner"
    constant = False
    #: the loop's observation layout this tuner reads (`tv_controller.observation`)
    observation_layout = "pose"

    def batch(self, obs: ArrayLike) -> NDArray[np.float64]:
        raise NotImplementedError

    def __call__(self, obs: ArrayLike) -> NDArray[np.float64]:
        """W_df (4,) for one SI observation (9,)."""
        return self.batch(np.asarray(obs, dtype=np.float64)[None, :])[0]

    def describe(self) -> dict[str, Any]:
        """Plain-python description for result files."""
        return {"name": self.name}


class ConstantTuner(Tuner):
    """A fixed W_df diagonal, whatever the observation (the GA baseline)."""

    constant = True

    def __init__(self, w_df: ArrayLike, name: str = "GA") -> None:
        w = np.asarray(w_df, dtype=np.float64)
        if w.shape != (4,) or not np.all(np.isfinite(w)):
            raise ValueError(f"W_df must be 4 finite numbers, got {w_df!r}")
        self.w_df = w
        self.name = name

    def batch(self, obs: ArrayLike) -> NDArray[np.float64]:
        n = np.asarray(obs).shape[0]
        return np.tile(self.w_df, (n, 1))

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "w_df": self.w_df.tolist()}


class ManualTuner(ConstantTuner):
    """The paper's manual tuning W_df = diag(100, 100, 100, 100)."""

    def __init__(self, w_df: ArrayLike = MANUAL_W_DF) -> None:
        super().__init__(w_df, name="manual")


class PolicyTuner(Tuner):
    """A deterministic DDPG actor: W_df = mid + half · actor((s − offset) / scale).

    Args:
        actor: torch module mapping scaled observations (B, 9) to tanh outputs (B, 4).
        obs_scaling: (scale (9,), offset (9,)) of the network input (`tv_rl_tuner.env.spaces`).
        action_scaling: (low, high) W_df bounds the tanh output maps onto.
    """

    name = "DDPG"

    def __init__(self, actor: Any, obs_scaling: tuple[ArrayLike, ArrayLike] = (OBS_SCALE,
                 OBS_OFFSET), action_scaling: tuple[float, float] = (W_MIN, W_MAX),
                 source: str | None = None) -> None:
        self.actor = actor.eval() if hasattr(actor, "eval") else actor
        self.obs_scale = np.asarray(obs_scaling[0], dtype=np.float64)
        self.obs_offset = np.asarray(obs_scaling[1], dtype=np.float64)
        self.low, self.high = float(action_scaling[0]), float(action_scaling[1])
        self.source = source
        self.observation_layout = layout_of(self.obs_scale)

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike[str]) -> PolicyTuner:
        """Load the actor of a `tv train` checkpoint (`checkpoint.load_actor`; raises
        `checkpoint.CheckpointError` with a clear message for a bad file)."""
        from tv_rl_tuner.rl.checkpoint import load_actor

        policy = load_actor(path)
        c = policy.config
        return cls(policy.actor, (c.obs_scale, c.obs_offset), (c.action_low, c.action_high),
                   source=str(path))

    def batch(self, obs: ArrayLike) -> NDArray[np.float64]:
        import torch

        x = torch.from_numpy(scale_observation(obs, self.obs_scale, self.obs_offset))
        with torch.no_grad():
            a = self.actor(x).numpy().astype(np.float64)
        return np.clip(action_to_weights(a, self.low, self.high), self.low, self.high)

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "policy": self.source}


class DeployedPolicyTuner(Tuner):
    """A DDPG actor without torch (`tv_rl_tuner.rl.numpy_actor.NumpyPolicy`): what the tuner
    node deploys, and the in-process reference the lockstep graph is compared with."""

    name = "DDPG"

    def __init__(self, policy: Any, source: str | None = None) -> None:
        self.policy = policy
        self.source = source
        self.observation_layout = layout_of(policy.spec.obs_scale)

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike[str],
                        bounds: tuple[float, float] = (W_MIN, W_MAX)) -> DeployedPolicyTuner:
        """Load the actor of a `tv train` checkpoint without torch; raises
        `numpy_actor.PolicyFileError` (one line) for a bad file, one whose observation/action
        sizes or observation scalings are not this code's (`env.spaces`: one of its observation
        variants), or one whose action range (``tv train --action-range``; the paper's [40,
        1000] by default) is not inside the controller's W_df ``bounds``."""
        from tv_rl_tuner.rl.numpy_actor import PolicyFileError, PolicySpec, check_spec, load_policy

        policy = load_policy(path)
        variant = observation_name(policy.spec.obs_scale) or "paper"  # else: refused below
        low, high = policy.spec.action_low, policy.spec.action_high
        expected = PolicySpec(OBS_DIM, ACTION_DIM, observation_scale(variant),
                              tuple(OBS_OFFSET), low, high)
        check_spec(policy, expected, path)
        if not float(bounds[0]) <= low < high <= float(bounds[1]):
            raise PolicyFileError(f"{path}: action range [{low}, {high}] is not inside this "
                                  f"tuner's W_df bounds [{bounds[0]}, {bounds[1]}]")
        return cls(policy, source=str(path))

    @property
    def reads_pose(self) -> bool:
        """Whether the policy's input holds the pose ψ, X, Y (the paper's observation) — then
        its W_df depend on where the odometry frame starts (`env.spaces`)."""
        return observation_name(self.policy.spec.obs_scale) in ("paper", None)

    def batch(self, obs: ArrayLike) -> NDArray[np.float64]:
        return self.policy(np.asarray(obs, dtype=np.float64))

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "policy": self.source}


def schedule(tuner: Tuner) -> Any:
    """``tuner`` as a `ClosedLoop.run` W_df: its constant W_df, or ``(agent_step, observation)
    -> W_df`` that carries the tuner's ``observation_layout`` (the loop feeds it that layout)."""
    if tuner.constant:
        return tuner(np.zeros(9))

    def w(_j: int, obs: NDArray[np.float64]) -> NDArray[np.float64]:
        return tuner(obs)

    w.observation_layout = tuner.observation_layout  # type: ignore[attr-defined]
    return w


def load_ga_result(path: str | os.PathLike[str]) -> ConstantTuner:
    """The GA tuner from a `tv ga` result JSON (needs ``best_w_df``: 4 finite numbers)."""
    data = read_ga_result(path)
    return ConstantTuner(data["best_w_df"], name="GA")


def read_ga_result(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The parsed GA result JSON, validated; raises `GAResultError` with the reason."""
    path = Path(path)
    if not path.is_file():
        raise GAResultError(f"GA result not found: {path} (create it with 'tv ga --out {path}')")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise GAResultError(f"GA result {path} is not valid JSON: {exc}") from exc
    if not isinstance(data, dict) or "best_w_df" not in data:
        raise GAResultError(f"GA result {path} lacks the key 'best_w_df'")
    w = data["best_w_df"]
    if (not isinstance(w, list) or len(w) != 4
            or not all(isinstance(v, int | float) and not isinstance(v, bool)
                       and math.isfinite(v) for v in w)):
        raise GAResultError(f"GA result {path}: 'best_w_df' must be 4 finite numbers, got {w!r}")
    if not all(W_MIN <= v <= W_MAX for v in w):
        raise GAResultError(f"GA result {path}: 'best_w_df' {w} outside [{W_MIN}, {W_MAX}]")
    return data
