"""The detector noise's compiled pass (Numba), imported on first use by :mod:`sim.noise`:
module-level functions, so that Numba's cache on disk finds them in the next process.

One pass over the pixels instead of a dozen NumPy ones (the speckle's Gamma variate, the sum, the
shot-noise σ, the noise, the rounding to counts): the same float32 operations in their order, as
:meth:`sim.noise.DetectorNoise.apply` wrote them in NumPy, so the same bits. Their options, no
fast-math among them, are :mod:`sim.compiled`'s.
"""
import numpy as np

from sim.compiled import inline_loop, loop

__all__ = ["noisy_counts", "noisy_values"]


@inline_loop
def _np_maximum(a, b):
    """NumPy's ``maximum`` of two float32: NaN propagates, ``a`` where they are equal."""
    return a if (a >= b or np.isnan(a)) else b


@inline_loop
def _noisy(laser, other, z_speckle, z_read, speckle, one_minus_c, sqrt_c, shot_gain, read_var):
    """One pixel: laser light times the speckle's unit Gamma variate (the Wilson–Hilferty cube of
    ``z_speckle``, :func:`sim.noise.unit_gamma`) where ``speckle``, the other light added, then
    shot and read noise of σ = √(shot_gain · max(v, 0) + read_var) times ``z_read``."""
    zero = np.float32(0.0)
    if speckle:
        g = _np_maximum(one_minus_c + z_speckle * sqrt_c, zero)
        laser = laser * ((g * g) * g)
    v = laser + other
    sigma = np.sqrt(shot_gain * _np_maximum(v, zero) + read_var)
    return v + sigma * z_read


@loop
def noisy_values(laser, other, z_speckle, z_read, speckle, one_minus_c, sqrt_c, shot_gain, read_var, out):
    """The noisy image (float32) into ``out``; all arrays flat (n,) float32 (``z_speckle`` read
    only where ``speckle``)."""
    for i in range(out.size):
        zs = z_speckle[i] if speckle else np.float32(0.0)
        out[i] = _noisy(laser[i], other[i], zs, z_read[i], speckle, one_minus_c, sqrt_c, shot_gain, read_var)


@loop
def noisy_counts(laser, other, z_speckle, z_read, speckle, one_minus_c, sqrt_c, shot_gain, read_var,
                 steps, top, out):
    """The noisy image in counts into ``out`` (n,) uint16: round(value · ``steps``) clipped to
    0 … ``top`` (float32, half to even, as ``np.clip(np.rint(v * steps), 0, top)``)."""
    zero = np.float32(0.0)
    for i in range(out.size):
        zs = z_speckle[i] if speckle else zero
        v = _noisy(laser[i], other[i], zs, z_read[i], speckle, one_minus_c, sqrt_c, shot_gain, read_var)
        q = np.rint(v * steps)
        q = zero if q < zero else (top if q > top else q)
        out[i] = np.uint16(q)
