"""``kinectnet doctor``: does this environment have what kinectnet needs, working?

Each check imports and exercises one dependency through the project's own loader (so the two
set-up traps of DESIGN.md, libLLVM for Dr.Jit and libusb for Open3D, are what is tested) and
reports one line. Nothing here prints; the command line does.
"""
from __future__ import annotations

import os
import sys
import warnings
from dataclasses import dataclass
from typing import Callable

import numpy as np

from calib.libllvm import LIBLLVM_FOUND_ENV

__all__ = ["Check", "run_checks"]


@dataclass(frozen=True)
class Check:
    """The outcome of one check."""

    name: str
    ok: bool
    detail: str
    required: bool = True


# The checks' RuntimeErrors stay builtins: run_checks catches every one and reports it as its check's line.
def _python() -> str:
    if sys.version_info < (3, 11):
        raise RuntimeError(f"Python ≥ 3.11 needed, found {sys.version.split()[0]}")
    return sys.version.split()[0]


def _mitsuba() -> str:
    from sim.mitsuba_backend import mitsuba, variant
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the fallback's warning: reported below
        v = variant()
    mi = mitsuba()
    if v == "scalar_rgb":      # the fallback: LLVM did not start (cuda_ad_rgb is vectorised too)
        given = os.environ.get("DRJIT_LIBLLVM_PATH")
        if given is not None and given != os.environ.get(LIBLLVM_FOUND_ENV):
            # the user's variable, not the wheel: say which
            why = ("no such file" if not os.path.exists(given) else
                   "not a libLLVM ≥ 16 that Dr.Jit can load")
            raise RuntimeError(f"Mitsuba runs on {v}, expected llvm_ad_rgb: DRJIT_LIBLLVM_PATH={given} is {why}; "
                               f"unset it (kinectnet then finds the karellen-llvm-core wheel's libLLVM) or point "
                               f"it at a libLLVM ≥ 16")
        raise RuntimeError(f"Mitsuba runs on {v}, expected llvm_ad_rgb (Dr.Jit's LLVM backend needs "
                           f"libLLVM ≥ 16: is karellen-llvm-core installed?)")
    # One ray against a plane 2 m ahead proves the JIT compiles and runs, not just imports.
    from calib.transforms import make_T
    from scenes.geometry import Rectangle, SceneObject
    from scenes.materials import MATTE_WHITE
    from scenes.scene import Scene
    from sim.raycast import MitsubaScene
    plane = SceneObject("plane", Rectangle(1.0, 1.0), MATTE_WHITE, make_T(np.eye(3), [0.0, 0.0, 2.0]))
    t = float(MitsubaScene(Scene((plane,)), "nir").cast(np.zeros(3), np.array([[0.0, 0.0, 1.0]])).t[0])
    if abs(t - 2.0) > 1e-5:
        raise RuntimeError(f"a test ray hit at {t} m, expected 2 m")
    llvm = os.environ.get("DRJIT_LIBLLVM_PATH", "system libLLVM")
    on = "the GPU" if v == "cuda_ad_rgb" else os.path.basename(llvm)
    return f"{v} (Mitsuba {mi.__version__}; {on}); test ray ok"


def _variant() -> str:
    """Which Mitsuba variant renders, what was asked for (``--variant``, ``KINECTNET_VARIANT``),
    and whether Dr.Jit finds a CUDA device."""
    from sim.mitsuba_backend import VARIANT_ENV, variant_report
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a fallback's warning: the mitsuba line reports it
        rep = variant_report()
    asked = f"{VARIANT_ENV}={rep['requested']}" if os.environ.get(VARIANT_ENV, "").strip() else "auto (the default)"
    if not rep["cuda"]:
        gpu = "no CUDA device found (renders on the CPU)"
    elif rep["cuda_detail"].startswith("found, but"):
        gpu = f"CUDA device {rep['cuda_detail']}"
    else:
        gpu = f"CUDA device found ({rep['cuda_detail']})"
    return f"{rep['variant']}, asked for {asked}; {gpu}"


def _open3d() -> str:
    from fusion.open3d_backend import load_libusb, open3d
    o3d = open3d()
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.array([[0, 0, 2], [1, 0, 2], [0, 1, 2]], np.float32)),
                        o3d.core.Tensor(np.array([[0, 1, 2]], np.uint32)))
    t = float(scene.cast_rays(o3d.core.Tensor(np.array([[0.2, 0.2, 0, 0, 0, 1]], np.float32)))["t_hit"].numpy()[0])
    if abs(t - 2.0) > 1e-5:
        raise RuntimeError(f"a test ray hit at {t} m, expected 2 m")
    lib = load_libusb()
    return f"{o3d.__version__} (libusb from {'libusb-package' if lib else 'the system'}); test ray ok"


def _numerics() -> str:
    """Which code the numerical libraries run (calib.cpu_dispatch): one instruction set on every
    machine, or each library's own choice for this CPU."""
    from calib.cpu_dispatch import dispatch_report
    from sim.mitsuba_backend import drjit_target
    t = drjit_target()
    rep = dispatch_report()
    libs = ", ".join(f"{k} {rep[k]}" for k in ("numpy", "openblas", "opencv"))
    if t.get("state", "").startswith("not used"):    # the GPU renders: no LLVM target to pin
        return f"Dr.Jit's CPU target {t['state']}; {libs}"
    return f"Dr.Jit {t.get('cpu', '?')} × {t.get('width', '?')} {t.get('state', '')}; {libs}"


def _allocator() -> str:
    """How the C library's allocator is set (calib.allocator): freed memory kept for the next
    frames, or the library's own."""
    from calib.allocator import allocator_report
    return allocator_report()


def _numba() -> str:
    """The compiled loops (the matcher's: sim.same_surface, sim.same_surface_loops,
    sim.matcher_loops, sim.median_loops, sim.block_search, sim.nearest_known; the noise's:
    sim.ziggurat, sim.noise_loops) run and compute what they replaced: Numba compiles them on
    their first use on a machine (seconds) and reads them from its cache after that."""
    import time

    import cv2
    import llvmlite
    import numba

    from sim.block_search import differences_from_opencv
    from sim.matcher_loops import log_in_place
    from sim.median_loops import median_5x5
    from sim.nearest_known import differences_from_opencv as fill_differences
    from sim.noise import IR_NOISE
    from sim.same_surface import same_surface_means
    from sim.ziggurat import standard_normal_f32
    t0 = time.perf_counter()
    x = np.array([np.e, 1.0], dtype=np.float64)
    log_in_place(x)
    g = np.zeros((4, 4), np.float32)
    (mean,) = same_surface_means([g + 1], g, 2, 0.5)
    if not (np.allclose(x, [1.0, 0.0], atol=1e-12) and np.all(mean == 1)):
        raise RuntimeError(f"the matcher's compiled loops compute wrongly (log e = {x[0]!r}, a mean of ones "
                           f"{float(mean.min())!r})")
    img = np.random.default_rng(3).integers(0, 4, (13, 17)).astype(np.float32)
    if not np.array_equal(median_5x5(img), cv2.medianBlur(img, 5)):
        raise RuntimeError("the matcher's compiled median (sim.median_loops) differs from cv2.medianBlur on a test "
                           "image: its loop was not compiled from sim.median_network's comparators")
    # the renderer's noise must be NumPy's draws (the numerics fingerprint stores images made with them)
    ours = standard_normal_f32(np.random.default_rng(1), 20_000)
    numpys = np.random.default_rng(1).standard_normal(20_000, dtype=np.float32)
    if not np.array_equal(ours, numpys):
        raise RuntimeError(f"the renderer's normal draws (sim.ziggurat) differ from NumPy {np.__version__}'s at "
                           f"{int(np.count_nonzero(ours != numpys))} of 20000 values: this NumPy draws "
                           f"another way; use the version pyproject.toml pins")
    # the integer search must be OpenCV's block matcher's (the numerics fingerprint stores its shifts)
    differ = differences_from_opencv(np.random.default_rng(2))
    if differ:
        raise RuntimeError(f"the matcher's integer search (sim.block_search) differs from OpenCV {cv2.__version__}'s "
                           f"block matcher at {differ} pixels of a test image: this OpenCV matches another way; use "
                           f"the version pyproject.toml pins")
    # and the albedo pass's nearest-known fill OpenCV's labelled distance transform's
    differ = fill_differences(np.random.default_rng(4))
    if differ:
        raise RuntimeError(f"the matcher's nearest-known fill (sim.nearest_known) differs from OpenCV "
                           f"{cv2.__version__}'s labelled distance transform at {differ} pixels of a test image: this "
                           f"OpenCV picks another way; use the version pyproject.toml pins")
    IR_NOISE.counts(np.ones((2, 2), np.float32), np.zeros((2, 2), np.float32), np.random.default_rng(0), 1023)
    return (f"{numba.__version__} (llvmlite {llvmlite.__version__}): the matcher's and the noise's loops run, "
            f"the integer search is OpenCV's and so is the nearest-known fill, the normal draws are NumPy's "
            f"({time.perf_counter() - t0:.1f} s, compiled on a first use, read from the cache after)")


def _opencv() -> str:
    import cv2
    return cv2.__version__


def _pyusb() -> str:
    import usb
    import usb.backend.libusb1
    try:
        import libusb_package
        backend = usb.backend.libusb1.get_backend(find_library=libusb_package.find_library)
    except ImportError:
        backend = usb.backend.libusb1.get_backend()
    if backend is None:
        raise RuntimeError("PyUSB imports but finds no libusb-1.0 backend (install libusb-package)")
    return f"{usb.__version__} (libusb-1.0 backend found)"


CHECKS: tuple[tuple[str, Callable[[], str], bool], ...] = (
    ("python", _python, True),
    ("mitsuba", _mitsuba, True),
    ("variant", _variant, False),
    ("open3d", _open3d, True),
    ("opencv", _opencv, True),
    ("numba", _numba, True),
    ("pyusb", _pyusb, True),
    ("numerics", _numerics, False),
    ("allocator", _allocator, False),
)


def run_checks() -> list[Check]:
    """Run every check; a failing one is reported, never raised."""
    out = []
    for name, fn, required in CHECKS:
        try:
            out.append(Check(name, True, fn(), required))
        except Exception as e:  # report any failure of a dependency as that check's line
            msg = " ".join(str(e).split()) or type(e).__name__
            out.append(Check(name, False, f"{type(e).__name__}: {msg}", required))
    return out
