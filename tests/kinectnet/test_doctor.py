"""kinectnet.doctor: every check runs and says what it found; a failing one is its line, never an
exception. (A broken DRJIT_LIBLLVM_PATH, in a fresh process: tests/kinectnet/test_bad_inputs.py.)"""
import sys

import pytest

from kinectnet import doctor
from kinectnet.cli import main


def test_doctor(capsys):
    assert main(["doctor"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split()[1] for ln in lines] == ["python", "mitsuba", "open3d", "opencv", "pyusb", "numerics"]
    assert all(ln.startswith("ok") for ln in lines)
    assert "llvm_ad_rgb" in lines[1]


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
