"""sim.mitsuba_backend: Mitsuba imported and its variant chosen once, from any thread.

The wall-clock emulator renders on several threads at once (one frame producer per stream);
before the import took a lock, a thread that asked for Mitsuba while another was still inside
its first import saw a module without ``set_variant`` and fell back to the scalar variant, which
renders far more slowly (and which the renderer then refuses). Run in a fresh interpreter, so
that the first import is the one raced.

The variant: :func:`sim.mitsuba_backend.choose_variant` for every case of what was asked and what
was found, and the first start replayed with the CUDA probe, ``set_variant`` and the pin faked
(no GPU here, and this process keeps rendering on llvm_ad_rgb).
"""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from calib.errors import SettingError
from sim import mitsuba_backend as mb
from sim.errors import BackendError

ROOT = Path(__file__).resolve().parents[2]

RACE = """
import threading, warnings
warnings.simplefilter("error", RuntimeWarning)      # a fallback warning fails the thread
from sim import mitsuba_backend as mb
start = threading.Barrier(6)
got, errors = [], []
def ask():
    start.wait()
    try:
        mb.mitsuba()
        got.append(mb.variant())
    except Exception as e:
        errors.append(repr(e))
threads = [threading.Thread(target=ask) for _ in range(6)]
[t.start() for t in threads]
[t.join() for t in threads]
print(sorted(set(got)), errors)
"""


def test_six_threads_asking_for_mitsuba_at_once_all_get_the_llvm_variant():
    out = subprocess.run([sys.executable, "-c", RACE], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "['llvm_ad_rgb'] []", out.stdout + out.stderr


# --- the variant: chosen by a pure function, applied once; the CUDA probe faked (no GPU here) ----------------------
ALL = ("scalar_rgb", "llvm_ad_rgb", "cuda_ad_rgb")
NO_CUDA_BUILD = ("scalar_rgb", "llvm_ad_rgb")


@pytest.mark.parametrize("requested, available, device, expected", [
    ("auto", ALL, True, "cuda_ad_rgb"),              # a GPU and the variant: the GPU
    ("auto", ALL, False, "llvm_ad_rgb"),             # no device: the CPU
    ("auto", NO_CUDA_BUILD, True, "llvm_ad_rgb"),    # a device, but a build without the variant: the CPU
    ("auto", NO_CUDA_BUILD, False, "llvm_ad_rgb"),
    ("llvm_ad_rgb", ALL, True, "llvm_ad_rgb"),       # the CPU asked for: the CPU, GPU or not
    ("llvm_ad_rgb", ALL, False, "llvm_ad_rgb"),
    ("llvm_ad_rgb", NO_CUDA_BUILD, False, "llvm_ad_rgb"),
    ("cuda_ad_rgb", ALL, True, "cuda_ad_rgb"),
])
def test_choose_variant_picks_the_gpu_only_where_asked_for_or_auto_finds_one(requested, available, device, expected):
    assert mb.choose_variant(requested, available, device) == expected


def test_asking_for_cuda_without_a_device_is_an_error_saying_how_to_use_the_cpu():
    with pytest.raises(BackendError) as e:
        mb.choose_variant("cuda_ad_rgb", ALL, False)
    msg = str(e.value)
    assert msg.startswith("cuda_ad_rgb was asked for (KINECTNET_VARIANT=cuda_ad_rgb"), msg    # what was asked
    assert "Dr.Jit finds no CUDA device" in msg, msg                                          # what was found
    assert "--variant llvm_ad_rgb" in msg and "KINECTNET_VARIANT=llvm_ad_rgb" in msg, msg     # the way out


def test_asking_for_cuda_from_a_build_without_it_names_the_variants_it_has():
    with pytest.raises(BackendError, match=r"this Mitsuba build has no cuda_ad_rgb variant \(it has llvm_ad_rgb, "
                                           r"scalar_rgb\); render on the CPU with --variant llvm_ad_rgb"):
        mb.choose_variant("cuda_ad_rgb", NO_CUDA_BUILD, True)


def test_an_unknown_variant_is_an_error_listing_the_choices():
    with pytest.raises(SettingError, match=r"expected one of auto, llvm_ad_rgb, cuda_ad_rgb .*found 'scalar_rgb'"):
        mb.choose_variant("scalar_rgb", ALL, True)


def test_the_environment_variable_is_read_case_blind_and_unset_means_auto(monkeypatch):
    monkeypatch.delenv(mb.VARIANT_ENV, raising=False)
    assert mb.requested_variant() == "auto"
    monkeypatch.setenv(mb.VARIANT_ENV, "  ")
    assert mb.requested_variant() == "auto"
    monkeypatch.setenv(mb.VARIANT_ENV, " CUDA_AD_RGB ")
    assert mb.requested_variant() == "cuda_ad_rgb"
    monkeypatch.setenv(mb.VARIANT_ENV, "metal")
    with pytest.raises(SettingError, match=r"^KINECTNET_VARIANT \(what --variant sets\): expected one of auto, "
                                           r"llvm_ad_rgb, cuda_ad_rgb, found 'metal'$"):
        mb.requested_variant()


class FakeBackend:
    """The backend's first start, replayed in this process with every effect faked: the CUDA probe,
    Mitsuba's set_variant, the GPU's start and the CPU target pin record what they were asked and
    change nothing (this process keeps rendering on llvm_ad_rgb)."""

    def __init__(self, monkeypatch, device: bool, cuda_starts: bool = True, variants=ALL):
        import mitsuba as mi
        self.calls = []
        self.variants = variants
        monkeypatch.setattr(mb, "_VARIANT", None)
        monkeypatch.setattr(mb, "_CHOICE", {})
        monkeypatch.setattr(mb, "_TARGET", {})
        monkeypatch.setattr(mb, "thread_limit", lambda: None)
        monkeypatch.setattr(mb, "cuda_device", lambda: self.calls.append("probe") or device)
        monkeypatch.setattr(mb, "_cuda_detail", lambda: "compute capability 9.0, CUDA 12.4")
        monkeypatch.setattr(mb, "_pin_drjit_target", lambda: self.calls.append("pin"))

        def start(mi_, name):
            self.calls.append(f"start {name}")
            if not cuda_starts:
                raise RuntimeError("OptiX: no libnvoptix.so")
        monkeypatch.setattr(mb, "_start_variant", start)
        monkeypatch.setattr(mi, "set_variant", lambda name: self.calls.append(f"set {name}"))
        monkeypatch.setattr(mi, "variants", lambda: list(self.variants))


@pytest.mark.parametrize("asked", [None, "auto"])
def test_auto_with_a_cuda_device_renders_on_the_gpu_and_leaves_the_cpu_target_alone(monkeypatch, asked):
    if asked is None:
        monkeypatch.delenv(mb.VARIANT_ENV, raising=False)
    else:
        monkeypatch.setenv(mb.VARIANT_ENV, asked)
    fake = FakeBackend(monkeypatch, device=True)
    assert mb.variant() == "cuda_ad_rgb"
    assert fake.calls == ["probe", "start cuda_ad_rgb"]          # no LLVM variant set, no pin
    assert mb.variant_report() == {"requested": "auto", "cuda": True, "variant": "cuda_ad_rgb",
                                   "cuda_detail": "compute capability 9.0, CUDA 12.4"}
    assert mb.drjit_target()["state"] == "not used: Mitsuba runs cuda_ad_rgb"
    mb.require_vectorized()                                       # the GPU variant is vectorised


def test_auto_without_a_cuda_device_renders_on_the_cpu_pinned(monkeypatch):
    monkeypatch.setenv(mb.VARIANT_ENV, "auto")
    fake = FakeBackend(monkeypatch, device=False)
    assert mb.variant() == "llvm_ad_rgb"
    assert fake.calls == ["probe", "set llvm_ad_rgb", "pin"]
    assert mb.variant_report() == {"requested": "auto", "cuda": False, "cuda_detail": "", "variant": "llvm_ad_rgb"}


def test_auto_does_not_probe_for_a_device_where_mitsuba_has_no_cuda_variant(monkeypatch):
    monkeypatch.setenv(mb.VARIANT_ENV, "auto")
    fake = FakeBackend(monkeypatch, device=True, variants=NO_CUDA_BUILD)
    assert mb.variant() == "llvm_ad_rgb"
    assert fake.calls == ["set llvm_ad_rgb", "pin"]


def test_auto_falls_back_to_the_cpu_with_a_warning_where_the_gpu_variant_does_not_start(monkeypatch):
    monkeypatch.setenv(mb.VARIANT_ENV, "auto")
    fake = FakeBackend(monkeypatch, device=True, cuda_starts=False)
    with pytest.warns(RuntimeWarning, match=r"cuda_ad_rgb variant did not start .*OptiX: no libnvoptix.so.*"
                                            r"rendering on the CPU \(llvm_ad_rgb\)"):
        assert mb.variant() == "llvm_ad_rgb"
    assert fake.calls == ["probe", "start cuda_ad_rgb", "set llvm_ad_rgb", "pin"]
    assert mb.variant_report()["cuda_detail"] == "found, but cuda_ad_rgb did not start: OptiX: no libnvoptix.so"


def test_an_explicit_cpu_request_does_not_probe_until_the_doctor_asks(monkeypatch):
    monkeypatch.setenv(mb.VARIANT_ENV, "llvm_ad_rgb")
    fake = FakeBackend(monkeypatch, device=True)
    assert mb.variant() == "llvm_ad_rgb"
    assert fake.calls == ["set llvm_ad_rgb", "pin"]
    assert mb.variant_report() == {"requested": "llvm_ad_rgb", "cuda": True, "variant": "llvm_ad_rgb",
                                   "cuda_detail": "compute capability 9.0, CUDA 12.4"}
    assert fake.calls == ["set llvm_ad_rgb", "pin", "probe"]


def test_an_explicit_gpu_request_without_a_device_fails_and_sets_no_variant(monkeypatch):
    monkeypatch.setenv(mb.VARIANT_ENV, "cuda_ad_rgb")
    fake = FakeBackend(monkeypatch, device=False)
    for _ in range(2):                                            # not remembered as chosen: fails each time
        with pytest.raises(BackendError, match="cuda_ad_rgb was asked for .*no CUDA device"):
            mb.variant()
    assert fake.calls == ["probe", "probe"]
    assert mb._VARIANT is None


def test_an_explicit_gpu_request_whose_variant_does_not_start_fails_naming_the_cause(monkeypatch):
    monkeypatch.setenv(mb.VARIANT_ENV, "cuda_ad_rgb")
    fake = FakeBackend(monkeypatch, device=True, cuda_starts=False)
    with pytest.raises(BackendError, match=r"Dr.Jit found a CUDA device, but the variant did not start "
                                           r"\(OptiX: no libnvoptix.so\); render on the CPU with --variant "
                                           r"llvm_ad_rgb"):
        mb.variant()
    assert fake.calls == ["probe", "start cuda_ad_rgb"]           # no silent fallback to the CPU


def test_the_gpu_start_check_casts_its_ray(monkeypatch):
    """_start_variant's test ray, run on the variant this process has (set_variant faked: nothing switches)."""
    mi = mb.mitsuba()
    assert mb.variant() == "llvm_ad_rgb"
    asked = []
    monkeypatch.setattr(mi, "set_variant", asked.append)
    mb._start_variant(mi, "llvm_ad_rgb")
    assert asked == ["llvm_ad_rgb"]
    monkeypatch.setattr(mi, "load_dict", lambda d, _load=mi.load_dict: _load({"type": "scene"}))   # a miss
    with pytest.raises(BackendError, match=r"a test ray on llvm_ad_rgb hit at inf m, expected 2 m"):
        mb._start_variant(mi, "llvm_ad_rgb")


def test_request_variant_sets_the_environment_and_refuses_a_switch_once_chosen(monkeypatch):
    assert mb.variant() == "llvm_ad_rgb"
    monkeypatch.setenv(mb.VARIANT_ENV, "auto")
    mb.request_variant(" LLVM_AD_RGB")
    assert os.environ[mb.VARIANT_ENV] == "llvm_ad_rgb"
    mb.request_variant("auto")                                    # whatever this process has
    assert os.environ[mb.VARIANT_ENV] == "auto"
    with pytest.raises(BackendError, match=r"^--variant cuda_ad_rgb: this process already renders on llvm_ad_rgb"):
        mb.request_variant("cuda_ad_rgb")
    with pytest.raises(SettingError, match=r"^--variant: expected one of auto, llvm_ad_rgb, cuda_ad_rgb, found 'gpu'$"):
        mb.request_variant("gpu")
    assert os.environ[mb.VARIANT_ENV] == "auto"                   # a refused request changes nothing


def test_a_libllvm_too_old_for_drjit_is_refused_naming_the_fix():
    """A system libLLVM 15 aborts the process in code generation ("LLVM ERROR: Cannot select …
    fmaximum", found when a script imported drjit first): refused with the fix, never rendered with."""
    from sim.mitsuba_backend import llvm_problem
    assert llvm_problem((23, 1, 4), None, "/v/lib/libLLVM.so") is None
    assert llvm_problem((16, 0, 0), "/x/libLLVM.so", None) is None
    assert llvm_problem((), None, None) is None               # unknown: the doctor's test ray decides
    first = llvm_problem((15, 0, 6), None, "/v/lib/libLLVM.so")
    assert "libLLVM 15.0.6" in first and "imported before kinectnet's modules" in first
    assert "DRJIT_LIBLLVM_PATH=/v/lib/libLLVM.so" in first
    given = llvm_problem((15, 0, 6), "/usr/lib/libLLVM-15.so", "/v/lib/libLLVM.so")
    assert "DRJIT_LIBLLVM_PATH=/usr/lib/libLLVM-15.so points at it: unset it" in given


def _python(code: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("DRJIT_LIBLLVM_PATH", "KINECTNET_LIBLLVM_FOUND")}
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=300)


def test_importing_kinectnet_before_drjit_gives_drjit_the_venvs_libllvm():
    """calib's import points Dr.Jit at the venv's libLLVM (the karellen-llvm-core wheel), so a
    script that imports drjit after the project's modules runs LLVM ≥ 16; one that imports drjit
    first gets the system's, and — where that is too old — an error naming the fix, not an abort."""
    from calib.libllvm import find_libllvm
    if find_libllvm() is None:
        pytest.skip("no libLLVM in this environment (the karellen-llvm-core wheel)")
    after = _python("import calib, drjit, mitsuba as mi; mi.set_variant('llvm_ad_rgb'); "
                    "print(drjit.detail.llvm_version()[0])")
    assert after.returncode == 0 and int(after.stdout.split()[-1]) >= 16, after.stdout + after.stderr
    first = _python("import drjit, mitsuba as mi; mi.set_variant('llvm_ad_rgb'); "
                    "print('llvm', drjit.detail.llvm_version()[0]); from sim.mitsuba_backend import mitsuba; mitsuba()")
    system = int(first.stdout.split()[-1]) if first.stdout.startswith("llvm") else None
    if system is not None and system < 16:
        assert first.returncode != 0 and "BackendError" in first.stderr, first.stdout + first.stderr
        assert "imported before kinectnet's modules" in first.stderr and "DRJIT_LIBLLVM_PATH=" in first.stderr
    else:       # the system's libLLVM is new enough, or Dr.Jit found none (the scalar fallback warns)
        assert "LLVM ERROR" not in first.stderr, first.stderr
