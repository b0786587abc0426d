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
