"""The one place that imports Dr.Jit and Mitsuba and picks the variant.

Dr.Jit's LLVM backend needs libLLVM ≥ 16; older system copies (Debian's 15) crash in code
generation. The ``karellen-llvm-core`` wheel puts libLLVM into the virtualenv's ``lib``; we point
``DRJIT_LIBLLVM_PATH`` at it before Dr.Jit is imported. When no LLVM backend can start we fall
back to Mitsuba's ``scalar_rgb`` variant, with a warning: scenes still load (``kinectnet doctor``
reports it), but the renderer's kernels need a vectorised variant and say so
(:func:`require_vectorized`) instead of rendering wrongly.
"""
from __future__ import annotations

import glob
import os
import sys
import warnings

_VARIANT = None


def _find_libllvm() -> str | None:
    roots = [sys.prefix, os.path.dirname(os.path.dirname(sys.executable))]
    for root in roots:
        for name in ("libLLVM.so", "libLLVM-*.so", "libLLVM.so.*", "libLLVM.dylib"):
            hits = sorted(glob.glob(os.path.join(root, "lib", name)))
            if hits:
                return hits[0]
    return None


def mitsuba():
    """Import Mitsuba with the LLVM variant set, once; returns the ``mitsuba`` module."""
    global _VARIANT
    if "DRJIT_LIBLLVM_PATH" not in os.environ and "drjit" not in sys.modules:
        path = _find_libllvm()
        if path:
            os.environ["DRJIT_LIBLLVM_PATH"] = path
    import mitsuba as mi
    if _VARIANT is None:
        try:
            mi.set_variant("llvm_ad_rgb")
            _VARIANT = "llvm_ad_rgb"
        except Exception as exc:  # no usable LLVM: slow but correct
            warnings.warn(f"Mitsuba's LLVM backend is unavailable ({exc}); falling back to "
                          f"scalar_rgb, which renders far more slowly", RuntimeWarning, stacklevel=2)
            mi.set_variant("scalar_rgb")
            _VARIANT = "scalar_rgb"
    return mi


def variant() -> str:
    mitsuba()
    return _VARIANT


def require_vectorized(what: str = "the renderer") -> None:
    """Raise a clear error when Mitsuba fell back to its scalar variant."""
    if variant() == "scalar_rgb":
        from calib.errors import KinectnetError
        raise KinectnetError(f"{what} needs Mitsuba's vectorised LLVM variant (llvm_ad_rgb), but Dr.Jit "
                             f"could not start its LLVM backend and Mitsuba runs scalar_rgb; install "
                             f"the karellen-llvm-core wheel (make setup does) or set DRJIT_LIBLLVM_PATH "
                             f"to a libLLVM >= 16, then check with `kinectnet doctor`")
