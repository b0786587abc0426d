"""Safe DDPG checkpoints: tensors and plain python only, loadable with ``weights_only=True``.

Layout (a dict saved with ``torch.save``)::

    format          "tv_rl_tuner.ddpg"
    format_version  FORMAT_VERSION
    config          dataclasses.asdict(DDPGConfig)
    actor, critic, actor_target, critic_target      module state dicts
    actor_optim, critic_optim                       optimiser state dicts
    progress        {"agent_steps", "updates", "noise_sigma"}
    extra           caller's plain-python dict (git revision, seed, scalings, episodes, …)

The replay buffer and the RNG states are not saved: a checkpoint is for evaluation, deployment
and warm starts, not for bit-exact resumption.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from tv_rl_tuner.env.spaces import ACTION_DIM, OBS_DIM
from tv_rl_tuner.rl.ddpg import AGENT_STATE_KEYS, ActorPolicy, DDPGAgent, DDPGConfig
from tv_rl_tuner.rl.networks import Actor

FORMAT = "tv_rl_tuner.ddpg"
FORMAT_VERSION = 1
_PLAIN = (str, int, float, bool, type(None))


class CheckpointError(RuntimeError):
    """A checkpoint is missing, unreadable, or does not match what the caller expects."""


@dataclass(frozen=True)
class LoadedCheckpoint:
    """A restored agent plus the checkpoint's ``progress`` and caller ``extra`` dicts."""

    agent: DDPGAgent
    progress: dict[str, Any]
    extra: dict[str, Any]


def save_checkpoint(
    path: str | os.PathLike[str], agent: DDPGAgent, extra: dict | None = None
) -> Path:
    """Write ``agent`` (networks, targets, optimisers, config) and ``extra`` atomically to ``path``.

    ``extra`` must hold only str/int/float/bool/None, lists, tuples, str-keyed dicts and tensors
    (numpy scalars/arrays are rejected: convert them with ``.tolist()``/``float()``).
    """
    extra = dict(extra or {})
    _check_plain(extra, "extra")
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "config": dataclasses.asdict(agent.config),
        **agent.state_dict(),
        "extra": extra,
    }
    return _write(path, payload)


def _write(path: str | os.PathLike[str], payload: dict[str, Any]) -> Path:
    """``torch.save`` to a temporary sibling, then atomically rename onto ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)
    return path


def save_actor(path: str | os.PathLike[str], agent: DDPGAgent, extra: dict | None = None,
               actor_state: dict | None = None) -> Path:
    """Write a small deployment file (config + actor + ``extra``) readable by :func:`load_actor`;
    ``actor_state``: another state dict of the agent's actor (a selected checkpoint's)."""
    extra = dict(extra or {})
    _check_plain(extra, "extra")
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "config": dataclasses.asdict(agent.config),
        "actor": agent.actor.state_dict() if actor_state is None else actor_state,
        "extra": extra,
    }
    return _write(path, payload)


def load_checkpoint(
    path: str | os.PathLike[str],
    obs_dim: int | None = OBS_DIM,
    action_dim: int | None = ACTION_DIM,
) -> LoadedCheckpoint:
    """Restore a full agent; ``obs_dim``/``action_dim`` are checked unless None."""
    raw = _read(path)
    config = _config(raw, path, obs_dim, action_dim)
    agent = DDPGAgent(config)
    for key in AGENT_STATE_KEYS:
        _load_state(getattr(agent, key), _field(raw, key, path), path, key)
    progress = dict(_field(raw, "progress", path))
    agent.load_progress(progress)
    return LoadedCheckpoint(agent, progress, dict(raw.get("extra", {})))


def load_actor(
    path: str | os.PathLike[str],
    obs_dim: int | None = OBS_DIM,
    action_dim: int | None = ACTION_DIM,
) -> ActorPolicy:
    """Greedy deployment policy (actor + scalings) only; optimiser state is not needed."""
    raw = _read(path)
    config = _config(raw, path, obs_dim, action_dim)
    actor = Actor(config.obs_dim, config.action_dim, config.hidden)
    _load_state(actor, _field(raw, "actor", path), path, "actor")
    return ActorPolicy(actor.eval(), config)


def read_extra(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The caller's ``extra`` dict of a checkpoint (validates the format only)."""
    return dict(_read(path).get("extra", {}))


def _read(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Load the raw dict safely and check the format tag and version."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint not found: {path}")
    try:
        raw = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for truncated / garbage files
        raise CheckpointError(
            f"not a tv checkpoint: {path} (corrupt or unreadable: {_load_failure(exc)})") from exc
    if not isinstance(raw, dict) or raw.get("format") != FORMAT:
        raise CheckpointError(
            f"not a tv checkpoint: {path} (not a {FORMAT} checkpoint: no format tag)")
    version = raw.get("format_version")
    if version != FORMAT_VERSION:
        raise CheckpointError(
            f"{path} has checkpoint format version {version!r}, this code reads {FORMAT_VERSION}"
        )
    return raw


def _load_failure(exc: BaseException) -> str:
    """One line on why ``torch.load`` failed (its weights-only text is a page long)."""
    import pickle

    if isinstance(exc, pickle.UnpicklingError):
        return "not a file written by torch.save with tensors and plain data only"
    if isinstance(exc, EOFError):
        return "empty or cut off"
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


def _field(raw: dict[str, Any], key: str, path: str | os.PathLike[str]) -> Any:
    """``raw[key]`` or a CheckpointError naming the missing entry."""
    if key not in raw:
        raise CheckpointError(f"{path} lacks the entry {key!r}")
    return raw[key]


def _config(
    raw: dict[str, Any],
    path: str | os.PathLike[str],
    obs_dim: int | None,
    action_dim: int | None,
) -> DDPGConfig:
    """Rebuild the DDPGConfig and check the expected dimensions."""
    fields = dict(_field(raw, "config", path))
    try:
        for name in ("obs_scale", "obs_offset"):
            fields[name] = tuple(fields[name])
        config = DDPGConfig(**fields)
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path} has an invalid DDPG config: {exc}") from exc
    if obs_dim is not None and config.obs_dim != obs_dim:
        raise CheckpointError(f"{path}: observation dim {config.obs_dim}, expected {obs_dim}")
    if action_dim is not None and config.action_dim != action_dim:
        raise CheckpointError(f"{path}: action dim {config.action_dim}, expected {action_dim}")
    return config


def _load_state(target: Any, state: Any, path: str | os.PathLike[str], key: str) -> None:
    """``target.load_state_dict(state)`` with shape/key errors turned into CheckpointError."""
    try:
        target.load_state_dict(state)
    except (RuntimeError, KeyError, ValueError, TypeError) as exc:
        reason = " ".join(str(exc).split())  # torch lists every mismatch on its own line
        raise CheckpointError(f"{path}: entry {key!r} does not fit the network: {reason}") \
            from exc


def _check_plain(value: Any, where: str) -> None:
    """Reject values that ``torch.load(weights_only=True)`` could not read back."""
    if type(value) in _PLAIN or isinstance(value, torch.Tensor):
        return
    if type(value) in (list, tuple):
        for i, item in enumerate(value):
            _check_plain(item, f"{where}[{i}]")
    elif type(value) is dict:
        for k, item in value.items():
            if type(k) is not str:
                raise TypeError(f"{where}: keys must be str, got {k!r}")
            _check_plain(item, f"{where}[{k!r}]")
    else:
        raise TypeError(f"{where}: {type(value).__name__} is not checkpoint-safe plain data")
