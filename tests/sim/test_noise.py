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
