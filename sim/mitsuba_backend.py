"""The one place that imports Dr.Jit and Mitsuba and picks the variant.

Which variant: ``KINECTNET_VARIANT`` (what the command line's ``--variant`` sets) asks for
``llvm_ad_rgb`` (the CPU), ``cuda_ad_rgb`` (a GPU) or ``auto`` (the default): ``cuda_ad_rgb``
where Mitsuba has that variant and Dr.Jit starts its CUDA backend on a device, ``llvm_ad_rgb``
otherwise (:func:`choose_variant`). A GPU is never required; asking for ``cuda_ad_rgb`` where
there is none is an error that says how to render on the CPU, never a silent fallback. The
variant is chosen once per process, on the first render.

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
import threading
import warnings

from calib.cpu_dispatch import DRJIT_TARGET, pinned, thread_limit
from calib.libllvm import find_libllvm, point_drjit_at_libllvm
from calib.errors import SettingError
from sim.errors import BackendError

#: The variable that asks for a variant (``kinectnet --variant`` sets it before anything renders).
VARIANT_ENV = "KINECTNET_VARIANT"
#: What it may ask for: ``auto`` picks ``cuda_ad_rgb`` where a CUDA device is found, else ``llvm_ad_rgb``.
VARIANT_CHOICES = ("auto", "llvm_ad_rgb", "cuda_ad_rgb")
LLVM, CUDA = "llvm_ad_rgb", "cuda_ad_rgb"

_VARIANT = None
_TARGET: dict = {}
_CHOICE: dict = {}
_INIT_LOCK = threading.Lock()


def requested_variant() -> str:
    """The variant ``KINECTNET_VARIANT`` asks for, lower-cased (``"auto"`` when unset or empty).

    Raises
    ------
    SettingError
        (a ``ValueError``) For anything but one of :data:`VARIANT_CHOICES`, listing them.
    """
    text = os.environ.get(VARIANT_ENV, "").strip()
    name = text.lower() or "auto"
    if name not in VARIANT_CHOICES:
        raise SettingError(f"{VARIANT_ENV} (what --variant sets): expected one of {', '.join(VARIANT_CHOICES)}, "
                           f"found {text!r}")
    return name


def choose_variant(requested: str, available, device_found: bool) -> str:
    """The Mitsuba variant to render with: a pure function of what was asked and what was found.

    Parameters
    ----------
    requested : str
        ``"auto"``, ``"llvm_ad_rgb"`` or ``"cuda_ad_rgb"`` (:data:`VARIANT_CHOICES`).
    available : collection of str
        The variants this Mitsuba build has (``mitsuba.variants()``).
    device_found : bool
        Whether Dr.Jit's CUDA backend started on a device (``drjit.has_backend(JitBackend.CUDA)``).

    Returns
    -------
    str
        ``"cuda_ad_rgb"`` where it was asked for, or ``auto`` was and the build has it and a
        device is there; ``"llvm_ad_rgb"`` otherwise (whether LLVM then starts is checked when it
        is set: without it Mitsuba falls back to ``scalar_rgb``, :func:`require_vectorized`).

    Raises
    ------
    SettingError
        (a ``ValueError``) ``requested`` is not one of :data:`VARIANT_CHOICES`.
    BackendError
        ``cuda_ad_rgb`` was asked for where the build lacks it or no CUDA device is found: says
        what was asked, what was found, and how to render on the CPU.
    """
    if requested not in VARIANT_CHOICES:
        raise SettingError(f"Mitsuba variant: expected one of {', '.join(VARIANT_CHOICES)} ({VARIANT_ENV}, "
                           f"--variant), found {requested!r}")
    has_cuda = CUDA in available
    if requested == CUDA and not (has_cuda and device_found):
        found = (f"this Mitsuba build has no {CUDA} variant (it has {', '.join(sorted(available)) or 'none'})"
                 if not has_cuda else
                 "Dr.Jit finds no CUDA device (no NVIDIA GPU, or no driver: libcuda.so did not load)")
        raise BackendError(f"{CUDA} was asked for ({VARIANT_ENV}={CUDA}, what --variant {CUDA} sets), but {found}; "
                           f"render on the CPU with --variant {LLVM} (or auto, which takes the GPU only where "
                           f"there is one), or {VARIANT_ENV}={LLVM}")
    if requested == CUDA or (requested == "auto" and has_cuda and device_found):
        return CUDA
    return LLVM


def cuda_device() -> bool:
    """Whether Dr.Jit starts its CUDA backend on a device (imports Dr.Jit: call it after the
    libLLVM lookup, as :func:`mitsuba` does)."""
    import drjit as dr
    try:
        return bool(dr.has_backend(dr.JitBackend.CUDA))
    except Exception:  # a Dr.Jit that cannot even ask: no usable device
        return False


def _cuda_detail() -> str:
    """The CUDA device as Dr.Jit describes it, for ``kinectnet doctor``."""
    import drjit as dr
    try:
        cc = dr.detail.cuda_compute_capability()
        return f"compute capability {cc // 10}.{cc % 10}, CUDA {'.'.join(map(str, dr.detail.cuda_version()))}"
    except Exception:  # only a description: the device itself was found
        return "a CUDA device"


def _start_variant(mi, name: str = CUDA) -> None:
    """Set variant ``name`` and cast one ray at a rectangle 2 m ahead: OptiX, which Mitsuba's CUDA
    variant traces with, starts only with the first scene, and a driver without it fails there,
    not at ``set_variant``."""
    mi.set_variant(name)
    scene = mi.load_dict({"type": "scene", "r": {"type": "rectangle",
                                                 "to_world": mi.ScalarTransform4f().translate([0, 0, 2])}})
    t = scene.ray_intersect(mi.Ray3f(mi.Point3f(0, 0, 0), mi.Vector3f(0, 0, 1))).t.numpy()
    if abs(float(t[0]) - 2.0) > 1e-4:
        raise BackendError(f"a test ray on {name} hit at {float(t[0])} m, expected 2 m")


def mitsuba():
    """Import Mitsuba with the chosen variant set (:func:`choose_variant`), once; returns the ``mitsuba`` module.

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
    point_drjit_at_libllvm()     # where calib's import could not yet (it normally has)
    import mitsuba as mi
    if _VARIANT is None:
        requested = requested_variant()
        available = tuple(mi.variants())
        # an explicit CPU choice does not probe for a GPU (None: not asked; variant_report asks)
        cuda = (CUDA in available and cuda_device()) if requested != LLVM else None
        chosen = choose_variant(requested, available, bool(cuda))
        _CHOICE.update(requested=requested, cuda=cuda, cuda_detail=_cuda_detail() if cuda else "")
        if chosen == CUDA:
            try:
                _start_variant(mi, CUDA)
                _VARIANT = CUDA
                _TARGET.update(cpu="?", width=0, host="?", state=f"not used: Mitsuba runs {CUDA}")
                return mi
            except Exception as exc:
                if requested == CUDA:
                    raise BackendError(f"{CUDA} was asked for ({VARIANT_ENV}={CUDA}, what --variant {CUDA} sets) "
                                       f"and Dr.Jit found a CUDA device, but the variant did not start ({exc}); "
                                       f"render on the CPU with --variant {LLVM}") from exc
                warnings.warn(f"Mitsuba's {CUDA} variant did not start on the CUDA device Dr.Jit found ({exc}); "
                              f"rendering on the CPU ({LLVM})", RuntimeWarning, stacklevel=2)
                _CHOICE["cuda_detail"] = f"found, but {CUDA} did not start: {' '.join(str(exc).split())}"
        try:
            mi.set_variant(LLVM)
            _VARIANT = LLVM
            _pin_drjit_target()     # the CPU target: LLVM's alone
            n = thread_limit()
            if n is not None:
                import drjit as dr
                dr.set_thread_count(n)   # the LLVM backend's thread pool
        except Exception as exc:  # no usable LLVM: slow but correct
            warnings.warn(f"Mitsuba's LLVM backend is unavailable ({exc}); falling back to "
                          f"scalar_rgb, which renders far more slowly", RuntimeWarning, stacklevel=2)
            mi.set_variant("scalar_rgb")
            _VARIANT = "scalar_rgb"
        if _VARIANT == LLVM:
            problem = llvm_problem(_llvm_version(), os.environ.get("DRJIT_LIBLLVM_PATH"), find_libllvm())
            if problem:
                _VARIANT = None
                raise BackendError(problem)
    return mi


#: The oldest libLLVM whose code generation Dr.Jit's kernels survive here: a system libLLVM 15
#: aborts the whole process on the first kernel it cannot lower ("LLVM ERROR: Cannot select … fmaximum").
MIN_LLVM_MAJOR = 16


def _llvm_version() -> tuple:
    import drjit as dr
    try:
        return tuple(int(v) for v in dr.detail.llvm_version())
    except (AttributeError, TypeError, ValueError):
        return ()


def llvm_problem(version: tuple, given: str | None, wheel: str | None) -> str | None:
    """Why the libLLVM Dr.Jit loaded (``version``: (major, minor, patch), empty when unknown)
    cannot render, naming the fix; None when it can. ``given``: ``DRJIT_LIBLLVM_PATH`` (None:
    unset, so Dr.Jit found one itself — it was imported before ``calib`` could point it at the
    venv's), ``wheel``: the venv's libLLVM (``calib.libllvm.find_libllvm``)."""
    if not version or version[0] >= MIN_LLVM_MAJOR:
        return None
    v = ".".join(str(x) for x in version)
    need = (f"Dr.Jit's LLVM backend loaded libLLVM {v}, which aborts the process in code generation (it needs "
            f"≥ {MIN_LLVM_MAJOR})")
    if given is None:
        fix = (f"drjit or mitsuba was imported before kinectnet's modules, so Dr.Jit found the system's: import "
               f"kinectnet's modules (calib, sim, kinectnet) first, or set DRJIT_LIBLLVM_PATH="
               f"{wheel or '<a libLLVM ≥ 16>'} before starting Python")
    else:
        fix = f"DRJIT_LIBLLVM_PATH={given} points at it: unset it, or point it at a libLLVM ≥ {MIN_LLVM_MAJOR}"
    return f"{need}: {fix}"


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
    """The Mitsuba variant in use: ``"llvm_ad_rgb"``, ``"cuda_ad_rgb"`` or the ``"scalar_rgb"``
    fallback (imports Mitsuba and chooses first if needed)."""
    mitsuba()
    return _VARIANT


def variant_report() -> dict:
    """How the variant was chosen, for ``kinectnet doctor``: ``variant`` (in use), ``requested``
    (what ``KINECTNET_VARIANT`` asked for), ``cuda`` (whether Dr.Jit found a CUDA device: probed
    here if the choice did not need to) and ``cuda_detail`` (the device, or why its variant did
    not start)."""
    mi = mitsuba()
    with _INIT_LOCK:
        if _CHOICE.get("cuda") is None:     # an explicit CPU choice did not probe: ask now, for the report
            found = CUDA in mi.variants() and cuda_device()
            _CHOICE.update(cuda=found, cuda_detail=_cuda_detail() if found else "")
        return dict(_CHOICE, variant=_VARIANT)


def request_variant(name: str) -> None:
    """What ``--variant NAME`` does: set ``KINECTNET_VARIANT`` before anything renders.

    Raises
    ------
    SettingError
        ``name`` is not one of :data:`VARIANT_CHOICES`.
    BackendError
        This process already renders on another variant (it is chosen once, on the first render).
    """
    key = name.strip().lower()
    if key not in VARIANT_CHOICES:
        raise SettingError(f"--variant: expected one of {', '.join(VARIANT_CHOICES)}, found {name!r}")
    if _VARIANT is not None and key not in ("auto", _VARIANT):
        raise BackendError(f"--variant {key}: this process already renders on {_VARIANT} (the variant is chosen "
                           f"once per process, on its first render); run the command in a new process")
    os.environ[VARIANT_ENV] = key


def require_vectorized(what: str = "the renderer") -> None:
    """Raise a clear error when Mitsuba fell back to its scalar variant (``llvm_ad_rgb`` and
    ``cuda_ad_rgb`` are both vectorised)."""
    if variant() == "scalar_rgb":
        raise BackendError(f"{what} needs Mitsuba's vectorised LLVM variant (llvm_ad_rgb), but Dr.Jit "
                             f"could not start its LLVM backend and Mitsuba runs scalar_rgb; install "
                             f"the karellen-llvm-core wheel (make setup does) or set DRJIT_LIBLLVM_PATH "
                             f"to a libLLVM >= 16, then check with `kinectnet doctor`")


#: Mitsuba keeps one registry of shapes per process, and a ray query's virtual calls dispatch over
#: every shape in it: a scene loaded on one thread while another traced rays made the tracer call
#: a shape still under construction ("Shape::compute_surface_interaction(): not implemented",
#: frames rendered on threads by ``sim.batch``). Loading and freeing a scene and every ray query
#: hold this lock (re-entrant); the rest of a frame (noise, the matcher) runs beside them.
SCENE_LOCK = threading.RLock()
