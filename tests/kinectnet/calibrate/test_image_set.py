"""kinectnet.calibrate.image_set: ``calibrate intrinsics``' input refused before any work (each
message naming what was expected and found), and its report of every image. (Calibrations of
rendered image files: tests/kinectnet/test_calibrate.py, through the command line.)"""
import math

import cv2
import numpy as np
import pytest

from calib.camera import CameraModel
from calib.errors import ImageSetError, ModelError, NotEnoughViewsError
from calib.intrinsics import IntrinsicsResult, Trial
from kinectnet.calibrate.image_set import ImageCalibration, calibrate_image_files, format_image_calibration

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
