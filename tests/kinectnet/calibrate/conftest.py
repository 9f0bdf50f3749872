"""The capture that ``kinectnet calibrate`` is tested on, shared by test_internal.py, test_report.py
and test_image_set.py (the helpers are imported from here: ``from tests.kinectnet.calibrate.conftest
import ...``).

The capture: sensors K0 and K1 of the paper's rig, 16 views each, lamp-lit IR + RGB
(``kinectnet render --streams ir_lamps,rgb``), rendered once for the package (and once for a whole
pytest-xdist run: the first worker to need it renders it, the others read it). Sixteen views
calibrate less tightly than the issue's hundred, so the accuracy bounds here are looser than
issue 3's (those are checked on 100 views in tests/calib/test_internal.py):
"""
import contextlib
import fcntl
import io
import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from hardware.capture_folder import INDEX_NAME, read_capture_folder
from kinectnet.cli import main

VIEWS = 16
SENSORS = ("K0", "K1")
# Bounds for 16 views (named per quantity; issue 3's for 100 views: 0.2 %, 1.5 px, 1.5 mm, 0.1°).
FOCAL_PCT = 1.0
PRINCIPAL_PX = 3.0
T_MM = 2.0
R_DEG = 0.2


def no_output(out: Path) -> bool:
    """Nothing written: no folder, or one with nothing in it (no staging folder either)."""
    return not out.exists() or not os.listdir(out)


def copy_capture(capture: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "cap"
    shutil.copytree(capture, dst)
    return dst


def frame_files(cap: Path, sensor: str) -> list[dict]:
    return [f for f in yaml.safe_load((cap / INDEX_NAME).read_text())["frames"] if f["sensor"] == sensor]


def _render(out: Path) -> None:
    assert main(["render", "--rig", "paper", "--sensor", *SENSORS, "--views", str(VIEWS), "--seed", "1",
                 "--streams", "ir_lamps,rgb", "--out", str(out)]) == 0


@pytest.fixture(scope="package")
def capture(tmp_path_factory) -> Path:
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        out = tmp_path_factory.mktemp("capture") / "cap"
        _render(out)
        return out
    # Under pytest-xdist (`make test`, a module per worker) this package's three modules may run
    # on different workers: the run's workers share its base folder (the controller's, made afresh
    # for each run: the workers' are in it), and the capture in it, rendered under a lock by
    # whichever worker comes first (one that failed left no "done": the next one renders).
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID", "")
    shared = tmp_path_factory.getbasetemp().parent / f"kinectnet_calibrate_capture_{run}"
    out = shared / "cap"
    shared.mkdir(exist_ok=True)
    with open(shared / "lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (shared / "done").exists():
            shutil.rmtree(out, ignore_errors=True)
            _render(out)
            (shared / "done").touch()
    return out


@pytest.fixture(scope="package")
def calibrated(capture, tmp_path_factory):
    """``kinectnet calibrate internal CAPTURE --out OUT`` (robust mode): (out, stdout)."""
    out = tmp_path_factory.mktemp("cal") / "cal"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):  # capsys is per test; this fixture is per package
        rc = main(["calibrate", "internal", str(capture), "--out", str(out)])
    assert rc == 0, buf.getvalue()
    return out, buf.getvalue()


@pytest.fixture(scope="package")
def png_sets(capture, tmp_path_factory):
    """Ten views of K0's IR camera as 16-bit and 8-bit grey PNGs and K0's colour camera as
    8-bit colour JPGs, plus a blank image, a file that is no image, and a half-size image."""
    d = tmp_path_factory.mktemp("images")
    c = read_capture_folder(capture)
    frames = c.frames_of("K0")[:10]
    sets = {"ir16": [], "ir8": [], "rgb": []}
    for f in frames:
        ir = c.load(f, "ir")
        for key, img, ext in (("ir16", ir, "png"), ("ir8", (ir >> 2).astype(np.uint8), "png"),
                              ("rgb", cv2.cvtColor(c.load(f, "rgb"), cv2.COLOR_RGB2BGR), "jpg")):
            p = d / f"{key}_{f.id}.{ext}"
            cv2.imwrite(str(p), img, [cv2.IMWRITE_JPEG_QUALITY, 98] if ext == "jpg" else [])
            sets[key].append(str(p))
    cv2.imwrite(str(d / "blank.png"), np.full((480, 640), 128, np.uint8))
    (d / "notes.png").write_text("not an image")
    cv2.imwrite(str(d / "small.png"), np.full((240, 320), 128, np.uint8))
    return d, sets
