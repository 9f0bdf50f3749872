"""``kinectnet calibrate internal`` on a capture with projector-lit depth frames: each unit's depth
model is calibrated with its intrinsics (issue 16 item 5) and written into its files.

The capture: sensor K1 of the paper's rig, 16 views at 0.6–2.5 m, each a lamp-lit IR + colour
frame and a projector-lit depth frame of the same board pose (``kinectnet render --streams
ir_lamps,rgb,depth``). The board's pose comes from the calibrated IR camera and the lamp-lit
corners, not from the truth.
"""
import contextlib
import io
import json

import numpy as np
import pytest

from calib.calibration_files import load_kinect_calibration
from kinectnet.cli import main

# Over seeds 2, 3, 4 of the render: dc within 0.002–0.14 % of the truth (bootstrap σ ≈ 0.1 %); bound
# with margin (≈ 3σ).
DC_PCT = 0.3


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    cap = tmp_path_factory.mktemp("capture") / "cap"
    assert main(["render", "--rig", "paper", "--sensor", "K1", "--views", "16", "--seed", "2",
                 "--streams", "ir_lamps,rgb,depth", "--out", str(cap)]) == 0
    out = tmp_path_factory.mktemp("cal") / "cal"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["calibrate", "internal", str(cap), "--out", str(out)])
    assert rc == 0, buf.getvalue()
    return out, buf.getvalue(), cap


def test_the_depth_model_is_calibrated_against_the_truth(calibrated):
    out, text, _ = calibrated
    report = json.loads((out / "internal_report.json").read_text())
    (k1,) = [s for s in report["sensors"] if s["sensor"] == "K1"]
    d = k1["depth"]
    assert d is not None and d["views"] >= 12, d
    print(f"\nK1 depth model from {d['views']} views: error {d['error_percent']} %")
    assert np.all(np.abs(d["error_percent"]) < DC_PCT), d
    assert "Depth model" in text


def test_the_calibrated_depth_model_is_in_the_sensor_file(calibrated):
    out, _, _ = calibrated
    report = json.loads((out / "internal_report.json").read_text())
    (k1,) = [s for s in report["sensors"] if s["sensor"] == "K1"]
    kinect, _ = load_kinect_calibration(out / "K1.yaml")
    assert kinect.depth.distortion is not None and kinect.depth.distortion.degree == 3
    assert kinect.depth.fb == pytest.approx(k1["depth"]["fb_px_m"], rel=1e-9)
    assert kinect.depth.doff == pytest.approx(k1["depth"]["doff_kdu"], rel=1e-9)


def test_views_that_cannot_separate_dc0_from_dc1_leave_the_model_and_say_why(calibrated, tmp_path, monkeypatch):
    """Boards too alike in distance (here: a span requirement no capture meets) do not stop the
    internal calibration: the depth model stays the capture rig's, and the report says why."""
    import calib.depth_calibration as dcal
    from kinectnet.calibrate import run_internal
    _, _, cap = calibrated
    monkeypatch.setattr(dcal, "MIN_INVERSE_DEPTH_SPAN", 100.0)
    run = run_internal(cap, tmp_path / "cal", sensors=["K1"])
    (sc,) = run.sensors
    assert sc.depth is None
    assert "too similar distances" in sc.depth_skipped["calibration"]
    report = json.loads((tmp_path / "cal" / "internal_report.json").read_text())
    assert report["sensors"][0]["depth"] is None
    assert "too similar distances" in report["sensors"][0]["depth_skipped"]["calibration"]
    kinect, _ = load_kinect_calibration(tmp_path / "cal" / "K1.yaml")
    assert kinect.depth.distortion is None
