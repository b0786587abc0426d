"""The deployed DDPG actor without torch: a numpy forward pass from a checkpoint's weights.

A node that only *runs* the policy needs 4 matrix products, not torch (about 1.5 s of start-up
and 190 MB of memory). This module is pure numpy and never imports torch:

* `read_torch_checkpoint` reads a ``torch.save`` file (a zip archive: ``<name>/data.pkl``, a
  pickle whose tensors refer to raw little-endian storages ``<name>/data/<key>``) with a
  restricted unpickler that knows only plain Python, ``collections.OrderedDict`` and
  ``torch._utils._rebuild_tensor_v2`` over float/int storages, so no other code can run;
  tensors come back as numpy arrays. It reads every `tv_rl_tuner.rl.checkpoint` file (the
  deployment file of ``save_actor`` and the full checkpoint of ``save_checkpoint``).
* `NumpyActor` is the actor network of `tv_rl_tuner.rl.networks.Actor`
  (Linear → ReLU → Linear → ReLU → Linear → tanh) in float32, as torch computes it; it equals
  the torch actor to ≤ 4.2e-7 on the observations of closed-loop runs (a different BLAS sums
  the products in a different order), not bit for bit; on inputs far beyond them both are
  ~1e-6 from the exact MLP (``tests/tv_rl_tuner/test_numpy_actor.py``).
* `NumpyPolicy` adds the checkpoint's observation and action scalings: SI observation → W_df.
  `load_policy` refuses, with one line naming the file and the mismatch, a checkpoint whose
  format, observation/action sizes, layer shapes or scalings are not what the caller expects.
"""

from __future__ import annotations

import os
import pickle
import zipfile
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: format tag and version of `tv_rl_tuner.rl.checkpoint` (the same constants; this module
#: must not import that one, which imports torch)
FORMAT = "tv_rl_tuner.ddpg"
FORMAT_VERSION = 1

#: torch storage class name -> numpy dtype of its elements (little-endian, as torch writes)
_STORAGE_DTYPES = {
    "FloatStorage": np.dtype("<f4"),
    "DoubleStorage": np.dtype("<f8"),
    "HalfStorage": np.dtype("<f2"),
    "LongStorage": np.dtype("<i8"),
    "IntStorage": np.dtype("<i4"),
    "ShortStorage": np.dtype("<i2"),
    "CharStorage": np.dtype("i1"),
    "ByteStorage": np.dtype("u1"),
    "BoolStorage": np.dtype("?"),
}


class PolicyFileError(ValueError):
    """A policy checkpoint is missing, unreadable or does not fit what the caller expects; the
    message is one line that names the file."""


@dataclass(frozen=True)
class _Storage:
    """A tensor storage as the pickle names it: element type and archive key."""

    dtype: np.dtype
    key: str


def _rebuild_tensor(storage: NDArray[Any], offset: int, size: Sequence[int],
                    stride: Sequence[int], *_rest: Any) -> NDArray[Any]:
    """``torch._utils._rebuild_tensor_v2`` for numpy: a copy of the strided view."""
    item = storage.itemsize
    if len(size) == 0:
        return storage[offset].copy()
    view = np.lib.stride_tricks.as_strided(storage[offset:], shape=tuple(size),
                                           strides=tuple(s * item for s in stride))
    return np.array(view)


class _Unpickler(pickle.Unpickler):
    """Unpickler of the torch zip format that allows nothing but data (see the module text)."""

    def __init__(self, file: Any, archive: zipfile.ZipFile, root: str) -> None:
        super().__init__(file)
        self._archive, self._root = archive, root
        self._storages: dict[str, NDArray[Any]] = {}

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) == ("collections", "OrderedDict"):
            return OrderedDict
        if (module, name) == ("torch._utils", "_rebuild_tensor_v2"):
            return _rebuild_tensor
        if module == "torch" and name in _STORAGE_DTYPES:
            return _STORAGE_DTYPES[name]
        raise pickle.UnpicklingError(f"{module}.{name} is not allowed in a policy checkpoint")

    def persistent_load(self, pid: Any) -> NDArray[Any]:
        # ('storage', storage_type, key, location, numel)
        if not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] == "storage"
                and isinstance(pid[1], np.dtype)):
            raise pickle.UnpicklingError(f"unsupported persistent id {pid!r}")
        _, dtype, key, _location, numel = pid
        if key not in self._storages:
            raw = self._archive.read(f"{self._root}/data/{key}")
            if len(raw) < numel * dtype.itemsize:
                raise pickle.UnpicklingError(f"storage {key} is truncated")
            self._storages[key] = np.frombuffer(raw, dtype=dtype, count=numel)
        return self._storages[key]


def read_torch_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The dict a ``torch.save`` zip file holds, tensors as numpy arrays, without torch.

    Raises `PolicyFileError` for a missing file, a file that is not a torch zip archive or one
    that holds anything but plain data and tensors.
    """
    path = Path(path)
    if not path.is_file():
        raise PolicyFileError(f"policy checkpoint not found: {path}")
    try:
        with zipfile.ZipFile(path) as archive:
            pkl = [n for n in archive.namelist() if n.endswith("/data.pkl")]
            if len(pkl) != 1:
                raise PolicyFileError(f"{path} is not a torch checkpoint (no data.pkl)")
            root = pkl[0][: -len("/data.pkl")]
            byteorder = f"{root}/byteorder"
            if byteorder in archive.namelist() and archive.read(byteorder) != b"little":
                raise PolicyFileError(f"{path}: big-endian tensors are not supported")
            with archive.open(pkl[0]) as f:
                data = _Unpickler(f, archive, root).load()
    except PolicyFileError:
        raise
    except (OSError, zipfile.BadZipFile, pickle.UnpicklingError, EOFError, KeyError,
            ValueError, TypeError, AttributeError) as exc:
        raise PolicyFileError(f"corrupt or unreadable policy checkpoint {path}: {exc}") from exc
    if not isinstance(data, dict):
        raise PolicyFileError(f"{path} does not hold a dict")
    return data


class NumpyActor:
    """The actor MLP in float32: tanh(L3(relu(L2(relu(L1(x)))))) for x (B, obs_dim).

    Args:
        layers: ``[(W (out, in), b (out,)), ...]`` from input to output, as ``nn.Linear``
            stores them.
    """

    def __init__(self, layers: Sequence[tuple[ArrayLike, ArrayLike]]) -> None:
        self.layers = [(np.ascontiguousarray(w, dtype=np.float32),
                        np.ascontiguousarray(b, dtype=np.float32)) for w, b in layers]
        self._wt = [w.T.copy() for w, _ in self.layers]  # (in, out): x @ W.T as one product
        for i, (w, b) in enumerate(self.layers):
            if w.ndim != 2 or b.shape != (w.shape[0],):
                raise ValueError(f"layer {i}: weight {w.shape} and bias {b.shape} do not fit")
            if i and w.shape[1] != self.layers[i - 1][0].shape[0]:
                raise ValueError(f"layer {i}: input {w.shape[1]} != previous output "
                                 f"{self.layers[i - 1][0].shape[0]}")

    @property
    def obs_dim(self) -> int:
        return self.layers[0][0].shape[1]

    @property
    def action_dim(self) -> int:
        return self.layers[-1][0].shape[0]

    def __call__(self, x: ArrayLike) -> NDArray[np.float32]:
        """Normalised actions (B, action_dim) in [-1, 1] for network inputs x (B, obs_dim)."""
        h = np.asarray(x, dtype=np.float32)
        last = len(self.layers) - 1
        for i, ((_, b), wt) in enumerate(zip(self.layers, self._wt, strict=True)):
            h = h @ wt
            h += b
            if i < last:
                np.maximum(h, 0.0, out=h)
        return np.tanh(h, out=h)


@dataclass(frozen=True)
class PolicySpec:
    """What a deployed policy must be: sizes and scalings (SI observation → network input
    ``(s − obs_offset) / obs_scale``; tanh output → W_df in [action_low, action_high])."""

    obs_dim: int
    action_dim: int
    obs_scale: tuple[float, ...]
    obs_offset: tuple[float, ...]
    action_low: float
    action_high: float


class NumpyPolicy:
    """Greedy deployment policy without torch: SI observation(s) → W_df entries."""

    def __init__(self, actor: NumpyActor, spec: PolicySpec) -> None:
        self.actor, self.spec = actor, spec
        self._scale = np.asarray(spec.obs_scale, dtype=np.float64)
        self._offset = np.asarray(spec.obs_offset, dtype=np.float64)

    def normalised(self, obs: ArrayLike) -> NDArray[np.float64]:
        """Actor output in [-1, 1] for SI observation(s) (obs_dim,) or (N, obs_dim)."""
        obs = np.asarray(obs, dtype=np.float64)
        x = ((obs - self._offset) / self._scale).astype(np.float32)  # = env.spaces scaling
        a = self.actor(x.reshape(-1, x.shape[-1]))
        return a.reshape(*x.shape[:-1], -1).astype(np.float64)

    def __call__(self, obs: ArrayLike) -> NDArray[np.float64]:
        """W_df entries in [action_low, action_high], same leading shape as ``obs``."""
        low, high = self.spec.action_low, self.spec.action_high
        mid, half = 0.5 * (low + high), 0.5 * (high - low)  # = env.spaces.action_to_weights
        return np.clip(mid + half * self.normalised(obs), low, high)


def policy_from_checkpoint(raw: dict[str, Any], path: str | os.PathLike[str] = "<checkpoint>"
                           ) -> NumpyPolicy:
    """The policy of a checkpoint dict (`read_torch_checkpoint`): actor weights + scalings."""
    if raw.get("format") != FORMAT:
        raise PolicyFileError(f"{path} is not a {FORMAT} checkpoint")
    if raw.get("format_version") != FORMAT_VERSION:
        raise PolicyFileError(f"{path} has checkpoint format version "
                              f"{raw.get('format_version')!r}, this code reads {FORMAT_VERSION}")
    config, state = raw.get("config"), raw.get("actor")
    if not isinstance(config, dict) or not isinstance(state, dict):
        raise PolicyFileError(f"{path} lacks the entry 'config' or 'actor'")
    try:
        n = len([k for k in state if k.endswith(".weight")])
        layers = [(state[f"net.{2 * i}.weight"], state[f"net.{2 * i}.bias"]) for i in range(n)]
        actor = NumpyActor(layers)
        spec = PolicySpec(int(config["obs_dim"]), int(config["action_dim"]),
                          tuple(float(v) for v in config["obs_scale"]),
                          tuple(float(v) for v in config["obs_offset"]),
                          float(config["action_low"]), float(config["action_high"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise PolicyFileError(f"{path}: actor or config does not fit: {exc}") from exc
    if (actor.obs_dim, actor.action_dim) != (spec.obs_dim, spec.action_dim):
        raise PolicyFileError(f"{path}: actor maps {actor.obs_dim} -> {actor.action_dim}, its "
                              f"config says {spec.obs_dim} -> {spec.action_dim}")
    return NumpyPolicy(actor, spec)


def check_spec(policy: NumpyPolicy, expected: PolicySpec, path: str | os.PathLike[str]) -> None:
    """Raise `PolicyFileError` (one line) unless ``policy`` has the ``expected`` sizes and
    scalings (to float rounding)."""
    got = policy.spec
    for name in ("obs_dim", "action_dim"):
        if getattr(got, name) != getattr(expected, name):
            raise PolicyFileError(f"{path}: {name} {getattr(got, name)}, this tuner needs "
                                  f"{getattr(expected, name)}")
    for name in ("obs_scale", "obs_offset", "action_low", "action_high"):
        a, b = np.asarray(getattr(got, name)), np.asarray(getattr(expected, name))
        if a.shape != b.shape or not np.allclose(a, b, rtol=1e-12, atol=0.0):
            raise PolicyFileError(f"{path}: {name} {a.tolist()} does not match this tuner's "
                                  f"{b.tolist()}")


def load_policy(path: str | os.PathLike[str], expected: PolicySpec | None = None) -> NumpyPolicy:
    """The deployed policy of a `tv train` checkpoint (``policy.pt`` or a full checkpoint),
    checked against ``expected`` when given; `PolicyFileError` (one line) otherwise."""
    policy = policy_from_checkpoint(read_torch_checkpoint(path), path)
    if expected is not None:
        check_spec(policy, expected, path)
    return policy
