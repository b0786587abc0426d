"""OU noise: recursion, σ decay and stationary variance against closed forms."""

import numpy as np
import pytest

from tv_rl_tuner.rl.noise import OUNoise

THETA, TS, SIGMA0, DECAY = 0.15, 0.5, 30.0, 1e-3


def closed_form(normals: np.ndarray) -> np.ndarray:
    """x_k = Σ_{j<k} (1 − θTs)^{k−1−j} σ_j √Ts ε_j with σ_j = σ0 (1 − d)^j, x_0 = 0."""
    k = normals.shape[0]
    sigma = SIGMA0 * (1.0 - DECAY) ** np.arange(k)
    a = 1.0 - THETA * TS
    out = np.empty_like(normals)
    for i in range(k):
        j = np.arange(i + 1)
        w = (a ** (i - j)) * sigma[j] * np.sqrt(TS)
        out[i] = np.tensordot(w, normals[: i + 1], axes=1)
    return out


def test_samples_equal_closed_form_with_same_normals():
    shape, k = (3, 4), 50
    noise = OUNoise(shape, rng=np.random.default_rng(7))
    got = np.stack([noise.sample() for _ in range(k)])
    normals = np.random.default_rng(7).standard_normal((k, *shape))
    np.testing.assert_allclose(got, closed_form(normals), rtol=1e-12, atol=1e-10)


def test_sigma_decays_geometrically_after_each_sample():
    noise = OUNoise((1, 4), rng=0)
    assert noise.sigma == SIGMA0  # the first sample uses σ0
    for _ in range(1234):
        noise.sample()
    assert noise.sigma == pytest.approx(SIGMA0 * (1 - DECAY) ** 1234, rel=1e-12)


def test_sigma_floor_and_reset_keeps_sigma():
    noise = OUNoise((2, 4), sigma_decay=0.5, sigma_min=2.0, rng=0)
    for _ in range(10):
        noise.sample()
    assert noise.sigma == 2.0
    noise.reset()
    assert np.all(noise.x == 0.0) and noise.sigma == 2.0


def test_reset_mask_resets_only_selected_rows():
    noise = OUNoise((3, 4), rng=1)
    noise.sample()
    before = noise.x.copy()
    noise.reset(np.array([False, True, False]))
    assert np.all(noise.x[1] == 0.0)
    np.testing.assert_array_equal(noise.x[[0, 2]], before[[0, 2]])


def test_stationary_variance_for_constant_sigma():
    noise = OUNoise((20_000, 4), sigma_decay=0.0, rng=3)
    for _ in range(300):  # (1 − θTs)^300 ≈ 7e-11: the start is forgotten
        x = noise.sample()
    expected = SIGMA0**2 * TS / (1.0 - (1.0 - THETA * TS) ** 2)
    assert x.var() == pytest.approx(expected, rel=0.03)
    assert abs(x.mean()) < 0.05 * np.sqrt(expected)


def test_same_seed_same_noise():
    a, b = OUNoise((2, 4), rng=5), OUNoise((2, 4), rng=5)
    np.testing.assert_array_equal(a.sample(), b.sample())
    assert not np.array_equal(OUNoise((2, 4), rng=6).sample(), OUNoise((2, 4), rng=5).sample())
