"""Bayer GRBG layout and the detector noise model."""
import numpy as np
import pytest

from sim.bayer import demosaic_grbg, mosaic_grbg
from sim.noise import DetectorNoise
from tests import seeds


def test_grbg_layout_and_demosaic():
    rgb = np.zeros((8, 8, 3), np.uint8)
    rgb[..., 0], rgb[..., 1], rgb[..., 2] = 200, 100, 30
    b = mosaic_grbg(rgb)
    assert b[0, 0] == 100 and b[0, 1] == 200 and b[1, 0] == 30 and b[1, 1] == 100  # G R / B G
    np.testing.assert_array_equal(demosaic_grbg(b)[2:-2, 2:-2], rgb[2:-2, 2:-2])
    with pytest.raises(ValueError, match="even"):
        mosaic_grbg(np.zeros((7, 8, 3)))
    with pytest.raises(ValueError, match="8-bit Bayer"):
        demosaic_grbg(np.zeros((8, 8), np.uint16))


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
