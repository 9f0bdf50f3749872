"""The Kinect's colour camera delivers Bayer GRBG (even rows G R G R…, odd rows B G B G…)."""
from __future__ import annotations

import cv2
import numpy as np

from calib.checks import check_image
from calib.errors import ImageInputError

# OpenCV names Bayer codes by the 2×2 block starting at the second row and column, so the
# GRBG layout (first row G R) is its "BayerGB" family; tests/test_sim_bayer.py pins this.
_DEMOSAIC_GRBG = cv2.COLOR_BayerGB2RGB


def mosaic_grbg(rgb: np.ndarray) -> np.ndarray:
    """Bayer GRBG image (H, W) from an RGB image (H, W, 3) of the same dtype."""
    rgb = check_image(np.asarray(rgb), channels=3, what="an RGB image")
    if rgb.shape[0] % 2 or rgb.shape[1] % 2:
        raise ImageInputError(f"expected an RGB image (H, W, 3) with even H and W, found {rgb.shape}")
    out = np.empty(rgb.shape[:2], dtype=rgb.dtype)
    out[0::2, 0::2] = rgb[0::2, 0::2, 1]  # G
    out[0::2, 1::2] = rgb[0::2, 1::2, 0]  # R
    out[1::2, 0::2] = rgb[1::2, 0::2, 2]  # B
    out[1::2, 1::2] = rgb[1::2, 1::2, 1]  # G
    return out


def demosaic_grbg(bayer: np.ndarray) -> np.ndarray:
    """RGB image (H, W, 3) uint8 from a GRBG Bayer image (H, W) uint8 (OpenCV bilinear)."""
    bayer = check_image(np.asarray(bayer), channels=1, dtype=np.uint8, what="an 8-bit Bayer image")
    return cv2.cvtColor(bayer, _DEMOSAIC_GRBG)
