"""Standard normal variates (float32) with the very bits NumPy draws, ≈ 2.4 × faster.

Every projector-on IR frame draws two images of normal variates (the speckle's and the detector
noise's) and every colour frame one; ``Generator.standard_normal(dtype=np.float32)`` took
3.5–4.5 ms for 640 × 480 of them, the renderer's largest cost after the matcher. Here the same
algorithm — NumPy 2's float32 ziggurat (Marsaglia & Tsang 2000: 256 boxes, a 23-bit magnitude,
a sign bit and an 8-bit box index from one 32-bit word; the wedge and the tail beyond
r = 3.654… by rejection) — runs as a compiled loop that takes its words from the generator's own
``next_uint32`` (through the function pointer NumPy's ``BitGenerator.ctypes`` exposes, with the
generator's lock held as NumPy's own draws hold it). The same words, the same arithmetic (float32,
the wedge's exponential in float64, the tail's ``log1pf`` — the C library's, as NumPy's), so the
same variates and the generator left in the same state, whatever its bit generator
(``tests/sim/test_ziggurat.py`` compares with NumPy's draws, tails included). NumPy's own loop
spends the difference in calls it does not inline.

The three tables are built here from the construction (``_tables``), not copied: they equal
NumPy's ``ki_float``, ``wi_float`` and ``fi_float`` entry for entry (the 256 box edges from the
recurrence x_{i} = √(−2 ln(v / x_{i+1} + f(x_{i+1}))), f(x) = e^{−x²/2}, in float64; the
magnitude thresholds rounded to integers, widths and heights rounded to float32).
"""
from __future__ import annotations

import ctypes
import math

import numpy as np
from llvmlite import ir
from numba import types
from numba.core.extending import intrinsic

from sim.compiled import loop

__all__ = ["standard_normal_f32"]

#: The ziggurat's rightmost box edge r and the area v of each of its 256 parts (Marsaglia &
#: Tsang's constants for 256 boxes, as NumPy's).
_R = 3.6541528853610087963519472518
_V = 0.00492867323399
#: The 23-bit magnitude's scale.
_M1 = 2.0 ** 23


def _tables() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(k (256,) uint32, w (256,) float32, f (256,) float32): box i accepts a magnitude below
    k[i] outright, its variate is magnitude · w[i], and f[i] = e^{−x_i²/2} at its edge."""
    def f(x):
        return math.exp(-0.5 * x * x)
    x = [0.0] * 256
    x[255] = _R
    for i in range(254, 0, -1):
        x[i] = math.sqrt(-2.0 * math.log(_V / x[i + 1] + f(x[i + 1])))
    q = _V / f(_R)                          # the base strip's width, tail included
    k = np.array([round(_R / q * _M1), 0] + [round(x[i - 1] / x[i] * _M1) for i in range(2, 256)],
                 dtype=np.uint32)
    w = np.array([q / _M1] + [x[i] / _M1 for i in range(1, 256)]).astype(np.float32)
    fe = np.array([1.0] + [f(x[i]) for i in range(1, 256)]).astype(np.float32)
    return k, w, fe


_K, _W, _F = _tables()
_R_F = np.float32(_R)
_INV_R_F = np.float32(1.0 / _R)
_TO_UNIT = np.float32(1.0 / 16777216.0)     # a word's top 24 bits as a float in [0, 1)


@intrinsic
def _next_uint32(typingctx, next_addr, state_addr):
    """Call the bit generator's ``next_uint32(state)`` at the address ``next_addr``: a plain C
    call from the compiled loop (an argument, not a constant, so Numba's cache holds the loop)."""
    sig = types.uint32(types.uintp, types.uintp)

    def codegen(context, builder, signature, args):
        fn_addr, st = args
        byte_ptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.IntType(32), [byte_ptr])
        fn = builder.inttoptr(fn_addr, fnty.as_pointer())
        return builder.call(fn, [builder.inttoptr(st, byte_ptr)])

    return sig, codegen


@loop
def _fill(next_addr, state_addr, out, k, w, fe, r, inv_r, to_unit):
    """Fill ``out`` (n,) float32 with standard normal variates, NumPy's float32 ziggurat."""
    for i in range(out.size):
        while True:
            word = _next_uint32(next_addr, state_addr)
            box = word & 0xFF
            negative = (word >> 8) & 1
            mag = (word >> 9) & 0x7FFFFF
            x = np.float32(mag) * w[box]
            if negative:
                x = -x
            if mag < k[box]:                 # inside the box's rectangle: ≈ 99 % of draws
                out[i] = x
                break
            if box == 0:                     # the tail beyond r, by Marsaglia's exponential test
                while True:
                    u1 = np.float32(_next_uint32(next_addr, state_addr) >> 8) * to_unit
                    u2 = np.float32(_next_uint32(next_addr, state_addr) >> 8) * to_unit
                    xx = -inv_r * math.log1p(-u1)
                    yy = -math.log1p(-u2)
                    if yy + yy > xx * xx:
                        break
                out[i] = -(r + xx) if (mag >> 8) & 1 else r + xx
                break
            # the wedge between the rectangle and the density: float32 height, float64 density
            u = np.float32(_next_uint32(next_addr, state_addr) >> 8) * to_unit
            height = (fe[box - 1] - fe[box]) * u + fe[box]
            if np.float64(height) < math.exp(-0.5 * np.float64(x) * np.float64(x)):
                out[i] = x
                break


def standard_normal_f32(rng: np.random.Generator, shape) -> np.ndarray:
    """``rng.standard_normal(shape, dtype=np.float32)``, the same values and the same state of
    ``rng`` afterwards, ≈ 2.4 × faster.

    Parameters
    ----------
    rng : numpy.random.Generator
        Any of NumPy's bit generators (each has the ``ctypes`` interface used here).
    shape : int or tuple of int

    Returns
    -------
    ndarray, ``shape``, float32
    """
    out = np.empty(shape, dtype=np.float32)
    bits = rng.bit_generator
    iface = bits.ctypes
    next_addr = ctypes.cast(iface.next_uint32, ctypes.c_void_p).value
    with bits.lock:                           # as NumPy's own draws: one thread at a time
        _fill(next_addr, iface.state_address, out.reshape(-1), _K, _W, _F, _R_F, _INV_R_F, _TO_UNIT)
    return out
