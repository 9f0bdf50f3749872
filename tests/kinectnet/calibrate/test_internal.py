"""kinectnet.calibrate.internal and ``kinectnet calibrate internal``: the internal calibration of a
rendered capture folder, run through the command line in-process (the capture, rendered once:
conftest.py; its report's numbers and tables: test_report.py), and the run's parts on small
made-up inputs: the board a capture shows, frames paired by view, a unit's focal scale σ, the rig
of the calibrated sensors.
"""
import dataclasses
import json
import math
import os
import shutil
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import yaml

import kinectnet.calibrate as kc
from calib.calibration_files import load_kinect_calibration, load_ros_camera_info
from calib.errors import ImageSetError, ModelError, OutputError
from calib.intrinsics import IntrinsicsResult
from calib.output_policy import MARKER
from calib.rig_yaml import load_rig
from hardware.capture_folder import INDEX_NAME, BoardTruth, CaptureFolder, CaptureFrame, FrameTruth, read_capture_folder
from kinectnet.calibrate.internal import estimated_rig, focal_scale_sigma
from kinectnet.cli import main
from scenes.paper_rig import paper_kinect, paper_rig
from tests.cli_errors import error_line
from tests.kinectnet.calibrate.conftest import SENSORS, VIEWS, copy_capture, frame_files, no_output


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


# --- the run's parts, on made-up captures -----------------------------------------------------------
def made_up_capture(frames=(), scene=None) -> CaptureFolder:
    """A capture folder of the paper's rig that is its index alone (no image is read)."""
    return CaptureFolder(Path("cap"), paper_rig(), tuple(frames), "render", scene)


def board_truth(squares, size) -> FrameTruth:
    return FrameTruth(np.eye(4), np.eye(4), BoardTruth(squares, size, np.eye(4), np.zeros((0, 2)), np.zeros((0, 2))))


def test_the_board_is_the_options_else_the_frames_truth_else_the_scene():
    truth = [CaptureFrame("f0", "K0", {}, truth=board_truth((9, 7), 0.036))]
    assert kc.board_of_capture(made_up_capture(truth)) == kc.Board((8, 6), 0.036, "truth")   # inner corners
    scene = {"board_squares": [7, 5], "board_square_size_m": 0.05}
    assert kc.board_of_capture(made_up_capture((), scene)) == kc.Board((6, 4), 0.05, "scene")
    assert kc.board_of_capture(made_up_capture(truth, scene), square_size_m=0.1) == kc.Board((8, 6), 0.1,
                                                                                             "options+truth")
    assert kc.board_of_capture(made_up_capture(truth), (5, 4), 0.02) == kc.Board((5, 4), 0.02, "options")
    with pytest.raises(ModelError, match=r"neither its frames' truth nor its scene description says which board"):
        kc.board_of_capture(made_up_capture((), {"board_squares": [7, 5]}))          # no square size
    two = [*truth, CaptureFrame("f1", "K0", {}, truth=board_truth((5, 4), 0.036))]
    with pytest.raises(ImageSetError, match=r"its frames show different boards"):
        kc.board_of_capture(made_up_capture(two))


def test_frames_of_two_boards_take_the_board_the_options_give():
    two = [CaptureFrame(f"f{i}", "K0", {}, truth=board_truth(sq, 0.036)) for i, sq in enumerate([(9, 7), (5, 4)])]
    assert kc.board_of_capture(made_up_capture(two), (8, 6), 0.036) == kc.Board((8, 6), 0.036, "options")


def test_a_view_of_two_frames_pairs_its_lamp_lit_ir_with_its_lamp_lit_colour():
    frames = [CaptureFrame("a", "K0", {"ir": "a.png"}, ir_projector=False, lamps=True, view=0),
              CaptureFrame("b", "K0", {"rgb": "b.png"}, lamps=False, view=0),
              CaptureFrame("c", "K0", {"rgb": "c.png"}, lamps=True, view=0),
              CaptureFrame("d", "K0", {"ir": "d.png"}, ir_projector=True, view=0),
              CaptureFrame("e", "K0", {"ir": "e.png", "rgb_bayer": "e.pgm"}, ir_projector=False, lamps=True, view=1)]
    p = kc.pair_frames(made_up_capture(frames), "K0")
    assert {n: (a.id, b.id) for n, (a, b) in p.pairs.items()} == {"a+c": ("a", "c"), "e": ("e", "e")}
    assert p.unused == {"b": "a second colour frame of a view already paired", "d": "projector-lit IR"}
    assert p.has_truth is False
    lonely = [*frames, CaptureFrame("f", "K0", {"ir": "f.png"}, ir_projector=False, lamps=True, view=2)]
    with pytest.raises(ImageSetError, match=r"1 lamp-lit IR without colour \(f \(view 2\)\), 0 colour without"):
        kc.pair_frames(made_up_capture(lonely), "K0")


def test_the_focal_scale_sigma_is_the_mean_relative_sigma_of_fx_and_fy():
    cam = paper_kinect("K0").ir                                            # fx 584.2, fy 582.6
    r = IntrinsicsResult(cam, 0.1, [], {}, {}, {"fx": 1.1684, "fy": 2.9130}, {}, [], "robust")
    assert focal_scale_sigma(r) == pytest.approx(0.5 * (0.002 + 0.005))
    assert math.isnan(focal_scale_sigma(dataclasses.replace(r, std=None)))   # the paper protocol: no covariance


def test_the_estimated_rig_keeps_the_capture_rigs_poses_from_the_first_calibrated_sensor_without_its_reference():
    rig = paper_rig()                                                      # K1 the reference

    def run(names):
        sensors = [kc.SensorCalibration(n, SimpleNamespace(kinect=dataclasses.replace(
            rig.kinect(n), ir=dataclasses.replace(rig.kinect(n).ir, fx=600.0 + i))), None, None, [0, i], 0.0)
            for i, n in enumerate(names)]
        return kc.InternalRun(Path("cap"), Path("out"), "robust", 0, kc.Board((8, 6), 0.036, "truth"), rig,
                              "render", sensors, {}, [])
    est = estimated_rig(run(["K2", "K0"]))
    assert est.names == ["K2", "K0"] and est.reference == "K2"
    np.testing.assert_allclose(est.sensor("K2").T_ref_sensor, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(est.T_a_b("K2", "K0"), rig.T_a_b("K2", "K0"), atol=1e-12)
    np.testing.assert_allclose(est.T_world_sensor("K0"), rig.T_world_sensor("K0"), atol=1e-12)
    assert est.kinect("K0").ir.fx == 601.0 and est.kinect("K2").ir.fx == 600.0   # the estimated models
    assert estimated_rig(run(["K0", "K1"])).reference == "K1"


def test_sensors_calibrated_two_at_a_time_give_what_one_after_another_gives(capture, tmp_path, monkeypatch):
    """Each sensor from its own frames and its own seed: on two threads the calibrations are those
    of one thread, bit for bit, and in the rig's order."""
    import kinectnet.calibrate.internal as ki
    runs = {}
    for n in (1, 2):
        monkeypatch.setattr(ki, "serial_work_threads", lambda n=n: n)
        runs[n] = ki.run_internal(capture, tmp_path / f"cal{n}")
    assert [c.sensor for c in runs[2].sensors] == [c.sensor for c in runs[1].sensors] == list(SENSORS)
    for a, b in zip(runs[1].sensors, runs[2].sensors):
        ka, kb = a.calibration.kinect, b.calibration.kinect
        for cam in ("ir", "rgb"):
            np.testing.assert_array_equal(getattr(ka, cam).K, getattr(kb, cam).K, err_msg=f"{a.sensor} {cam}")
            np.testing.assert_array_equal(getattr(ka, cam).dist, getattr(kb, cam).dist, err_msg=f"{a.sensor} {cam}")
        np.testing.assert_array_equal(ka.T_ir_rgb, kb.T_ir_rgb, err_msg=a.sensor)
