"""Detector noise of the IR and colour cameras.

Laser light speckles: the projector's part of the IR image is multiplied by a unit-mean Gamma
variate per pixel (Landau et al. 2016 fit I·Gamma(4.54, 0.196) to the Kinect; our shape is
chosen so the depth noise that results from matching matches Khoshelham's σ_z ≈ 1.425e-3·z²).
Lamp and room light do not speckle. Then photon (shot) noise with variance ``shot_gain``·value
and read noise of std ``read_sigma`` (image units), as on any CMOS sensor.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DetectorNoise:
    """Noise of one camera, in its own output units (10-bit IR counts, 8-bit RGB).

    Parameters
    ----------
    speckle_shape : float
        Gamma shape k of the multiplicative speckle on laser light (relative std 1/√k); 0: none.
    shot_gain : float
        Variance of photon noise per unit of signal.
    read_sigma : float
        Standard deviation of additive read noise.
    """

    speckle_shape: float = 0.0
    shot_gain: float = 0.5
    read_sigma: float = 1.0

    def apply(self, laser: np.ndarray, other: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Noisy image (float64) from its laser-lit part and its other part (same shape)."""
        laser = np.asarray(laser, dtype=np.float64)
        if self.speckle_shape > 0:
            k = self.speckle_shape
            laser = laser * rng.gamma(k, 1.0 / k, size=laser.shape)
        v = laser + np.asarray(other, dtype=np.float64)
        sigma = np.sqrt(self.shot_gain * np.maximum(v, 0.0) + self.read_sigma ** 2)
        return v + sigma * rng.standard_normal(v.shape)


IR_NOISE = DetectorNoise(speckle_shape=20.0, shot_gain=0.6, read_sigma=1.5)
RGB_NOISE = DetectorNoise(speckle_shape=0.0, shot_gain=0.08, read_sigma=0.6)
