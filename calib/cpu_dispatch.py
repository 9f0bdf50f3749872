"""One instruction set for every machine: the same seed gives the same numbers on any x86-64 CPU
with AVX2, whether it also has AVX-512 or not.

Why. The libraries the project computes with choose their code by the CPU they run on: Dr.Jit's
LLVM backend compiles every kernel for the host (its vector width, and its approximate
reciprocal square root, differ between AVX2 and AVX-512), NumPy dispatches AVX-512 loops for
some maths, OpenBLAS picks kernels per CPU model, OpenCV dispatches AVX-512 variants of its
filters. Each choice changes the last bits of a float; a rendered IR count that rounds the other
way moves a match, a corner, a floor cell, and a figure asserted against a bound moves with it
(docs/numerics.md measures how far). So this module pins each library to the x86-64-v3 level
(AVX2 + FMA, every machine of the project's kind has it) before the library is loaded:

* NumPy: ``NPY_DISABLE_CPU_FEATURES`` turns its AVX-512 dispatch off;
* OpenBLAS (NumPy's and SciPy's): ``OPENBLAS_CORETYPE=Haswell``, the AVX2 kernels;
* OpenCV: ``OPENCV_CPU_DISABLE`` turns its AVX-512 dispatch off (only where the CPU has it:
  OpenCV warns about features the CPU lacks);
* Dr.Jit: :data:`DRJIT_TARGET`, applied by ``sim.mitsuba_backend`` when it starts the LLVM backend.

Environment variables only act before their library is imported, so :func:`pin_library_dispatch`
runs when ``calib`` is first imported (every package of the project imports it before it
computes anything) and leaves alone any variable the user set. A library already loaded when it
runs keeps its own choice, and :func:`dispatch_report` says so. ``KINECTNET_CPU_DISPATCH=native``
turns the pinning off (each library then runs its fastest code for this CPU, and results may
differ between machines in their last bits). Embree, which Mitsuba uses for triangle meshes,
cannot be pinned from outside; docs/numerics.md says what that leaves.
"""
from __future__ import annotations

import functools
import os
import platform
import sys

from calib.errors import SettingError  # calib.errors imports nothing: no library loads before the pinning

__all__ = ["DRJIT_TARGET", "NATIVE_ENV", "OPENBLAS_THREADS", "THREADS_ENV", "pinned", "cpu_flags",
           "pin_library_dispatch", "dispatch_report", "host_cores", "thread_limit", "limit_opencv_threads",
           "worker_threads", "serial_work_threads"]

#: Dr.Jit's LLVM target when pinned: (CPU, features, vector width). Haswell is the first x86-64-v3
#: CPU; its features are AVX2, FMA, BMI1/2, F16C, LZCNT, MOVBE. Width 8: one AVX2 register of floats.
DRJIT_TARGET = ("haswell",
                "+avx,+avx2,+bmi,+bmi2,+cx16,+f16c,+fma,+fxsr,+lzcnt,+mmx,+movbe,+popcnt,+sahf,+sse,+sse2,"
                "+sse3,+sse4.1,+sse4.2,+ssse3,+xsave",
                8)

#: Set to "native" to let every library choose its own code for this CPU.
NATIVE_ENV = "KINECTNET_CPU_DISPATCH"
#: Threads per process for Dr.Jit, OpenCV and OpenBLAS (default: Dr.Jit's and OpenCV's own, every
#: core; OpenBLAS :data:`OPENBLAS_THREADS`). Processes that run side by side (pytest-xdist workers,
#: one per core) each want one: two processes with two threads apiece on two cores render ≈ 20 %
#: slower than with one each. Dr.Jit's and OpenCV's thread counts do not change results;
#: OpenBLAS's does, in the last bits of a calibration's solve (docs/numerics.md).
THREADS_ENV = "KINECTNET_THREADS"
#: OpenBLAS's threads (NumPy's, SciPy's, and OpenCV's copy, whose LAPACK solves its calibrations'
#: normal equations) where ``KINECTNET_THREADS`` is not set: one. The project runs its work side by
#: side (sensors, row bands, frames), and OpenBLAS's own threads then ran on the same cores and
#: spun waiting: 8 of the internal calibration's solves took 3.49 s on two threads with two
#: OpenBLAS threads each, 1.47 s with one (2.48 and 2.29 s one after another). And every machine
#: solves alike whatever its core count: one OpenBLAS thread or two end a calibration's solve on
#: other last bits.
OPENBLAS_THREADS = 1

# NumPy ≥ 2.4 groups its x86 dispatch targets by level: X86_V4 is AVX-512 (Skylake-X), the others
# later AVX-512 extensions.
_NUMPY_OFF = "X86_V4 AVX512_ICL AVX512_SPR"
# OpenCV's names of its AVX-512 dispatch groups and of the features they need, by the CPU flag
# (/proc/cpuinfo) that makes each available.
_OPENCV_OFF = {"avx512f": ("AVX512F", "AVX512-SKX", "AVX512-CLX", "AVX512-ICL", "AVX512-COMMON"),
               "avx_vnni": ("AVX_VNNI",)}

_state: dict = {}


def pinned() -> bool:
    """Whether the libraries are to be pinned (``KINECTNET_CPU_DISPATCH`` is not ``native``),
    on an x86-64 machine."""
    if os.environ.get(NATIVE_ENV, "").strip().lower() == "native":
        return False
    return platform.machine().lower() in ("x86_64", "amd64")


def cpu_flags() -> set[str]:
    """The CPU's feature flags as Linux lists them (``/proc/cpuinfo``); empty elsewhere."""
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def thread_limit() -> int | None:
    """The thread count ``KINECTNET_THREADS`` asks for, or None (the libraries' own).

    Raises
    ------
    SettingError
        (a ``ValueError``) For anything but a whole number ≥ 1, naming the variable.
    """
    text = os.environ.get(THREADS_ENV, "").strip()
    if not text:
        return None
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise SettingError(f"{THREADS_ENV}: expected a whole number of threads ≥ 1, found {text!r}")
    return n


@functools.cache
def host_cores() -> int | None:
    """``os.cpu_count()``, read once: it reads a file each call (6–30 µs here), and the matcher's
    row bands ask for the thread count about 15 times a frame (0.5 ms of a 30 ms frame)."""
    return os.cpu_count()


def worker_threads() -> int:
    """Threads for frames rendered at once (``sim.batch``): ``KINECTNET_THREADS`` if set, else 1
    on a machine of up to 3 cores, 2 on more.

    Why so few: a frame's libraries already use every core (Dr.Jit's kernels, OpenCV's block
    matcher), so a second frame only fills the time the first spends in single-threaded NumPy
    and Python. On 2 cores that gained nothing measurable (frames of the bench 0.99–1.05 ×,
    docs/speed.md; the internal capture's 9.2 → 11.0 s); on more cores those single-threaded
    steps are a larger share of each frame. Items whose library runs on one core (OpenCV's board
    search and calibration): :func:`serial_work_threads`."""
    n = thread_limit()
    if n is not None:
        return n
    return 1 if (host_cores() or 1) <= 3 else 2


def serial_work_threads() -> int:
    """Threads for items whose library call runs on one core: OpenCV's board search
    (``findChessboardCorners``, ``findChessboardCornersSB``), its camera calibration
    (``calibrateCamera``, ``stereoCalibrate``), PNG encoding and decoding: ``KINECTNET_THREADS``
    if set, else every core.

    Unlike :func:`worker_threads`' items these leave the other cores idle: the board search of 40
    network-capture colour images took 5.5 s on one thread and 2.8 s on two on a 2-core machine
    (docs/speed.md), and one failed search costs 150–450 ms."""
    n = thread_limit()
    if n is not None:
        return n
    return max(1, host_cores() or 1)


def limit_opencv_threads() -> None:
    """Give OpenCV the thread count of ``KINECTNET_THREADS`` (if set)."""
    n = thread_limit()
    if n is not None:
        import cv2
        cv2.setNumThreads(n)


def pin_library_dispatch() -> dict:
    """Set the environment that pins NumPy, OpenBLAS and OpenCV to AVX2 code, for each library
    not yet imported and each variable not already set. Idempotent.

    Returns
    -------
    dict
        Per library: ``"pinned"``, ``"set in the environment"``, ``"already imported"`` (its own
        choice stands) or ``"native"``.
    """
    if _state:
        return dict(_state)
    n = thread_limit()
    if not all(m in sys.modules for m in ("numpy", "scipy", "cv2")):    # each loads its own OpenBLAS
        os.environ.setdefault("OPENBLAS_NUM_THREADS", str(n if n is not None else OPENBLAS_THREADS))
    if not pinned():
        _state.update(numpy="native", openblas="native", opencv="native")
        return dict(_state)
    flags = cpu_flags()
    opencv_off = [name for flag, names in _OPENCV_OFF.items() if flag in flags for name in names]
    for lib, module, var, value in (("numpy", "numpy", "NPY_DISABLE_CPU_FEATURES", _NUMPY_OFF),
                                    ("openblas", "numpy", "OPENBLAS_CORETYPE", "Haswell"),
                                    ("opencv", "cv2", "OPENCV_CPU_DISABLE", ",".join(opencv_off))):
        if var in os.environ:
            _state[lib] = "set in the environment"
        elif module in sys.modules:
            _state[lib] = "already imported"
        else:
            if value:
                os.environ[var] = value
            _state[lib] = "pinned"
    return dict(_state)


def dispatch_report() -> dict:
    """What was pinned, for ``kinectnet doctor`` and the numerics check: the libraries' states
    (:func:`pin_library_dispatch`) and the environment they were given."""
    rep = pin_library_dispatch()
    rep["env"] = {v: os.environ[v] for v in ("NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE", "OPENCV_CPU_DISABLE")
                  if v in os.environ}
    return rep
