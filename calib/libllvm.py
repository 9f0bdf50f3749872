"""Which libLLVM Dr.Jit's LLVM backend loads: the one the ``karellen-llvm-core`` wheel puts in the
venv, not the system's (a libLLVM 15 aborts the process in code generation; Dr.Jit needs ≥ 16).
``calib``'s import points Dr.Jit at it before anything imports Dr.Jit; ``sim.mitsuba_backend``
names the fix where Dr.Jit was imported first, ``kinectnet doctor`` reports which one runs.

Imports only the standard library: it runs in ``calib``'s import, before any numerical library
loads (``calib.cpu_dispatch``).
"""
from __future__ import annotations

import glob
import os
import sys

__all__ = ["LIBLLVM_FOUND_ENV", "find_libllvm", "point_drjit_at_libllvm"]


#: Where :func:`point_drjit_at_libllvm` records the libLLVM it found (``kinectnet doctor`` tells it
#: from a ``DRJIT_LIBLLVM_PATH`` the user set).
LIBLLVM_FOUND_ENV = "KINECTNET_LIBLLVM_FOUND"


def find_libllvm() -> str | None:
    """The libLLVM that the ``karellen-llvm-core`` wheel installs in this environment
    (``<prefix>/lib/libLLVM*.so``), or None."""
    roots = [sys.prefix, os.path.dirname(os.path.dirname(sys.executable))]
    for root in roots:
        for name in ("libLLVM.so", "libLLVM-*.so", "libLLVM.so.*", "libLLVM.dylib"):
            hits = sorted(glob.glob(os.path.join(root, "lib", name)))
            if hits:
                return hits[0]
    return None


def point_drjit_at_libllvm() -> str | None:
    """Set ``DRJIT_LIBLLVM_PATH`` to :func:`find_libllvm`'s library unless it is set or Dr.Jit is
    already imported: Dr.Jit reads it when it is imported, and left to itself loads the first
    libLLVM the system has — a libLLVM 15 there aborts the process in code generation ("LLVM
    ERROR: Cannot select … fmaximum"; Dr.Jit needs ≥ 16). Run when ``calib`` is first imported,
    so a script that imports the project before ``drjit`` or ``mitsuba`` gets the wheel's. Returns
    the path set, or None."""
    if "DRJIT_LIBLLVM_PATH" in os.environ or "drjit" in sys.modules:
        return None
    path = find_libllvm()
    if path:
        os.environ["DRJIT_LIBLLVM_PATH"] = path
        os.environ[LIBLLVM_FOUND_ENV] = path   # ours, not the user's
    return path
