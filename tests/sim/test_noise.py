"""The detector noise model: speckle of unit mean and set spread, shot and read noise in
quadrature, seeded. (The Bayer layout: test_bayer.py.)"""
import numpy as np
import pytest

from sim.noise import DetectorNoise, unit_gamma
from tests import seeds


def test_speckle_is_unit_mean_with_the_set_spread():
    n = DetectorNoise(speckle_shape=20.0, shot_gain=0.0, read_sigma=0.0)
    laser = np.full(200_000, 100.0)
    out = n.apply(laser, np.zeros_like(laser), seeds.rng(0))
    assert out.mean() == pytest.approx(100.0, rel=0.01)
    assert out.std() / 100.0 == pytest.approx(1 / np.sqrt(20.0), rel=0.03)
    # lamp light does not speckle; shot + read noise add in quadrature
    n2 = DetectorNoise(speckle_shape=20.0, shot_gain=0.5, read_sigma=2.0)
    out = n2.apply(np.zeros_like(laser), laser, seeds.rng(0))
    assert out.std() == pytest.approx(np.sqrt(0.5 * 100 + 4), rel=0.03)


def test_noise_is_seeded():
    n = DetectorNoise(10.0, 0.5, 1.0)
    a = n.apply(np.ones(100), np.ones(100), seeds.rng(5))
    b = n.apply(np.ones(100), np.ones(100), seeds.rng(5))
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("k", [2.0, 3.0, 300.0])
def test_unit_gamma_has_mean_1_std_1_over_root_k_and_the_gamma_quantiles(k):
    """Below k = 3 NumPy's own Gamma; from 3 the Wilson–Hilferty cube, its quantiles within 0.5 %
    of Gamma(k, 1/k)'s (scipy.stats.gamma gives them)."""
    from scipy.stats import gamma
    g = unit_gamma(k, 400_000, seeds.rng(1))
    assert g.mean() == pytest.approx(1.0, abs=0.005)
    assert g.std() == pytest.approx(1 / np.sqrt(k), rel=0.01)
    q = [0.05, 0.25, 0.5, 0.75, 0.95]
    assert np.allclose(np.quantile(g, q), gamma.ppf(q, k, scale=1 / k), rtol=0.005 + 0.01 / np.sqrt(k))


def _apply_definition(n: DetectorNoise, laser, other, rng):
    """The noise as NumPy steps (the compiled pass of sim.noise_loops must give their bits)."""
    laser = np.asarray(laser, dtype=np.float32)
    if n.speckle_shape > 0:
        laser = laser * unit_gamma(n.speckle_shape, laser.shape, rng)
    v = laser + np.asarray(other, dtype=np.float32)
    sigma = np.sqrt(np.float32(n.shot_gain) * np.maximum(v, 0.0) + np.float32(n.read_sigma ** 2))
    return v + sigma * rng.standard_normal(v.shape, dtype=np.float32)


@pytest.mark.parametrize("k", [0.0, 2.0, 3.0, 300.0])
def test_the_compiled_noise_is_the_numpy_steps_bit_for_bit(k):
    """Values and counts (the IR stream's 10 bits, the colour's 1/16 steps) equal the NumPy steps'
    on light from below 0 to past the top, with zeros, and the generator ends where theirs does."""
    rng = seeds.rng(2)
    laser = rng.uniform(-50.0, 900.0, (60, 70)).astype(np.float32)
    other = rng.uniform(-60.0, 300.0, (60, 70)).astype(np.float32)
    laser[0, :10] = 0.0
    other[0, :5] = 0.0
    other[1, :5] = -0.0
    n = DetectorNoise(k, 0.3, 0.5)
    a, b = seeds.rng(7), seeds.rng(7)
    want = _apply_definition(n, laser, other, a)
    got = n.apply(laser, other, b)
    np.testing.assert_array_equal(got.view(np.uint32), want.view(np.uint32))
    assert a.random() == b.random()
    for top, steps in ((1023, 1), (4095, 16)):
        want = np.clip(np.rint(_apply_definition(n, laser, other, seeds.rng(8)) * steps), 0, top).astype(np.uint16)
        got = n.counts(laser, other, seeds.rng(8), top, steps)
        assert got.dtype == np.uint16 and (got == top).any() and (got == 0).any()
        np.testing.assert_array_equal(got, want)


def test_counts_round_half_to_even_and_clip_as_the_stream_does():
    """A detector without noise: the counts are the light itself, rounded half to even (NumPy's
    rint) and clipped to 0 … top."""
    n = DetectorNoise(0.0, 0.0, 0.0)
    light = np.array([-3.0, -0.5, 0.5, 1.5, 2.5, 2.4999998, 1022.5, 1023.5, 5000.0], np.float32)
    np.testing.assert_array_equal(n.counts(light, np.zeros_like(light), seeds.rng(0), 1023),
                                  [0, 0, 0, 2, 2, 2, 1022, 1023, 1023])
    np.testing.assert_array_equal(n.counts(light / 16, np.zeros_like(light), seeds.rng(0), 4095, steps=16),
                                  [0, 0, 0, 2, 2, 2, 1022, 1024, 4095])
