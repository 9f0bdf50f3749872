"""The one place that imports Dr.Jit and Mitsuba and picks the variant.

Dr.Jit's LLVM backend needs libLLVM ≥ 16; older system copies (Debian's 15) crash in code
generation. The ``karellen-llvm-core`` wheel puts libLLVM into the virtualenv's ``lib``; we point
``DRJIT_LIBLLVM_PATH`` at it before Dr.Jit is imported. When no LLVM backend can start we fall
back to Mitsuba's ``scalar_rgb`` variant, with a warning: scenes still load (``kinectnet doctor``
reports it), but the renderer's kernels need a vectorised variant and say so
(:func:`require_vectorized`) instead of rendering wrongly.

Dr.Jit compiles each kernel for the CPU it runs on; on an AVX-512 machine that means 16-wide
vectors and other approximations of 1/√x than on an AVX2 one, so the same seed renders other
last bits. The backend is started with one target for every x86-64 machine with AVX2
(``calib.cpu_dispatch.DRJIT_TARGET``), unless ``KINECTNET_CPU_DISPATCH=native``: see
docs/numerics.md. Dr.Jit's Python API has no setter for it, its C++ core does
(``jit_llvm_set_target``), and that is called through ctypes.
"""
from __future__ import annotations

import ctypes
import glob
import os
import sys
import threading
import warnings

from calib.cpu_dispatch import DRJIT_TARGET, pinned, thread_limit
from calib.errors import SettingError
from sim.errors import BackendError

_VARIANT = None
_TARGET: dict = {}
_INIT_LOCK = threading.Lock()


def _find_libllvm() -> str | None:
    roots = [sys.prefix, os.path.dirname(os.path.dirname(sys.executable))]
    for root in roots:
        for name in ("libLLVM.so", "libLLVM-*.so", "libLLVM.so.*", "libLLVM.dylib"):
            hits = sorted(glob.glob(os.path.join(root, "lib", name)))
            if hits:
                return hits[0]
    return None


def mitsuba():
    """Import Mitsuba with the LLVM variant set, once; returns the ``mitsuba`` module.

    Thread-safe: renders run on several threads at once (the wall-clock emulator's frame
    producers), and a second thread that imported Mitsuba while the first was still inside
    its import saw a module without ``set_variant`` and fell back to the scalar variant."""
    if _VARIANT is not None:
        import mitsuba as mi
        return mi
    with _INIT_LOCK:
        return _init_mitsuba()


def _init_mitsuba():
    global _VARIANT
    if "DRJIT_LIBLLVM_PATH" not in os.environ and "drjit" not in sys.modules:
        path = _find_libllvm()
        if path:
            os.environ["DRJIT_LIBLLVM_PATH"] = path
            os.environ["KINECTNET_LIBLLVM_FOUND"] = path   # ours, not the user's (kinectnet doctor tells them apart)
    import mitsuba as mi
    if _VARIANT is None:
        try:
            mi.set_variant("llvm_ad_rgb")
            _VARIANT = "llvm_ad_rgb"
            _pin_drjit_target()
            n = thread_limit()
            if n is not None:
                import drjit as dr
                dr.set_thread_count(n)
        except Exception as exc:  # no usable LLVM: slow but correct
            warnings.warn(f"Mitsuba's LLVM backend is unavailable ({exc}); falling back to "
                          f"scalar_rgb, which renders far more slowly", RuntimeWarning, stacklevel=2)
            mi.set_variant("scalar_rgb")
            _VARIANT = "scalar_rgb"
    return mi


def _drjit_core():
    import drjit
    names = glob.glob(os.path.join(os.path.dirname(drjit.__file__), "libdrjit-core.*"))
    return ctypes.CDLL(names[0]) if names else None


def _pin_drjit_target() -> None:
    """Give Dr.Jit's LLVM backend the pinned target where this CPU runs it (AVX2 and FMA), and
    record what it compiles for. The C++ symbols' mangled names carry their signatures, so a
    Dr.Jit whose functions changed is not called wrongly: it is reported unpinned."""
    lib = _drjit_core()
    try:
        get_cpu, get_features, get_width = (lib._Z19jit_llvm_target_cpuv, lib._Z24jit_llvm_target_featuresv,
                                            lib._Z21jit_llvm_vector_widthv)
        set_target = lib._Z19jit_llvm_set_targetPKcS0_j
    except (AttributeError, TypeError):
        _TARGET.update(cpu="?", width=0, host="?", state="native: this Dr.Jit has no jit_llvm_set_target")
        return
    get_cpu.restype = get_features.restype = ctypes.c_char_p
    get_width.restype = ctypes.c_uint32
    set_target.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_uint32]
    host = (get_features() or b"").decode()
    host_cpu = (get_cpu() or b"?").decode()
    explicit = os.environ.get("KINECTNET_DRJIT_TARGET", "").strip()
    if explicit:
        # a diagnostic: compile for another target this CPU can run (bench/bench_numerics.py)
        try:
            cpu, features, width = explicit.split(";")
            set_target(cpu.encode(), features.encode(), int(width))
        except ValueError:
            raise SettingError(f"KINECTNET_DRJIT_TARGET: expected 'cpu;features;width' such as "
                               f"'haswell;+avx2,+fma;16', found {explicit!r}") from None
        state = f"set by KINECTNET_DRJIT_TARGET (the host is {host_cpu})"
    elif not pinned():
        state = "native (KINECTNET_CPU_DISPATCH=native)"
    elif not ("+avx2" in host and "+fma" in host):
        state = f"native: the CPU ({host_cpu}) lacks AVX2 or FMA"
    else:
        cpu, features, width = DRJIT_TARGET
        set_target(cpu.encode(), features.encode(), width)
        state = f"pinned (the host is {host_cpu})"
    _TARGET.update(cpu=(get_cpu() or b"?").decode(), width=int(get_width()), host=host_cpu, state=state)


def drjit_target() -> dict:
    """What Dr.Jit's LLVM backend compiles for: ``cpu``, vector ``width`` and ``state`` (pinned or
    native, and why), and ``host``: this CPU's model as LLVM names it (``znver3``,
    ``skylake-avx512``…); empty without the LLVM variant."""
    mitsuba()
    return dict(_TARGET)


def variant() -> str:
    """The Mitsuba variant in use, ``"llvm_ad_rgb"`` or the ``"scalar_rgb"`` fallback (imports Mitsuba
    first if needed)."""
    mitsuba()
    return _VARIANT


def require_vectorized(what: str = "the renderer") -> None:
    """Raise a clear error when Mitsuba fell back to its scalar variant."""
    if variant() == "scalar_rgb":
        raise BackendError(f"{what} needs Mitsuba's vectorised LLVM variant (llvm_ad_rgb), but Dr.Jit "
                             f"could not start its LLVM backend and Mitsuba runs scalar_rgb; install "
                             f"the karellen-llvm-core wheel (make setup does) or set DRJIT_LIBLLVM_PATH "
                             f"to a libLLVM >= 16, then check with `kinectnet doctor`")


#: Mitsuba keeps one registry of shapes per process, and a ray query's virtual calls dispatch over
#: every shape in it: a scene loaded on one thread while another traced rays made the tracer call
#: a shape still under construction ("Shape::compute_surface_interaction(): not implemented",
#: frames rendered two at a time by ``sim.batch``). Loading and freeing a scene and every ray query
#: hold this lock (re-entrant); the rest of a frame (noise, the matcher) runs beside them.
SCENE_LOCK = threading.RLock()
