"""Action and observation scalings."""

import numpy as np

from tv_rl_tuner.env.spaces import (
    OBS_SCALE,
    action_to_weights,
    clip_weights,
    scale_observation,
    weights_to_action,
)


def test_bounds_map_exactly():
    w = action_to_weights(np.array([[-1.0, 1.0, -1.0, 1.0]]))
    assert w.tolist() == [[40.0, 1000.0, 40.0, 1000.0]]
    assert weights_to_action(np.array([40.0, 1000.0, 520.0])).tolist() == [-1.0, 1.0, 0.0]


def test_round_trip_both_directions():
    rng = np.random.default_rng(0)
    a = rng.uniform(-1, 1, size=(100, 4))
    np.testing.assert_allclose(weights_to_action(action_to_weights(a)), a, atol=1e-14)
    w = rng.uniform(40, 1000, size=(100, 4))
    np.testing.assert_allclose(action_to_weights(weights_to_action(w)), w, rtol=1e-14)


def test_clip_weights():
    assert clip_weights([0.0, 500.0, 2000.0, 40.0]).tolist() == [40.0, 500.0, 1000.0, 40.0]


def test_observation_scaling_is_elementwise_division():
    s = np.array(OBS_SCALE) * np.arange(1, 10)
    np.testing.assert_allclose(scale_observation(s), np.arange(1, 10), rtol=1e-6)
    assert scale_observation(np.zeros((5, 9))).dtype == np.float32


def test_no_pose_observation_masks_exactly_the_pose():
    import pytest

    from tv_controller.observation import OBS_NAMES
    from tv_rl_tuner.env.spaces import OBSERVATIONS, observation_name, observation_scale

    rng = np.random.default_rng(3)
    obs = rng.normal(size=(50, 9)) * np.array([500, 3000, 400, 30, 1, 3, 0.5, 5e4, 5e4])
    paper = scale_observation(obs, observation_scale("paper"))
    masked = scale_observation(obs, observation_scale("no_pose"))
    pose = [OBS_NAMES.index(n) for n in ("psi", "X", "Y")]
    rest = [i for i in range(9) if i not in pose]
    assert np.all(masked[:, pose] == 0.0)  # exactly: the networks see nothing there
    np.testing.assert_array_equal(masked[:, rest], paper[:, rest])
    for name in OBSERVATIONS:
        assert observation_name(observation_scale(name)) == name
    assert observation_name([2.0] * 9) is None
    with pytest.raises(ValueError, match="unknown observation"):
        observation_scale("nosuch")


def test_no_pose_policy_ignores_the_pose_and_deploys(tmp_path):
    """A no_pose actor (trained or not) gives the same W_df whatever ψ, X, Y are, in both the
    torch and the numpy tuner; a scaling that is none of the variants is refused."""
    import dataclasses

    import pytest

    from tv_rl_tuner.env.spaces import observation_scale
    from tv_rl_tuner.rl.checkpoint import save_actor
    from tv_rl_tuner.rl.ddpg import DDPGAgent, DDPGConfig
    from tv_rl_tuner.rl.numpy_actor import PolicyFileError
    from tv_rl_tuner.tuners import DeployedPolicyTuner, PolicyTuner

    cfg = DDPGConfig(obs_scale=observation_scale("no_pose"), seed=4)
    path = save_actor(tmp_path / "p.pt", DDPGAgent(cfg))
    obs = np.array([80.0, -2500.0, 150.0, 27.0, 0.3, 0.1, 0.08, 120.0, 4.0])
    moved = obs.copy()
    moved[[5, 7, 8]] = [2.5, -3e4, 7e3]  # another odom frame
    other = obs.copy()
    other[0] = 900.0  # a different force error
    for tuner in (PolicyTuner.from_checkpoint(path), DeployedPolicyTuner.from_checkpoint(path)):
        np.testing.assert_array_equal(tuner(moved), tuner(obs))
        assert not np.array_equal(tuner(other), tuner(obs))
    bad = save_actor(tmp_path / "bad.pt", DDPGAgent(dataclasses.replace(
        cfg, obs_scale=(2.0,) * 9)))
    with pytest.raises(PolicyFileError, match="obs_scale .* does not match"):
        DeployedPolicyTuner.from_checkpoint(bad)


def test_tv_train_observation_option():
    import argparse

    from tv_bringup.commands import train as train_cli
    from tv_rl_tuner.env.spaces import OBSERVATIONS

    parser = argparse.ArgumentParser()
    train_cli.add_arguments(parser)
    action = next(a for a in parser._actions if a.dest == "observation")
    assert tuple(action.choices) == tuple(OBSERVATIONS)
    for name, scale in OBSERVATIONS.items():
        cfg = train_cli._config(parser.parse_args(["--out", "x", "--observation", name]))
        assert cfg.obs_scale == scale


def test_shipped_envelope_policy_does_not_depend_on_the_odometry_frame():
    """The recommended configuration's policy is deployed next to stacks whose odom frame starts
    anywhere: its W_df must not change when the pose (ψ, X, Y) does."""
    from tv_rl_tuner.shipped import shipped_policy
    from tv_rl_tuner.tuners import DeployedPolicyTuner

    tuner = DeployedPolicyTuner.from_checkpoint(shipped_policy("envelope"))
    rng = np.random.default_rng(7)
    obs = rng.normal(size=(64, 9)) * np.array([150, 3000, 20, 3, 1, 0.2, 0.1, 200, 20])
    obs[:, 3] += 27.0
    moved = obs.copy()
    moved[:, [5, 7, 8]] += rng.normal(size=(64, 3)) * np.array([3.0, 5e3, 5e3])
    np.testing.assert_array_equal(tuner.batch(moved), tuner.batch(obs))


def test_deployed_tuner_says_whether_it_reads_the_pose():
    from tv_rl_tuner.shipped import PAPER_REPRODUCTION_POLICY, shipped_policy
    from tv_rl_tuner.tuners import DeployedPolicyTuner

    assert not DeployedPolicyTuner.from_checkpoint(shipped_policy("envelope")).reads_pose
    assert DeployedPolicyTuner.from_checkpoint(PAPER_REPRODUCTION_POLICY).reads_pose
