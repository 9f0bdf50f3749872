"""kinectnet.doctor: every check runs and says what it found; a failing one is its line, never an
exception. (A broken DRJIT_LIBLLVM_PATH, in a fresh process: tests/kinectnet/test_bad_inputs.py.) The
variant line with a GPU: its report faked (no GPU here)."""
import sys

import pytest

from kinectnet import doctor
from kinectnet.cli import main


def test_doctor(capsys):
    assert main(["doctor"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split()[1] for ln in lines] == ["python", "mitsuba", "variant", "open3d", "opencv", "numba",
                                              "pyusb", "numerics", "allocator"]
    assert all(ln.startswith("ok") for ln in lines)
    assert "llvm_ad_rgb" in lines[1]
    # the suite asks for the CPU (tests/conftest.py); no GPU here
    assert lines[2].split(None, 2)[2] == ("llvm_ad_rgb, asked for KINECTNET_VARIANT=llvm_ad_rgb; no CUDA device found "
                                          "(renders on the CPU)"), lines[2]


@pytest.mark.parametrize("report, line", [
    ({"variant": "cuda_ad_rgb", "requested": "auto", "cuda": True, "cuda_detail": "compute capability 9.0, CUDA 12.4"},
     "cuda_ad_rgb, asked for auto (the default); CUDA device found (compute capability 9.0, CUDA 12.4)"),
    ({"variant": "llvm_ad_rgb", "requested": "auto", "cuda": True,
      "cuda_detail": "found, but cuda_ad_rgb did not start: OptiX: no libnvoptix.so"},
     "llvm_ad_rgb, asked for auto (the default); CUDA device found, but cuda_ad_rgb did not start: OptiX: no "
     "libnvoptix.so"),
])
def test_the_variant_line_says_whether_a_gpu_was_found(monkeypatch, report, line):
    from sim import mitsuba_backend as mb
    monkeypatch.delenv(mb.VARIANT_ENV, raising=False)
    monkeypatch.setattr(mb, "variant_report", lambda: report)
    assert doctor._variant() == line


def test_the_numerics_line_on_the_gpu_says_the_cpu_target_is_not_used(monkeypatch):
    from sim import mitsuba_backend as mb
    monkeypatch.setattr(mb, "drjit_target", lambda: {"cpu": "?", "width": 0, "host": "?",
                                                     "state": "not used: Mitsuba runs cuda_ad_rgb"})
    assert doctor._numerics().startswith("Dr.Jit's CPU target not used: Mitsuba runs cuda_ad_rgb; numpy ")


def test_a_failing_check_is_reported_as_its_line_never_raised(monkeypatch):
    def broken():
        raise ValueError("libfoo.so:\n   cannot open\tshared object")

    def silent():
        raise RuntimeError()
    monkeypatch.setattr(doctor, "CHECKS", (("fine", lambda: "1.2.3", True), ("broken", broken, True),
                                          ("silent", silent, False)))
    assert doctor.run_checks() == [
        doctor.Check("fine", True, "1.2.3", True),
        doctor.Check("broken", False, "ValueError: libfoo.so: cannot open shared object", True),   # one line
        doctor.Check("silent", False, "RuntimeError: RuntimeError", False)]


def test_an_old_python_is_named_with_its_version(monkeypatch):
    monkeypatch.setattr(sys, "version_info", (3, 10, 14, "final", 0))
    monkeypatch.setattr(sys, "version", "3.10.14 (main, Mar 20 2024) [GCC 12.2.0]")
    with pytest.raises(RuntimeError, match=r"^Python ≥ 3\.11 needed, found 3\.10\.14$"):
        doctor._python()


def test_the_numba_line_fails_where_the_noise_draws_are_not_numpys(monkeypatch):
    """A NumPy that draws its normals another way than the renderer's compiled copy of its
    ziggurat: named, with the version pyproject.toml pins as the way out."""
    import numpy as np

    from sim import ziggurat
    monkeypatch.setattr(ziggurat, "standard_normal_f32",
                        lambda rng, shape: rng.standard_normal(shape, dtype=np.float32) + np.float32(1.0))
    with pytest.raises(RuntimeError, match=r"normal draws \(sim.ziggurat\) differ from NumPy .* at 20000 of 20000"):
        doctor._numba()
    monkeypatch.undo()
    assert "the normal draws are NumPy's" in doctor._numba()


def test_the_numba_line_fails_where_opencvs_block_matcher_matches_another_way(monkeypatch):
    """An OpenCV whose block matcher finds other shifts than the compiled integer search: named,
    with the pinned version as the way out."""
    from sim import block_search
    real = block_search.opencv_shifts
    monkeypatch.setattr(block_search, "opencv_shifts", lambda *a: (real(*a)[0] + 1, real(*a)[1]))
    with pytest.raises(RuntimeError,
                       match=r"integer search \(sim.block_search\) differs from OpenCV .* block matcher at \d+ pixels"):
        doctor._numba()
    monkeypatch.undo()
    assert "the integer search is OpenCV's" in doctor._numba()


def test_the_numba_line_fails_where_opencvs_distance_transform_picks_another_way(monkeypatch):
    """An OpenCV whose labelled distance transform picks other nearest pixels than the compiled
    fill: named, with the pinned version as the way out."""
    from sim import nearest_known
    real = nearest_known.opencv_nearest_known
    monkeypatch.setattr(nearest_known, "opencv_nearest_known", lambda sh: real(sh)[::-1].copy())
    with pytest.raises(RuntimeError, match=r"nearest-known fill \(sim.nearest_known\) differs from OpenCV .* "
                                           r"labelled distance transform at \d+ pixels"):
        doctor._numba()
    monkeypatch.undo()
    assert "so is the nearest-known fill" in doctor._numba()
