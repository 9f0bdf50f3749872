"""kinectnet.calibrate.image_set: ``calibrate intrinsics``' input refused before any work (each
message naming what was expected and found), and its report of every image. (Calibrations of
rendered image files, through the command line: at the end, on PNG and JPG copies of the
capture in conftest.py.)"""
import math

import cv2
import numpy as np
import pytest

import kinectnet.calibrate as kc
from calib.calibration_files import load_ros_camera_info
from calib.camera import CameraModel
from calib.errors import ImageSetError, ModelError, NotEnoughViewsError
from calib.intrinsics import IntrinsicsResult, Trial
from kinectnet.calibrate.image_set import ImageCalibration, calibrate_image_files, format_image_calibration
from kinectnet.cli import main
from scenes.paper_rig import paper_kinect
from tests.cli_errors import error_line
from tests.kinectnet.calibrate.conftest import FOCAL_PCT

BOARD = (8, 6)


def write_images(folder, n, colour_from=None):
    """n blank 64 × 48 images (no board), grey; those from ``colour_from`` on are colour."""
    paths = []
    for i in range(n):
        img = np.full((48, 64), 120, np.uint8)
        if colour_from is not None and i >= colour_from:
            img = np.dstack([img, img, img + 60])
        paths.append(folder / f"v{i}.png")
        cv2.imwrite(str(paths[-1]), img)
    return paths


@pytest.mark.parametrize("kwargs, message", [
    (dict(mode="fast"), r"calibration mode must be one of \['robust', 'paper'\], found 'fast'"),
    (dict(square_size_m=0.0), r"square size must be a positive number of metres, found 0\.0"),
    (dict(square_size_m=math.nan), r"square size must be a positive number of metres, found nan"),
    (dict(square_size_m="36"), r"square size must be a positive number of metres, found '36'"),
])
def test_a_bad_mode_or_square_size_is_refused_before_an_image_is_read(tmp_path, kwargs, message):
    paths = [tmp_path / "never_read.png"]               # no such file: reading it would be another error
    with pytest.raises(ModelError, match=message):
        calibrate_image_files(paths, BOARD, **{"square_size_m": 0.036, **kwargs})


def test_no_images_or_one_given_twice_is_refused(tmp_path):
    with pytest.raises(ImageSetError, match=r"^K0_ir: no images given$"):
        calibrate_image_files([], BOARD, 0.036, label="K0_ir")
    a, b = write_images(tmp_path, 2)
    again = f"{tmp_path}/./{a.name}"                     # another spelling of the same file
    with pytest.raises(ImageSetError, match=rf"camera: each image may be given once; given twice: {again}$"):
        calibrate_image_files([a, b, again], BOARD, 0.036)


def test_ir_and_colour_images_together_are_refused_with_the_counts(tmp_path):
    paths = write_images(tmp_path, 3, colour_from=2)
    with pytest.raises(ImageSetError) as e:
        calibrate_image_files(paths, BOARD, 0.036)
    assert str(e.value).startswith(f"camera: the images are of more than one camera: 2 IR or grey ({paths[0]}, "
                                   f"{paths[1]}); 1 colour ({paths[2]}); calibrate each camera from its own images")


def test_too_few_views_with_the_board_are_named_with_the_counts(tmp_path):
    paths = write_images(tmp_path, 9)
    with pytest.raises(NotEnoughViewsError) as e:
        calibrate_image_files(paths, BOARD, 0.036, label="K0_ir")
    msg = str(e.value)
    assert msg.startswith("K0_ir: the robust mode needs at least 8 images with the board (8x6 inner corners) "
                          "found; found it in 0 of 9 (not found: "), msg
    assert msg.endswith(" …)") and str(paths[5]) in msg and str(paths[6]) not in msg     # the first six named


def test_the_report_names_every_image_used_rejected_or_not_in_the_kept_trial():
    cam = CameraModel(640, 480, 580.0, 581.5, 320.25, 240.75, [0.1, -0.2, 0.001, -0.002, 0.05])
    names = ["a.png", "bb.png", "c.png", "d.png"]
    trials = [Trial(["a.png", "bb.png"], 0.41, cam), Trial(["a.png", "d.png"], 0.2, cam)]
    r = IntrinsicsResult(cam, 0.2, ["a.png", "d.png"], {"c.png": "board not found"},
                         {"a.png": 0.1234, "d.png": 0.25}, {"fx": 0.5}, {}, trials, "paper")
    cal = ImageCalibration(r, names, (640, 480), {n: 8 for n in names} | {"d.png": 16}, BOARD, 0.036, "paper", 3,
                           1.34)
    lines = format_image_calibration(cal, out="K0.yaml").splitlines()
    assert lines[0] == ("camera calibrated from 4 image(s) of 640×480 px (16-bit, 8-bit), board 8x6 inner corners "
                        "of 36 mm, paper mode, 1.3 s")
    assert lines[1] == "  fx 580.00 ± 0.50   fy 581.50   cx 320.25   cy 240.75"
    assert lines[2] == "  k1 0.1000   k2 -0.2000   p1 0.0010   p2 -0.0020   k3 0.0500"
    assert lines[3] == "RMS reprojection error 0.200 px over 2 view(s) used; 1 rejected"
    assert lines[4:8] == ["  used      a.png   0.123 px", "  unused    bb.png  not in the kept trial",
                          "  rejected  c.png   board not found", "  used      d.png   0.250 px"]
    assert lines[8] == "paper protocol: 2 trials of 2 views, RMS (px): 0.410 0.200*  (* kept: the least RMS)"
    assert lines[9:] == ["wrote K0.yaml (ROS camera_info)"]


# --- calibrate intrinsics through the command line: image files of the rendered capture ------------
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
