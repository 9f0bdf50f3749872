"""``kinectnet calibrate internal`` on a capture with projector-lit depth frames: each unit's depth
model is calibrated with its intrinsics (issue 16 item 5) and written into its files.

The capture: sensor K1 of the paper's rig as a real unit (``scenes.paper_rig.real_unit_kinect``:
Herrera's unit's depth model, ≈ 2.5 % of depth off the nominal one at 2.5 m, and a disparity
distortion of its magnitude), 16 views at 0.6–2.5 m, each a lamp-lit IR + colour frame and a
projector-lit depth frame of the same board pose (``kinectnet render --streams
ir_lamps,rgb,depth`` of a rig file holding that unit). The board's pose comes from the calibrated
IR camera and the lamp-lit corners, not from the truth.
"""
import contextlib
import io
import json

import numpy as np
import pytest

from calib.calibration_files import load_kinect_calibration
from calib.rig import Rig, RigSensor
from calib.rig_yaml import save_rig
from kinectnet.cli import main
from scenes.paper_rig import paper_kinect, paper_rig, real_unit_kinect

# Over seeds 2, 3, 4 of the render: dc −0.12 … −0.27 % of the truth (the calibrated IR focal's error
# carries into the boards' distances; seed 4 fits no distortion, its bowl goes into dc); ≈ 2 × the widest.
DC_PCT = 0.6
# The reported σ of dc (the views' bootstrap and the IR focal's σ, 0.10–0.23 % from 16 views) against
# the error, seeds 2–6: 0.42–1.09 σ (the bootstrap alone: 0.046–0.094 %, seed 2's error 3.2 of those).
DC_SIGMAS = 2.5
# z of the whole image at 2.5 m against the unit's truth, mm: the nominal model +59 (95th percentile
# of |error| 64.5); calibrated, over seeds 2–4, median −0.1 … +3.7, 95th percentile 9.3–10.8.
NOMINAL_MIN_MM, CALIBRATED_MEDIAN_MM, CALIBRATED_P95_MM = 40.0, 10.0, 25.0


def real_unit_rig() -> Rig:
    full = paper_rig()
    return Rig((RigSensor("K1", real_unit_kinect("K1"), full.sensor("K1").T_ref_sensor),), "K1", full.T_world_ref,
               name="real-unit")


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    cap = tmp_path_factory.mktemp("capture") / "cap"
    rig_file = tmp_path_factory.mktemp("rig") / "rig.yaml"
    save_rig(real_unit_rig(), rig_file)
    assert main(["render", "--rig", str(rig_file), "--sensor", "K1", "--views", "16", "--seed", "2",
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


def test_the_reported_uncertainty_covers_the_error(calibrated):
    """dc's σ holds the board distances' scale: the IR focal's σ, which the bootstrap over views
    cannot see and which, from 16 views, is larger than the views' own spread."""
    out, text, _ = calibrated
    (k1,) = json.loads((out / "internal_report.json").read_text())["sensors"]
    d = k1["depth"]
    rel_sigma = 100 * np.abs(np.array(d["dc_sigma"]) / np.array(d["dc"]))
    print(f"\nK1 dc error {d['error_percent']} %, σ {rel_sigma} % (scale {d['scale_sigma_percent']:.3f} %)")
    assert d["scale_sigma_percent"] > 0
    assert np.all(np.abs(d["error_percent"]) <= DC_SIGMAS * rel_sigma), (d["error_percent"], rel_sigma)
    assert "boards' distance scale" in text


def test_the_calibrated_depth_model_is_in_the_sensor_file(calibrated):
    out, _, _ = calibrated
    report = json.loads((out / "internal_report.json").read_text())
    (k1,) = [s for s in report["sensors"] if s["sensor"] == "K1"]
    kinect, _ = load_kinect_calibration(out / "K1.yaml")
    assert kinect.depth.distortion is not None and kinect.depth.distortion.degree == k1["depth"]["distortion_degree"]
    assert kinect.depth.fb == pytest.approx(k1["depth"]["fb_px_m"], rel=1e-9)
    assert kinect.depth.doff == pytest.approx(k1["depth"]["doff_kdu"], rel=1e-9)


def test_the_calibrated_model_takes_the_units_depth_error_away(calibrated):
    """Over the whole image at 2.5 m, z of the unit's own raw values through the nominal model
    (what the pipeline has without a depth calibration) and through the calibrated one, against
    the unit's truth."""
    out, _, _ = calibrated
    kinect, _ = load_kinect_calibration(out / "K1.yaml")
    fitted = json.loads((out / "internal_report.json").read_text())["sensors"][0]["depth"]
    assert kinect.depth.doff == pytest.approx(fitted["doff_kdu"], rel=1e-9)   # the fit, not the capture rig's
    true = real_unit_kinect("K1").depth
    chip = np.rint(true.distortion.distorted(np.full((480, 640), float(true.raw_from_z(2.5)))))
    z_true = true.z_from_raw(chip)
    nominal = (paper_kinect("K1").depth.z_from_raw(chip) - z_true) * 1000
    calib = (kinect.depth.z_from_raw(chip) - z_true) * 1000
    print(f"\nK1 at 2.5 m, error mm: nominal median {np.median(nominal):+.1f}; calibrated median "
          f"{np.median(calib):+.1f}, 95th percentile of |error| {np.percentile(np.abs(calib), 95):.1f}")
    assert np.median(nominal) > NOMINAL_MIN_MM
    assert abs(np.median(calib)) < CALIBRATED_MEDIAN_MM
    assert np.percentile(np.abs(calib), 95) < CALIBRATED_P95_MM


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
    rig_depth = real_unit_kinect("K1").depth        # the capture rig's, as it wrote it
    assert kinect.depth.doff == pytest.approx(rig_depth.doff)
    assert kinect.depth.distortion.beta == rig_depth.distortion.beta
