"""kinectnet.calibrate.report: the internal calibration's numbers (``internal_report.json``) and
tables (text and Markdown) — of the rendered capture's run (conftest.py) against its truth, and of
a made-up run whose every number is known: one sensor, three views, its estimate 2 px off the
truth in the IR focal and 1 mm off in T_rgb_ir."""
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import kinectnet.calibrate as kc
from calib.extrinsics_rgb_ir import RgbIrExtrinsics
from calib.internal import InternalCalibration
from calib.intrinsics import BoardViews, IntrinsicsResult, Trial
from hardware.capture_folder import CaptureFrame
from kinectnet.calibrate.inputs import PAPER_TRIALS, PAPER_VIEWS
from kinectnet.calibrate.report import (
    format_internal_report,
    internal_report_dict,
    internal_report_markdown,
    sensor_summary,
)
from kinectnet.calibrate.results import Board, InternalRun, SensorCalibration, SensorPairs
from scenes.paper_rig import TABLE2, paper_kinect, paper_rig
from tests.kinectnet.calibrate.conftest import FOCAL_PCT, PRINCIPAL_PX, R_DEG, T_MM


# --- the rendered capture's run ---------------------------------------------------------------------
def test_internal_report_compares_with_truth(calibrated):
    out, stdout = calibrated
    report = json.loads((out / kc.REPORT_JSON).read_text())
    assert report["truth"] is True and report["mode"] == "robust"
    assert report["skipped_sensors"] == {s: "no frames in the capture folder" for s in ("K2", "K3", "K4")}
    for s in report["sensors"]:
        for cam in ("ir", "rgb"):
            e = s[cam]["errors"]
            assert s[cam]["truth"]["fx"] == getattr(paper_kinect(s["sensor"]), cam).fx
            assert abs(e["fx_pct"]) < FOCAL_PCT and abs(e["fy_pct"]) < FOCAL_PCT
            assert abs(e["cx_px"]) < PRINCIPAL_PX and abs(e["cy_px"]) < PRINCIPAL_PX
            assert np.isfinite(e["distortion_px"]) and np.isfinite(e["distortion_seen_px"])
            assert e["distortion_seen_px"] <= e["distortion_px"] + 1e-9
        t = s["T_rgb_ir"]
        assert t["errors"]["final"]["translation_mm"] < T_MM and t["errors"]["final"]["rotation_deg"] < R_DEG
        assert {"eq1", "refined_fixed_intrinsics", "joint"} <= set(t["errors"])
        # Table 2's truth row is the paper's Table 2, read as scenes/paper_rig.py reads it.
        tx, ty, tz, rx, ry, rz = TABLE2[s["sensor"]]
        np.testing.assert_allclose([t["truth"]["table2"][k] for k in ("Tx_cm", "Ty_cm", "Tz_cm", "Rx_deg", "Ry_deg",
                                                                     "Rz_deg")],
                                   [tx, ty, tz, rx, ry, rz], atol=1e-9)
    # What is printed and what the Markdown report says are the JSON's numbers.
    md = (out / kc.REPORT_MD).read_text()
    for text in (stdout, md):
        assert "TABLE 1" in text.upper() and "TABLE 2" in text.upper()
        for s in report["sensors"]:
            e = s["ir"]["estimate"]
            assert f"{e['fx']:.2f}" in text and f"{s['ir']['rms_px']:.3f}" in text
            assert f"{s['T_rgb_ir']['estimate']['table2']['Tx_cm']:.4f}" in text
            assert f"{s['T_rgb_ir']['errors']['final']['translation_mm']:.3f}" in text
            assert f"{s['sensor']} truth" in text and f"{s['sensor']} error" in text


# --- a made-up run: every number known ------------------------------------------------------------
def made_up_run(with_truth=True, mode="robust") -> InternalRun:
    """K0 of the paper's rig calibrated from views v0, v1, v2, v3 (v3 rejected by both cameras, v2
    by IR alone): IR fx 2 px over the truth (Zhang's own solve 5 px over), T_rgb_ir 1 mm off along
    the RGB camera's x; the RGB camera's RMS not a number."""
    truth = paper_kinect("K0")
    views = ("v0", "v1", "v2", "v3")
    frames = {n: CaptureFrame(n, "K0", {"ir": f"{n}_ir.png", "rgb": f"{n}_rgb.png"}, False, True, view=i)
              for i, n in enumerate(views)}
    corners = {n: np.array([[100.0 + 50 * i, 100.0], [500.0, 380.0 - 40 * i]]) for i, n in enumerate(views)}

    def result(cam, rms, used, rejected):
        return IntrinsicsResult(cam, rms, used, rejected, {n: 0.25 for n in used}, {"fx": 0.5, "fy": 0.4},
                                {}, [Trial(used, rms, cam)], mode)
    ir = result(dataclasses.replace(truth.ir, fx=truth.ir.fx + 5.0), 0.125, ["v0", "v1"],
                {"v2": "board not found", "v3": "blurred"})
    rgb = result(truth.rgb, float("nan"), ["v0", "v1", "v2"], {"v3": "board not found"})
    T = truth.T_rgb_ir.copy()
    T[0, 3] += 0.001
    ext = RgbIrExtrinsics(truth.T_rgb_ir, T, {n: T for n in views[:3]}, [], 0.5, 0.01, 0.2)
    kinect = dataclasses.replace(truth, ir=dataclasses.replace(truth.ir, fx=truth.ir.fx + 2.0), T_rgb_ir=T)
    cal = InternalCalibration("K0", kinect, ir, rgb, ext, BoardViews("K0 IR", (640, 480), corners),
                              BoardViews("K0 RGB", (640, 480), corners), mode=mode)
    pairs = SensorPairs("K0", {n: (f, f) for n, f in frames.items()}, {"p0": "projector-lit IR"}, with_truth)
    sc = SensorCalibration("K0", cal, pairs, truth if with_truth else None, [3, 0], 1.25)
    return InternalRun(Path("cap"), Path("out"), mode, 3, Board((8, 6), 0.036, "truth"), paper_rig(), "render",
                       [sc], {"K2": "no frames in the capture folder"}, [Path("out/K0.yaml"), Path("out/rig.yaml")])


def test_a_sensors_summary_holds_the_final_estimate_and_its_errors_against_the_truth():
    s = sensor_summary(made_up_run().sensors[0])
    truth = paper_kinect("K0")
    assert s["sensor"] == "K0" and s["pairs"] == 4 and s["seed"] == [3, 0] and s["seconds"] == 1.25
    assert s["unused_frames"] == {"p0": "projector-lit IR"}
    assert s["skipped_views"] == {"v2": "IR: board not found", "v3": "IR: blurred; RGB: board not found"}
    ir = s["ir"]
    assert ir["estimate"]["fx"] == pytest.approx(truth.ir.fx + 2.0)      # the final model's, not Zhang's
    assert ir["zhang"]["fx"] == pytest.approx(truth.ir.fx + 5.0)
    assert ir["errors"]["fx"] == pytest.approx(2.0) and ir["errors"]["fx_pct"] == pytest.approx(200 / 584.2)
    assert ir["errors"]["cx_px"] == ir["errors"]["cy_px"] == ir["errors"]["k1"] == 0 and ir["errors"]["fy"] == 0
    assert ir["views_used"] == ["v0", "v1"] and ir["std"] == {"fx": 0.5, "fy": 0.4}
    assert s["rgb"]["rms_px"] is None and json.dumps(s, allow_nan=False)        # NaN written as null
    t = s["T_rgb_ir"]
    assert t["final_stage"] == "refined_fixed_intrinsics" and set(t["stages"]) == {"eq1", "refined_fixed_intrinsics"}
    assert t["joint_rms_px"] is None and t["pairs"] == 3
    assert t["errors"]["final"]["translation_mm"] == pytest.approx(1.0)
    assert t["errors"]["final"]["rotation_deg"] == pytest.approx(0, abs=1e-5)   # arccos near 1: ~1e-6°
    assert t["errors"]["eq1"]["translation_mm"] == pytest.approx(0, abs=1e-9)     # Eq. 1 left at the truth
    np.testing.assert_allclose(list(t["truth"]["table2"].values()), TABLE2["K0"], atol=1e-9)
    without = sensor_summary(made_up_run(with_truth=False).sensors[0])
    assert without["has_truth"] is False and without["ir"]["truth"] is None and without["T_rgb_ir"]["errors"] is None


def test_the_run_report_names_the_board_in_mm_and_the_paper_protocol_only_in_paper_mode():
    r = internal_report_dict(made_up_run())
    assert r["board"] == {"inner_corners": [8, 6], "square_size_mm": pytest.approx(36.0), "from": "truth"}
    assert r["paper_protocol"] is None and r["truth"] is True and r["rig"] == "paper" and r["seed"] == 3
    assert r["skipped_sensors"] == {"K2": "no frames in the capture folder"}
    assert r["files"] == ["out/K0.yaml", "out/rig.yaml"] and r["seconds"] is None    # total_s not set: NaN
    paper = internal_report_dict(made_up_run(mode="paper"))
    assert paper["paper_protocol"] == {"trials": PAPER_TRIALS, "views": PAPER_VIEWS} == {"trials": 10, "views": 30}
    assert internal_report_dict(made_up_run(with_truth=False))["truth"] is False


def test_the_tables_show_the_estimate_the_truth_and_the_error_rows_and_the_views():
    text = format_internal_report(made_up_run())
    lines = text.splitlines()
    assert lines[:4] == [
        "Internal calibration (paper §3.1), robust mode (all views, outliers rejected, joint refinement), seed 3",
        "capture cap (render, rig 'paper'), board 8x6 inner corners, 36 mm squares (from truth)",
        "sensors: K0 (4 pairs)",
        "skipped (no frames in the capture folder): K2"]
    # Table 1, IR: the estimate (fx 586.20 = 584.2 + 2), ±1σ, truth and error rows
    row = next(ln.split() for ln in lines if ln.split()[:1] == ["K0"] and "586.20" in ln)
    assert row == ["K0", "586.20", "582.60", "326.70", "233.50", "0.125"]
    assert ["K0", "error", "+2.00", "+0.00", "+0.00", "+0.00"] in [ln.split() for ln in lines]
    assert lines[lines.index("Views") + 1:] == [
        "K0: 4 pairs; IR 2 views used, 2 rejected; RGB 3 used, 1 rejected; 1.2 s",
        "  T_rgb_ir from the 3 pairs: Eq. 1 spread 0.50 mm / 0.010°, 0 outlier pair(s) dropped; refined "
        "(intrinsics fixed) RMS 0.200 px",
        "  skipped v2: IR: board not found",
        "  skipped v3: IR: blurred; RGB: board not found"]
    assert "Accuracy against the truth: T_rgb_ir" in text
    assert "K0 truth" not in format_internal_report(made_up_run(with_truth=False))
    md = internal_report_markdown(made_up_run()).splitlines()
    assert md[0] == "# Internal calibration report" and md[2] == f"- {lines[0]}"
    assert "## Accuracy against the truth" in md and "- skipped v2: IR: board not found" not in md
    assert "  - skipped v2: IR: board not found" in md
    assert md[-1].startswith("Files: K0.yaml, rig.yaml. rig.yaml holds the estimated Kinect models")
    assert "## Accuracy against the truth" not in internal_report_markdown(made_up_run(with_truth=False))
