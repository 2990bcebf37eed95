"""Band-limited white noise: the two modes, seeding, hold time (docs/model.md section 3)."""
import numpy as np
import pytest

from contibot_model.disturbance import DEFAULT_SIGMA, BandLimitedNoise


def disturbances(noise, forces, dt=0.001, steps=200):
    """The disturbance the noise adds to a sequence of commanded forces, one per step."""
    noise.reset()
    return np.array([np.subtract(noise.apply(k * dt, list(f)), f) for k, f in zip(range(steps), forces)])


def test_additive_noise_is_one_sequence_whatever_the_forces():
    rng = np.random.default_rng(0)
    quiet = np.zeros((200, 6))
    busy = rng.normal(0.0, 50.0, (200, 6))
    a = disturbances(BandLimitedNoise(0.4, seed=7), quiet)
    b = disturbances(BandLimitedNoise(0.4, seed=7), busy)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)          # even where u = 0
    # level x sigma x n, n drawn at 0, 10, 20 ... ms from the seed and held in between.
    n = np.random.default_rng(7).standard_normal((20, 6))
    expected = 0.4 * np.asarray(DEFAULT_SIGMA) * np.repeat(n, 10, axis=0)
    np.testing.assert_allclose(a, expected, rtol=1e-12, atol=0)
    other = disturbances(BandLimitedNoise(0.4, seed=8), quiet)
    assert not np.allclose(a, other)


def test_multiplicative_noise_scales_with_each_force():
    forces = np.tile([10.0, -20.0, 0.0, 5.0, -1.0, 2.0], (200, 1))
    d = disturbances(BandLimitedNoise(0.4, seed=7, mode="multiplicative"), forces)
    n = np.repeat(np.random.default_rng(7).standard_normal((20, 6)), 10, axis=0)
    np.testing.assert_allclose(d, 0.4 * np.abs(forces) * n, rtol=1e-12)
    assert np.all(d[:, 2] == 0.0)                                   # vanishes where u = 0


def test_level_sigma_and_statistics():
    noise = BandLimitedNoise(1.5, sample_time=0.002, seed=1, sigma=[1, 2, 3, 4, 5, 6])
    d = np.array([noise.apply(k * 0.002, [0.0] * 6) for k in range(20000)])
    np.testing.assert_allclose(d.std(axis=0), 1.5 * np.arange(1, 7), rtol=0.03)
    assert BandLimitedNoise(0.0, seed=1).apply(0.0, [1.0] * 6) == [1.0] * 6


@pytest.mark.parametrize("kwargs, what", [({"mode": "relative"}, "mode"), ({"sigma": [1.0] * 5}, "sigma"),
                                          ({"sigma": [1, 1, 1, 1, 1, 0]}, "sigma"), ({"level": -0.1}, "level"),
                                          ({"sample_time": 0.0}, "sample_time")])
def test_bad_settings_are_refused_with_their_name(kwargs, what):
    args = {"level": 0.4, **kwargs}
    with pytest.raises(ValueError, match=what):
        BandLimitedNoise(**args)
