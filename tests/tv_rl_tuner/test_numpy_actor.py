"""The deployed actor without torch (`tv_rl_tuner.rl.numpy_actor`): equal to the torch actor to
1e-6 on the observations of closed-loop runs and within float32's reach of the exact (float64)
MLP on wide random ones, read from both checkpoint files, refused with one line when it does not
fit; the tuner node in mode policy imports neither torch nor numba and stays under 150 MB."""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from tv_rl_tuner.env.spaces import OBS_OFFSET, OBS_SCALE, W_MAX, W_MIN
from tv_rl_tuner.rl.checkpoint import load_actor, save_actor, save_checkpoint
from tv_rl_tuner.rl.ddpg import DDPGAgent, DDPGConfig
from tv_rl_tuner.rl.numpy_actor import (
    PolicyFileError,
    PolicySpec,
    load_policy,
    read_torch_checkpoint,
)
from tv_rl_tuner.shipped import SHIPPED_POLICY
from tv_rl_tuner.tuners import DeployedPolicyTuner, PolicyTuner

SPEC = PolicySpec(9, 4, OBS_SCALE, OBS_OFFSET, W_MIN, W_MAX)


def observations(n: int = 5000, seed: int = 0) -> np.ndarray:
    """Random SI observations over (and beyond) the range a run visits."""
    rng = np.random.default_rng(seed)
    scale = np.array([3e3, 3e3, 3e3, 30.0, 5.0, 1.0, 1.0, 500.0, 500.0])
    return rng.normal(size=(n, 9)) * scale + np.array([0, 0, 0, 28.0, 0, 0, 0, 200.0, 0])


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A fresh (randomly initialised) agent saved both ways."""
    agent = DDPGAgent(DDPGConfig(seed=5, buffer_size=100))
    root = tmp_path_factory.mktemp("numpy_actor")
    return {"policy": save_actor(root / "policy.pt", agent),
            "checkpoint": save_checkpoint(root / "checkpoint.pt", agent)}


def run_observations(policy) -> np.ndarray:
    """The observations (N, 9) of every control step of closed-loop runs with ``policy``."""
    from tv_controller.closed_loop import ClosedLoop
    from tv_controller.trace import T_ERR, T_STATE

    loop, rows = ClosedLoop(), []
    for mu, v0, scenario in ((0.4, 27.8, "paper"), (0.6, 36.1, "paper"), (0.3, 22.2, "ood")):
        trace, _ = loop.run(mu, v0, scenario, w_df=lambda _j, o: policy(o))
        rows.append(np.concatenate([trace.data[:, T_ERR:T_ERR + 3],
                                    trace.data[:, T_STATE:T_STATE + 6]], axis=1))
    return np.concatenate(rows)


def exact_actor(policy, obs: np.ndarray) -> np.ndarray:
    """The actor MLP of the numpy policy's float32 weights evaluated in float64."""
    h = ((obs - policy._offset) / policy._scale).astype(np.float32).astype(np.float64)
    for i, (w, b) in enumerate(policy.actor.layers):
        h = h @ w.astype(np.float64).T + b.astype(np.float64)
        if i < len(policy.actor.layers) - 1:
            h = np.maximum(h, 0.0)
    return np.tanh(h)


@pytest.mark.parametrize("which", ["shipped", "policy", "checkpoint"])
def test_numpy_actor_equals_torch_actor(files: dict[str, Path], which: str) -> None:
    path = SHIPPED_POLICY if which == "shipped" else files[which]
    torch_policy = load_actor(path)
    numpy_policy = load_policy(path, SPEC)
    # on what a run visits: equal to 1e-6 (tanh output), W_df to 480 × that
    obs = run_observations(numpy_policy)
    np.testing.assert_allclose(numpy_policy.normalised(obs), torch_policy.normalised(obs),
                               rtol=0, atol=1e-6)
    w_np, w_torch = DeployedPolicyTuner.from_checkpoint(path).batch(obs), \
        PolicyTuner.from_checkpoint(path).batch(obs)
    np.testing.assert_allclose(w_np, w_torch, rtol=0, atol=480 * 1e-6)
    one = obs[17]
    np.testing.assert_allclose(numpy_policy(one), torch_policy(one), rtol=0, atol=480 * 1e-6)
    # far beyond it (random, forces to ±1e4 N): both float32 products stay within float32's
    # reach of the exact MLP (measured: 1.1e-6 and 1.3e-6 on an AMD EPYC; BLAS kernels differ
    # between CPUs), so neither is the other's approximation
    wide = observations()
    exact = exact_actor(numpy_policy, wide)
    np.testing.assert_allclose(numpy_policy.normalised(wide), exact, rtol=0, atol=4e-6)
    np.testing.assert_allclose(torch_policy.normalised(wide), exact, rtol=0, atol=4e-6)


def test_reader_gives_the_tensors_torch_saved(files: dict[str, Path]) -> None:
    import torch

    raw = read_torch_checkpoint(files["checkpoint"])
    ref = torch.load(files["checkpoint"], map_location="cpu", weights_only=True)
    assert raw["config"] == ref["config"]
    for key in ("actor", "critic_target"):
        for name, tensor in ref[key].items():
            np.testing.assert_array_equal(raw[key][name], tensor.numpy())
            assert raw[key][name].dtype == np.float32


def _rewrite_config(src: Path, dst: Path, **changes: object) -> Path:
    import torch

    raw = torch.load(src, map_location="cpu", weights_only=True)
    raw["config"].update(changes)
    torch.save(raw, dst)
    return dst


@pytest.mark.parametrize(("changes", "message"), [
    ({"obs_scale": [1.0] * 9}, "obs_scale"),
    ({"obs_offset": [1.0] * 9}, "obs_offset"),
    ({"action_low": 30.0}, "action range"),
    ({"action_high": 1100.0}, "action range"),
])
def test_mismatched_scaling_is_refused_in_one_line(files: dict[str, Path], tmp_path: Path,
                                                   changes: dict, message: str) -> None:
    bad = _rewrite_config(files["policy"], tmp_path / "bad.pt", **changes)
    with pytest.raises(PolicyFileError, match=message) as err:
        DeployedPolicyTuner.from_checkpoint(bad)
    assert "\n" not in str(err.value) and str(bad) in str(err.value)


def test_narrower_action_range_is_deployed_with_its_own_map(tmp_path: Path) -> None:
    """A policy trained with ``--action-range 40,160`` (inside the controller's [40, 1000]) is
    accepted by the deployed tuner and maps its tanh output onto [40, 160]: W = 100 + 60·a,
    computed here from the exact MLP, and equal to the torch actor's W_df."""
    agent = DDPGAgent(DDPGConfig(seed=5, buffer_size=100, action_low=40.0, action_high=160.0))
    path = save_actor(tmp_path / "narrow.pt", agent)
    deployed = DeployedPolicyTuner.from_checkpoint(path)
    obs = observations(500)
    w = deployed.batch(obs)
    np.testing.assert_allclose(w, 100.0 + 60.0 * exact_actor(deployed.policy, obs), rtol=0,
                               atol=60 * 4e-6)
    np.testing.assert_allclose(w, PolicyTuner.from_checkpoint(path).batch(obs), rtol=0,
                               atol=60 * 4e-6)
    assert w.min() >= 40.0 and w.max() <= 160.0
    with pytest.raises(PolicyFileError, match=r"action range \[40.0, 160.0\] is not inside"):
        DeployedPolicyTuner.from_checkpoint(path, (50.0, 1000.0))


def test_mismatched_sizes_are_refused(tmp_path: Path) -> None:
    agent = DDPGAgent(DDPGConfig(obs_dim=7, obs_scale=(1.0,) * 7, obs_offset=(0.0,) * 7,
                                 buffer_size=10))
    path = save_actor(tmp_path / "seven.pt", agent)
    with pytest.raises(PolicyFileError, match="obs_dim 7, this tuner needs 9"):
        DeployedPolicyTuner.from_checkpoint(path)
    assert load_policy(path).spec.obs_dim == 7  # without expectations it loads


def test_bad_files_are_refused(tmp_path: Path) -> None:
    with pytest.raises(PolicyFileError, match="not found"):
        load_policy(tmp_path / "missing.pt")
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a zip")
    with pytest.raises(PolicyFileError, match="corrupt or unreadable"):
        load_policy(garbage)
    evil = tmp_path / "evil.pt"  # a pickle that would run code must not be unpickled
    with zipfile.ZipFile(evil, "w") as z:
        z.writestr("evil/data.pkl", pickle.dumps(os.getcwd))
    with pytest.raises(PolicyFileError, match="not allowed"):
        load_policy(evil)


_NODE = """
import json, sys
from tv_rl_tuner import tuner_main
tuner_main.configure_process()
import rclpy
from tv_msgs.msg import VehicleState
from tv_rl_tuner.node import TunerNode
rclpy.init(args=["tv_tuner", "--ros-args", "-p", "mode:=policy"])
node = TunerNode()
w = node.tuner(node.observation(VehicleState(vx=27.0), None))
rss = [int(l.split()[1]) for l in open("/proc/self/status") if l.startswith("VmHWM")][0]
print(json.dumps({"modules": sorted(m for m in sys.modules
                                    if m.split(".")[0] in ("torch", "numba", "llvmlite")),
                  "peak_rss_mb": rss / 1024, "w_df": w.tolist()}))
"""


def test_tuner_node_in_policy_mode_imports_neither_torch_nor_numba() -> None:
    res = subprocess.run([sys.executable, "-c", _NODE], capture_output=True, text=True,
                         timeout=120, env={k: v for k, v in os.environ.items() if k != "TV_JIT"})
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout.splitlines()[-1])
    assert out["modules"] == []
    assert out["peak_rss_mb"] <= 150.0
    assert all(W_MIN <= w <= W_MAX for w in out["w_df"])
