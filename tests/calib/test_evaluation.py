"""The error measures against hand-computed values: a principal-point shift moves every pixel by
the shift, a focal error grows with the distance from the principal point, a pure radial
distortion's effect is largest at the image corner, and a transform's errors in mm and degrees."""
from dataclasses import replace

import numpy as np
import pytest

from calib.camera import CameraModel
from calib.evaluation import camera_errors, distortion_effect_px, image_grid, mapping_error_px, transform_errors
from calib.transforms import R_from_euler_xyz_deg, make_T

PINHOLE = CameraModel(640, 480, 580.0, 585.0, 318.0, 242.0)


def test_the_grid_spans_the_image_and_within_keeps_only_the_hull():
    uv = image_grid(PINHOLE, grid=5)
    assert uv.shape == (25, 2) and {tuple(p) for p in uv[[0, 4, 20, 24]]} == {(0, 0), (639, 0), (0, 479), (639, 479)}
    box = np.array([[100, 100], [400, 100], [400, 300], [100, 300]])
    inside = image_grid(PINHOLE, grid=5, within=box)     # columns 0, 159.75, 319.5, 479.25, 639
    assert sorted({float(u) for u in inside[:, 0]}) == [159.75, 319.5] and set(inside[:, 1]) == {119.75, 239.5}


def test_a_principal_point_shift_moves_every_pixel_by_the_shift_and_is_no_distortion():
    true = replace(PINHOLE, dist=np.array([0.05, -0.1, 0, 0, 0]))     # the same distortion in both
    est = replace(true, cx=true.cx + 2.0, cy=true.cy - 1.0)
    e = camera_errors(est, true)
    assert e["cx_px"] == 2.0 and e["cy_px"] == -1.0 and e["fx_pct"] == 0.0 and e["fy_pct"] == 0.0
    assert e["mapping_px"] == pytest.approx(np.sqrt(5.0), abs=1e-6)
    assert e["distortion_px"] == pytest.approx(0.0, abs=1e-6)     # each about its own principal point


def test_a_focal_error_grows_with_the_distance_from_the_principal_point():
    est = replace(PINHOLE, fx=PINHOLE.fx * 1.01)
    e = camera_errors(est, PINHOLE, within=np.array([[218, 142], [418, 142], [418, 342], [218, 342]]))
    assert e["fx_pct"] == pytest.approx(1.0, abs=1e-12)
    # the whole image: 1 % of the farthest column's offset, 321 px (x = 639) → 3.21 px
    assert e["mapping_px"] == pytest.approx(0.01 * 321.0, abs=1e-9)
    # the seen box's grid columns (25 over 0..639): the farthest from cx, 399.375, gives 0.81 px
    cols = np.linspace(0, 639, 25)
    seen = cols[(cols >= 218) & (cols <= 418)]
    assert e["mapping_seen_px"] == pytest.approx(0.01 * np.abs(seen - 318.0).max(), abs=1e-9)
    assert e["mapping_seen_px"] < 0.5 * e["mapping_px"]


def test_a_pure_radial_distortion_is_largest_at_the_image_corner():
    k1 = 0.05
    est = replace(PINHOLE, dist=np.array([k1, 0, 0, 0, 0]))
    # against a pinhole: each point moves by f·k1·r²·(x, y) in pixels, largest at the farthest corner
    corners = [(0, 0), (639, 0), (0, 479), (639, 479)]
    want = 0.0
    for u, v in corners:
        x, y = (u - 318.0) / 580.0, (v - 242.0) / 585.0
        want = max(want, k1 * (x * x + y * y) * np.hypot(580.0 * x, 585.0 * y))
    assert distortion_effect_px(est, PINHOLE) == pytest.approx(want, rel=1e-9)
    assert mapping_error_px(est, PINHOLE) == pytest.approx(want, rel=1e-9)


def test_transform_errors_are_in_millimetres_and_degrees():
    T_true = make_T(R_from_euler_xyz_deg(10, 0, 0), [1.0, 2.0, 3.0])
    T_est = make_T(R_from_euler_xyz_deg(10, 0, 1.5), [1.003, 2.004, 3.0])
    e = transform_errors(T_est, T_true)
    assert e["translation_mm"] == pytest.approx(5.0, abs=1e-9)
    assert e["rotation_deg"] == pytest.approx(1.5, abs=1e-6)
