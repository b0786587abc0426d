"""Checkpoint round trip and clear errors for missing, corrupt and mismatched files."""

import numpy as np
import pytest
import torch

from tv_rl_tuner.env.spaces import OBS_SCALE, scaling_description
from tv_rl_tuner.rl.checkpoint import (
    FORMAT_VERSION,
    CheckpointError,
    load_actor,
    load_checkpoint,
    save_actor,
    save_checkpoint,
)
from tv_rl_tuner.rl.ddpg import DDPGAgent, DDPGConfig, Transition


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A briefly trained agent and its checkpoint path."""
    agent = DDPGAgent(DDPGConfig(seed=2, buffer_size=1000, batch_size=16, learning_starts=16))
    rng = np.random.default_rng(0)
    for _ in range(40):
        obs = rng.standard_normal(9) * np.array(OBS_SCALE)
        agent.observe(Transition(obs, agent.act(obs, True), rng.normal(), obs, False, False))
    path = tmp_path_factory.mktemp("ckpt") / "run" / "agent.pt"
    extra = {"git_rev": "abc123", "seed": 2, "episodes": 3, "scaling": scaling_description()}
    save_checkpoint(path, agent, extra)
    return agent, path


def observations(n: int = 20) -> np.ndarray:
    return np.random.default_rng(1).standard_normal((n, 9)) * np.array(OBS_SCALE)


def test_round_trip_gives_identical_actions_and_state(trained):
    agent, path = trained
    loaded = load_checkpoint(path)
    obs = observations()
    np.testing.assert_array_equal(loaded.agent.act(obs[0], explore=False), agent.act(obs[0], False))
    np.testing.assert_array_equal(load_actor(path)(obs), agent.policy(obs))
    assert loaded.agent.config == agent.config
    assert loaded.extra["git_rev"] == "abc123" and loaded.extra["scaling"]["obs_scale"][0] == 1e3
    assert loaded.progress["updates"] == agent.updates == 25
    assert loaded.agent.noise.sigma == agent.noise.sigma
    for key in ("critic_target", "actor_target"):
        a, b = getattr(agent, key).state_dict(), getattr(loaded.agent, key).state_dict()
        assert all(torch.equal(a[k], b[k]) for k in a)
    step_a = agent.critic_optim.state_dict()["state"][0]["exp_avg_sq"]
    step_b = loaded.agent.critic_optim.state_dict()["state"][0]["exp_avg_sq"]
    assert torch.equal(step_a, step_b)


def test_loaded_agent_keeps_training_like_the_original(trained):
    """The fast update path uses the loaded optimiser state (param groups replaced on load)."""
    import copy

    agent, path = trained
    original = copy.deepcopy(agent)
    loaded = load_checkpoint(path).agent
    loaded.buffer = copy.deepcopy(original.buffer)  # same replay contents and sampler state
    for _ in range(5):
        assert loaded.update() == original.update()
    for key in ("actor", "critic", "actor_target", "critic_target"):
        a, b = getattr(original, key).state_dict(), getattr(loaded, key).state_dict()
        assert all(torch.equal(a[k], b[k]) for k in a)
    state_a = original.actor_optim.state_dict()["state"]
    state_b = loaded.actor_optim.state_dict()["state"]
    assert all(torch.equal(state_a[i]["exp_avg"], state_b[i]["exp_avg"]) for i in state_a)
    assert float(state_b[0]["step"]) == agent.updates + 5


def test_file_is_weights_only_loadable(trained):
    raw = torch.load(trained[1], weights_only=True)
    assert raw["format_version"] == FORMAT_VERSION


def test_load_actor_does_not_need_optimisers(trained, tmp_path):
    raw = torch.load(trained[1], weights_only=True)
    for key in ("critic", "actor_target", "critic_target", "actor_optim", "critic_optim"):
        del raw[key]
    torch.save(raw, tmp_path / "actor_only.pt")
    obs = observations()
    np.testing.assert_array_equal(
        load_actor(tmp_path / "actor_only.pt")(obs), trained[0].policy(obs)
    )
    with pytest.raises(CheckpointError, match="lacks the entry 'critic'"):
        load_checkpoint(tmp_path / "actor_only.pt")


def test_missing_file(tmp_path):
    with pytest.raises(CheckpointError, match="not found"):
        load_actor(tmp_path / "nope.pt")


def test_truncated_file(trained, tmp_path):
    data = trained[1].read_bytes()
    (tmp_path / "cut.pt").write_bytes(data[: len(data) // 2])
    for loader in (load_actor, load_checkpoint):
        with pytest.raises(CheckpointError, match="corrupt"):
            loader(tmp_path / "cut.pt")


def test_garbage_file(tmp_path):
    (tmp_path / "junk.pt").write_bytes(b"\x00garbage" * 100)
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(tmp_path / "junk.pt")


def test_wrong_format_version(trained, tmp_path):
    raw = torch.load(trained[1], weights_only=True)
    raw["format_version"] = FORMAT_VERSION + 1
    torch.save(raw, tmp_path / "future.pt")
    with pytest.raises(CheckpointError, match="format version"):
        load_actor(tmp_path / "future.pt")


def test_not_a_ddpg_checkpoint(tmp_path):
    torch.save({"weights": torch.zeros(3)}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="not a tv_rl_tuner.ddpg checkpoint"):
        load_actor(tmp_path / "other.pt")


def test_mismatched_dims(tmp_path):
    small = DDPGAgent(
        DDPGConfig(
            obs_dim=5, obs_scale=(1.0,) * 5, obs_offset=(0.0,) * 5, action_dim=3, buffer_size=10
        )
    )
    save_checkpoint(tmp_path / "small.pt", small, {})
    with pytest.raises(CheckpointError, match="observation dim 5, expected 9"):
        load_actor(tmp_path / "small.pt")
    with pytest.raises(CheckpointError, match="action dim 3, expected 4"):
        load_checkpoint(tmp_path / "small.pt", obs_dim=5)
    assert load_actor(tmp_path / "small.pt", obs_dim=None, action_dim=None).config.obs_dim == 5


def test_weights_not_fitting_config(trained, tmp_path):
    raw = torch.load(trained[1], weights_only=True)
    raw["actor"]["net.0.weight"] = torch.zeros(100, 7)
    torch.save(raw, tmp_path / "bad_shape.pt")
    with pytest.raises(CheckpointError, match="'actor' does not fit"):
        load_actor(tmp_path / "bad_shape.pt")


def test_extra_must_be_plain_data(trained, tmp_path):
    with pytest.raises(TypeError, match="float64"):
        save_checkpoint(tmp_path / "x.pt", trained[0], {"best": np.float64(1.0)})
    assert not (tmp_path / "x.pt").exists()


def test_save_actor_is_small_and_loads(trained, tmp_path):
    agent, full = trained
    path = save_actor(tmp_path / "policy.pt", agent, {"seed": 2})
    obs = observations()
    np.testing.assert_array_equal(load_actor(path)(obs), agent.policy(obs))
    assert path.stat().st_size < full.stat().st_size / 5
    with pytest.raises(CheckpointError, match="lacks the entry"):
        load_checkpoint(path)
