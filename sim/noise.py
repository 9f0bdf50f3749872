"""Detector noise of the IR and colour cameras.

Laser light speckles: the projector's part of the IR image is multiplied by a unit-mean Gamma
variate per pixel (Landau et al. 2016 fit I·Gamma(4.54, 0.196) to a Kinect's IR intensities,
which mixes the dots' own spread with the speckle; our shape is chosen so the depth noise that
results from matching, with the projector's glow under the dots and the matcher's albedo pass,
matches the plane-fit σ of a real unit on a flat wall: shape 300 gives 1.02 × Khoshelham's
σ_z ≈ 1.425e-3·z² at 2.67 m, the real unit 1.02 × — 60, chosen before the albedo pass, gave
1.20 ×; docs/fidelity.md). Lamp and room light do not speckle. Then photon (shot)
noise with variance ``shot_gain``·value and read noise of std ``read_sigma`` (image units), as
on any CMOS sensor. The IR camera's gain sets both together with ``RenderSettings.projector_power``
(counts per unit of light): a lower gain gives fewer counts and proportionally less noise, so
a surface's signal-to-noise ratio, and with it what gets depth, is the camera's, while the
10-bit stream keeps its headroom (docs/fidelity.md: 450 counts with read σ 0.45 and shot gain 0.18 see
what 1500 counts with 1.5 and 0.6 see, without saturating at 0.6 m).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def unit_gamma(k: float, shape, rng: np.random.Generator) -> np.ndarray:
    """Gamma(k, 1/k) variates (mean 1, std 1/√k) by the Wilson–Hilferty cube of a normal
    variate: within 0.5 % of the exact quantiles for k ≥ 3, and several times faster than
    ``Generator.gamma`` — this runs on every pixel of every projector-on frame (the normal
    variates are NumPy's, drawn by :func:`sim.ziggurat.standard_normal_f32`). For k ≥ 3
    :class:`DetectorNoise` computes the same inside its compiled pass (:mod:`sim.noise_loops`);
    this is that pass's definition, which ``tests/sim/test_noise.py`` holds it to, bit for bit."""
    if k < 3:
        return rng.gamma(k, 1.0 / k, size=shape).astype(np.float32)
    from sim.ziggurat import standard_normal_f32     # Numba's import on first use, not with sim
    offset, scale = _wilson_hilferty(k)
    z = standard_normal_f32(rng, shape)
    g = np.maximum(offset + z * scale, np.float32(0.0))
    return g * g * g


def _wilson_hilferty(k: float) -> tuple[np.float32, np.float32]:
    """(1 − c, √c), c = 1 / (9k), float32: a unit Gamma(k) variate is max(1 − c + z·√c, 0)³ for a
    standard normal z (:func:`unit_gamma`, and the compiled pass of :class:`DetectorNoise`)."""
    c = 1.0 / (9.0 * k)
    return np.float32(1.0 - c), np.float32(np.sqrt(c))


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
        """Noisy image (float32) from its laser-lit part and its other part (same shape)."""
        laser, other = self._inputs(laser, other)
        if 0 < self.speckle_shape < 3:          # NumPy's own Gamma variates (unit_gamma)
            laser = laser * unit_gamma(self.speckle_shape, laser.shape, rng)
            return DetectorNoise(0.0, self.shot_gain, self.read_sigma).apply(laser, other, rng)
        from sim.noise_loops import noisy_values     # Numba's import on first use, not with sim
        out = np.empty(laser.shape, np.float32)
        noisy_values(*self._compiled_args(laser, other, rng), out.reshape(-1))
        return out

    def counts(self, laser: np.ndarray, other: np.ndarray, rng: np.random.Generator, top: int,
               steps: int = 1) -> np.ndarray:
        """The noisy image (:meth:`apply`, the same draws) rounded to counts: (same shape) uint16,
        ``round(value · steps)`` clipped to 0 … ``top`` (half to even) — the 10-bit IR stream, or
        the colour's index into its encoding table."""
        laser, other = self._inputs(laser, other)
        if 0 < self.speckle_shape < 3:
            v = self.apply(laser, other, rng)
            return np.clip(np.rint(v * steps), 0, top).astype(np.uint16)
        from sim.noise_loops import noisy_counts
        out = np.empty(laser.shape, np.uint16)
        noisy_counts(*self._compiled_args(laser, other, rng), np.float32(steps), np.float32(top), out.reshape(-1))
        return out

    @staticmethod
    def _inputs(laser, other) -> tuple[np.ndarray, np.ndarray]:
        laser, other = np.broadcast_arrays(np.asarray(laser, dtype=np.float32), np.asarray(other, dtype=np.float32))
        return np.ascontiguousarray(laser), np.ascontiguousarray(other)

    def _compiled_args(self, laser: np.ndarray, other: np.ndarray, rng: np.random.Generator) -> tuple:
        """The compiled pass's arguments (:mod:`sim.noise_loops`): the images flat, the speckle's
        normal variates and then the read noise's drawn from ``rng`` in that order (as NumPy
        drew them), and the constants as the NumPy steps had them, float32."""
        from sim.ziggurat import standard_normal_f32     # Numba's import on first use, not with sim
        speckle = self.speckle_shape > 0
        offset, scale = _wilson_hilferty(self.speckle_shape) if speckle else (np.float32(1.0), np.float32(0.0))
        z_speckle = standard_normal_f32(rng, laser.size) if speckle else np.empty(0, np.float32)
        z_read = standard_normal_f32(rng, laser.size)
        return (laser.reshape(-1), other.reshape(-1), z_speckle, z_read, speckle, offset, scale,
                np.float32(self.shot_gain), np.float32(self.read_sigma ** 2))


IR_NOISE = DetectorNoise(speckle_shape=300.0, shot_gain=0.18, read_sigma=0.45)
RGB_NOISE = DetectorNoise(speckle_shape=0.0, shot_gain=0.08, read_sigma=0.6)
