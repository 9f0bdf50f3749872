"""kinectnet.calibrate and ``kinectnet calibrate``: one camera from image files, and the internal
calibration of a rendered capture folder, run through the command line in-process.

The capture: sensors K0 and K1 of the paper's rig, 16 views each, lamp-lit IR + RGB
(``kinectnet render --streams ir_lamps,rgb``), rendered once for the module. Sixteen views
calibrate less tightly than the issue's hundred, so the accuracy bounds here are looser than
issue 3's (those are checked on 100 views in tests/calib/test_internal.py):
"""
import contextlib
import io
import json
import os
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

import kinectnet.calibrate as kc
from calib.calibration_files import load_kinect_calibration, load_ros_camera_info
from calib.errors import OutputError
from calib.output_policy import MARKER
from calib.rig_yaml import load_rig
from hardware.capture_folder import INDEX_NAME, read_capture_folder
from kinectnet.cli import main
from scenes.paper_rig import TABLE2, paper_kinect
from tests.cli_errors import error_line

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


@pytest.fixture(scope="module")
def capture(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("capture") / "cap"
    assert main(["render", "--rig", "paper", "--sensor", *SENSORS, "--views", str(VIEWS), "--seed", "1",
                 "--streams", "ir_lamps,rgb", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def calibrated(capture, tmp_path_factory):
    """``kinectnet calibrate internal CAPTURE --out OUT`` (robust mode): (out, stdout)."""
    out = tmp_path_factory.mktemp("cal") / "cal"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):  # capsys is per test; this fixture is per module
        rc = main(["calibrate", "internal", str(capture), "--out", str(out)])
    assert rc == 0, buf.getvalue()
    return out, buf.getvalue()


def copy_capture(capture: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "cap"
    shutil.copytree(capture, dst)
    return dst


def frame_files(cap: Path, sensor: str) -> list[dict]:
    return [f for f in yaml.safe_load((cap / INDEX_NAME).read_text())["frames"] if f["sensor"] == sensor]


# --- the capture is the input calibrate internal wants -------------------------------------------
def test_render_makes_synchronised_pairs(capture):
    c = read_capture_folder(capture)
    for s in SENSORS:
        frames = c.frames_of(s)
        assert len(frames) == VIEWS  # one frame per view: lamp-lit IR and colour together
        assert all(f.ir_projector is False and f.lamps and {"ir", "rgb"} <= set(f.files) for f in frames)
        p = kc.pair_frames(c, s)
        assert len(p.pairs) == VIEWS and p.has_truth
        assert all(a is b for a, b in p.pairs.values())


# --- calibrate internal: the files, the tables, the truth ----------------------------------------
def test_internal_writes_loadable_files(calibrated, capture):
    out, _ = calibrated
    names = {p.name for p in out.iterdir()}
    for s in SENSORS:
        assert {f"{s}.yaml", f"{s}_ir.yaml", f"{s}_rgb.yaml", f"{s}_ir_opencv.yml", f"{s}_rgb_opencv.yml"} <= names
    assert {"rig.yaml", kc.REPORT_MD, kc.REPORT_JSON} <= names
    assert not [n for n in names if n.startswith(".")]  # no staging folder left
    report = json.loads((out / kc.REPORT_JSON).read_text())
    for s in report["sensors"]:
        kinect, meta = load_kinect_calibration(out / f"{s['sensor']}.yaml")
        assert meta["name"] == s["sensor"]
        assert kinect.ir.fx == s["ir"]["estimate"]["fx"] and kinect.rgb.cy == s["rgb"]["estimate"]["cy"]
        extra = meta["extra"]
        assert extra["ir"]["rms_px"] == pytest.approx(s["ir"]["rms_px"])
        assert len(extra["ir"]["views_used"]) == VIEWS and set(extra["rgb"]["std"]) >= {"fx", "k1"}
        assert extra["ir"]["trials"] and extra["pairs"] == VIEWS
        ros, name = load_ros_camera_info(out / f"{s['sensor']}_rgb.yaml")
        assert name == f"{s['sensor']}_rgb" and ros.fx == kinect.rgb.fx
    rig = load_rig(out / "rig.yaml")
    truth_rig = read_capture_folder(capture).rig
    assert rig.names == list(SENSORS) and rig.reference == "K1"
    np.testing.assert_allclose(rig.T_a_b("K1", "K0"), truth_rig.T_a_b("K1", "K0"), atol=1e-12)
    assert rig.kinect("K0").ir.fx == load_kinect_calibration(out / "K0.yaml")[0].ir.fx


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


def test_paper_mode_needs_30_views(capture, tmp_path, capsys):
    out = tmp_path / "cal"
    assert main(["calibrate", "internal", str(capture), "--out", str(out), "--mode", "paper"]) == 2
    line = error_line(capsys)
    assert "sensor K0" in line and "at least 30" in line and f"has {VIEWS} pairs" in line
    assert no_output(out)


def test_sensor_without_frames(capture, tmp_path, capsys):
    out = tmp_path / "cal"
    assert main(["calibrate", "internal", str(capture), "--out", str(out), "--sensor", "K2"]) == 2
    line = error_line(capsys)
    assert "sensor K2" in line and "no frames" in line and "K0, K1" in line
    assert no_output(out)
    assert main(["calibrate", "internal", str(capture), "--out", str(out), "--sensor", "K9"]) == 2
    assert "no sensor 'K9'" in error_line(capsys) and no_output(out)


def test_ir_and_rgb_that_do_not_pair(capture, tmp_path, capsys):
    cap = copy_capture(capture, tmp_path)
    index = yaml.safe_load((cap / INDEX_NAME).read_text())
    lonely = [f for f in index["frames"] if f["sensor"] == "K1"][3]
    for k in ("rgb", "rgb_bayer"):
        del lonely["files"][k]
    (cap / INDEX_NAME).write_text(yaml.safe_dump(index, sort_keys=False))
    out = tmp_path / "cal"
    assert main(["calibrate", "internal", str(cap), "--out", str(out)]) == 2
    line = error_line(capsys)
    assert "sensor K1" in line and "pair up" in line and f"{lonely['id']} (view 3)" in line
    assert "1 lamp-lit IR without colour" in line
    assert no_output(out)


def test_mixed_image_sizes(capture, tmp_path, capsys):
    cap = copy_capture(capture, tmp_path)
    bad = cap / frame_files(cap, "K1")[5]["files"]["ir"]
    cv2.imwrite(str(bad), np.full((240, 320), 300, np.uint16))
    out = tmp_path / "cal"
    assert main(["calibrate", "internal", str(cap), "--out", str(out)]) == 2
    line = error_line(capsys)
    assert str(bad) in line and "(480, 640)" in line and "(240, 320)" in line
    assert no_output(out)


def test_image_without_board_is_a_named_skip(capture, tmp_path, capsys):
    cap = copy_capture(capture, tmp_path)
    f = frame_files(cap, "K1")[2]
    cv2.imwrite(str(cap / f["files"]["ir"]), np.full((480, 640), 300, np.uint16))  # a blank wall
    out = tmp_path / "cal"
    assert main(["calibrate", "internal", str(cap), "--out", str(out), "--sensor", "K1"]) == 0
    stdout = capsys.readouterr().out
    assert f"skipped {f['id']}: IR: board not found" in stdout
    s, = json.loads((out / kc.REPORT_JSON).read_text())["sensors"]
    assert s["skipped_views"] == {f["id"]: "IR: board not found"}
    assert len(s["ir"]["views_used"]) == VIEWS - 1 and len(s["rgb"]["views_used"]) == VIEWS
    assert f["id"] in s["ir"]["views_rejected"] and s["T_rgb_ir"]["pairs"] == VIEWS - 1
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["K1.yaml", "K1_ir.yaml", "K1_rgb.yaml", "K1_ir_opencv.yml", "K1_rgb_opencv.yml", "rig.yaml",
         kc.REPORT_MD, kc.REPORT_JSON, MARKER])


def test_capture_without_truth(capture, tmp_path, capsys):
    """A real capture: no truth block, no scene description; the board comes from the options."""
    cap = copy_capture(capture, tmp_path)
    index = yaml.safe_load((cap / INDEX_NAME).read_text())
    for f in index["frames"]:
        del f["truth"]
    index.update(source="kinect", scene=None)
    (cap / INDEX_NAME).write_text(yaml.safe_dump(index, sort_keys=False))
    out = tmp_path / "cal"
    assert main(["calibrate", "internal", str(cap), "--out", str(out), "--sensor", "K1"]) == 2
    assert "give the board's inner corners and square size (--corners 8x6 --square-mm 36" in error_line(capsys)
    assert no_output(out)
    assert main(["calibrate", "internal", str(cap), "--out", str(out), "--sensor", "K1", "--corners", "8x6",
                 "--square-mm", "36"]) == 0
    stdout = capsys.readouterr().out
    assert "TABLE 2" in stdout and "K1 truth" not in stdout and "Accuracy against the truth" not in stdout
    report = json.loads((out / kc.REPORT_JSON).read_text())
    s, = report["sensors"]
    assert report["truth"] is False and s["ir"]["truth"] is None and s["T_rgb_ir"]["errors"] is None
    assert report["board"] == {"inner_corners": [8, 6], "square_size_mm": 36.0, "from": "options"}
    assert load_kinect_calibration(out / "K1.yaml")[0].ir.fx == s["ir"]["estimate"]["fx"]


def test_existing_files_are_kept_without_overwrite(calibrated, capture, capsys):
    out, _ = calibrated
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert main(["calibrate", "internal", str(capture), "--out", str(out), "--sensor", "K1"]) == 2
    line = error_line(capsys)
    assert "exists and is not empty" in line and "pass --overwrite" in line
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    # the capture's own folder (or one holding it) is never the output, even with --overwrite
    assert main(["calibrate", "internal", str(capture), "--out", str(capture.parent), "--overwrite"]) == 2
    assert "holds this run's input" in error_line(capsys) and (capture / "frames.yaml").is_file()


def test_failure_part_way_writes_nothing(calibrated, capture, tmp_path, capsys, monkeypatch):
    out = tmp_path / "cal"
    shutil.copytree(calibrated[0], out)               # an earlier calibration, kinectnet's
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def fail(*args, **kwargs):
        raise OutputError("disk full (simulated)")
    monkeypatch.setattr(kc.internal, "save_rig", fail)  # after the sensor files, before the reports
    assert main(["calibrate", "internal", str(capture), "--out", str(out), "--sensor", "K1", "--overwrite"]) == 2
    assert "disk full" in error_line(capsys)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(os.listdir(tmp_path)) == ["cal"], "no partial folder left beside it"
    new = tmp_path / "new"
    assert main(["calibrate", "internal", str(capture), "--out", str(new), "--sensor", "K1"]) == 2
    assert not new.exists()  # the folder it made is gone too


# --- calibrate intrinsics: image files --------------------------------------------------------------
@pytest.fixture(scope="module")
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


def test_intrinsics_from_png_files(png_sets, tmp_path, capsys):
    d, sets = png_sets
    truth = paper_kinect("K0")
    results, texts = {}, {}
    for key, extra in (("ir16", [str(d / "blank.png")]), ("ir8", []), ("rgb", [])):
        out = tmp_path / f"{key}.yaml"
        assert main(["calibrate", "intrinsics", *sets[key], *extra, "--corners", "8x6", "--square-mm", "36",
                     "--out", str(out)]) == 0
        text = capsys.readouterr().out
        cam, name = load_ros_camera_info(out)
        assert name == key and (cam.width, cam.height) == (640, 480)
        true = truth.rgb if key == "rgb" else truth.ir
        assert abs(cam.fx - true.fx) / true.fx * 100 < 2 * FOCAL_PCT  # ten views
        assert "RMS reprojection error" in text and f"over {len(sets[key])} view(s) used" in text
        used = [ln.split()[1] for ln in text.splitlines() if ln.lstrip().startswith("used ")]
        assert used == sets[key]
        results[key], texts[key] = cam, text
    assert "(16-bit, 8-bit)" in texts["ir16"] and "(8-bit)" in texts["ir8"]
    rejected = [ln.split() for ln in texts["ir16"].splitlines() if ln.lstrip().startswith("rejected")]
    assert rejected == [["rejected", str(d / "blank.png"), "board", "not", "found"]]
    # 8- and 16-bit copies of one set calibrate alike (16-bit data is not cut to its low byte).
    assert abs(results["ir8"].fx - results["ir16"].fx) < 0.5
    # issue 20: an existing file is replaced only with --overwrite (and only one kinectnet wrote)
    out = tmp_path / "ir8.yaml"
    before = out.read_bytes()
    argv = ["calibrate", "intrinsics", *sets["ir8"][:8], "--corners", "8x6", "--square-mm", "36", "--out", str(out)]
    assert main(argv) == 2
    assert "exists; refusing to replace it: pass --overwrite" in error_line(capsys) and out.read_bytes() == before
    assert main([*argv, "--overwrite"]) == 0 and out.read_bytes() != before
    capsys.readouterr()


def test_intrinsics_refuses_ir_and_colour_images_mixed(png_sets, tmp_path, capsys):
    """Issue 20, case 8: one camera was calibrated from both (fx between IR's and colour's)."""
    d, sets = png_sets
    assert [kc.image_kind(kc.read_image(p)) for p in (sets["ir16"][0], sets["ir8"][0], sets["rgb"][0])] == [
        "IR or grey", "IR or grey", "colour"]
    out = tmp_path / "cam.yaml"
    assert main(["calibrate", "intrinsics", *sets["ir16"][:6], *sets["rgb"][:4], "--corners", "8x6",
                 "--square-mm", "36", "--out", str(out)]) == 2
    line = error_line(capsys)
    assert ("the images are of more than one camera: 6 IR or grey (" in line and "; 4 colour (" in line
            and "calibrate each camera from its own images" in line), line
    assert not out.exists()


def test_intrinsics_names_what_is_wrong(png_sets, tmp_path, capsys):
    d, sets = png_sets
    out = tmp_path / "cam.yaml"
    args = ["--corners", "8x6", "--square-mm", "36", "--out", str(out)]
    cases = [
        ([*sets["ir8"], str(d / "notes.png")], f"image {d / 'notes.png'}: not a decodable image"),
        ([*sets["ir8"], str(d / "missing.png")], f"image {d / 'missing.png'}: no such file"),
        ([*sets["ir8"], str(d / "small.png")], "images of different sizes"),
        (sets["ir8"][:5] + [str(d / "blank.png")], "needs at least 8 images with the board (8x6 inner corners) "
                                                   "found; found it in 5 of 6"),
    ]
    for images, message in cases:
        assert main(["calibrate", "intrinsics", *images, *args]) == 2
        assert message in error_line(capsys)
        assert not out.exists()
    assert main(["calibrate", "intrinsics", *sets["ir8"], *args, "--mode", "paper"]) == 2
    assert "at least 30" in error_line(capsys) and not out.exists()
    assert main(["calibrate", "intrinsics", *sets["ir8"], "--corners", "8-6", "--square-mm", "36",
                 "--out", str(out)]) == 2
    assert "argument --corners: expected inner corners as COLUMNSxROWS" in capsys.readouterr().err
    assert not out.exists()
