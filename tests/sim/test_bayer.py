"""The Bayer GRBG layout: the mosaic's sample order, the demosaic's round trip, bad input."""
import numpy as np
import pytest

from sim.bayer import demosaic_grbg, mosaic_grbg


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
