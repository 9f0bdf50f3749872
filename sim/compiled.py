"""The one set of Numba options every compiled loop of the simulator is made with
(:mod:`sim.matcher_loops`, :mod:`sim.noise_loops`, :mod:`sim.ziggurat`).

No fast-math: LLVM keeps each value's operations in their order (it vectorises across pixels,
never re-associates a sum) and contracts nothing into FMAs, so every machine computes the same
bits as the NumPy or OpenCV steps a loop replaced, whatever its vector width. ``error_model=
"numpy"``: a 0 / 0 is NaN, as NumPy's, not an exception. ``nogil``: the loops run on several
threads (:mod:`calib.parallel`). ``cache``: compiled on a machine's first use (seconds), then read
from Numba's cache on disk — which finds only module-level functions again in the next process.
"""
import numba

__all__ = ["inline_loop", "loop"]

_OPTIONS = dict(nogil=True, cache=True, fastmath=False, error_model="numpy", boundscheck=False)

#: Decorator of a compiled loop.
loop = numba.njit(**_OPTIONS)
#: Decorator of a compiled helper inlined into the loops that call it.
inline_loop = numba.njit(inline="always", **_OPTIONS)
