"""kinectnet.fidelity: the board-depth figures on synthetic depth maps with known answers.

The geometry is set up so that answers are exact in pixels: an ideal 640 × 480 camera (f = 500
px, principal point at the image centre) and a board square to the optical axis at 1 m, so
board-frame metres map to pixels by 500 px/m and the sheet's edges fall on pixel boundaries.
"""
import math
import os
from pathlib import Path

import numpy as np
import pytest

from calib.camera import CameraModel
from calib.errors import ImageInputError, ModelError
from calib.transforms import R_from_axis_angle, make_T
from kinectnet.fidelity import (BoardDepthView, ViewFigures, band_table, format_table, pattern_rect,
                                view_figures)

CAM = CameraModel(640, 480, 500.0, 500.0, 319.5, 239.5)
F = 500.0
SQUARES, SQUARE = (9, 7), 0.04                 # pattern 0.36 × 0.28 m, centre (0.14, 0.10)
PATTERN = pattern_rect(SQUARES, SQUARE)
CENTRE = np.array([0.14, 0.10])
SHEET_M = (0.48, 0.40)                          # 240 × 200 px at 1 m
SHEET = (0.14 - 0.24, 0.14 + 0.24, 0.10 - 0.20, 0.10 + 0.20)
T_FRONT = make_T(np.eye(3), [-0.14, -0.10, 1.0])   # pattern centre on the optical axis at 1 m
U, V = np.meshgrid(np.arange(640), np.arange(480))
# the sheet covers pixel centres u = 200..439, v = 140..339 (its edges at 199.5, 439.5, 139.5, 339.5)
SHEET_PX = (200, 439, 140, 339)


def front_view(z, sheet=True, name="synthetic"):
    return BoardDepthView(name, z, CAM, T_FRONT, PATTERN, SHEET if sheet else None)


def silhouette(grow=0, shift=0):
    """z: board at 1 m on the sheet's pixels (grown by ``grow`` px on every side, shifted by
    ``shift`` px along +u), a wall at 2 m elsewhere."""
    u0, u1, v0, v1 = SHEET_PX
    on = (U >= u0 - grow + shift) & (U <= u1 + grow + shift) & (V >= v0 - grow) & (V <= v1 + grow)
    return np.where(on, 1.0, 2.0)


def interior_mask(scale=0.7):
    """Pixels of the interior, from its definition: the pattern shrunk about its centre."""
    hx, hy = 0.36 / 2 * scale * F, 0.28 / 2 * scale * F
    return (np.abs(U - 319.5) <= hx) & (np.abs(V - 239.5) <= hy)


def test_share_of_interior_with_depth_known_hole():
    z = np.ones((480, 640))
    inside = interior_mask()
    assert inside.sum() == 126 * 98                    # 0.252 × 0.196 m at 500 px/m
    z[200:220, 300:330] = np.nan                         # a 20 × 30 px hole, inside the interior
    z[0:50, 0:50] = np.nan                               # outside: must not count
    f = view_figures(front_view(z))
    assert f.interior_px == 126 * 98
    assert f.interior_share == pytest.approx(1 - 600 / (126 * 98), abs=1e-12)
    assert f.distance_m == pytest.approx(1.0)


def test_plane_error_and_sigma_known_noise_on_a_tilted_board():
    # board turned 35° about its y axis, pattern centre on the axis at 1.6 m
    R = R_from_axis_angle([0, 1, 0], np.radians(35))
    T = make_T(R, np.array([0, 0, 1.6]) - R @ np.array([0.14, 0.10, 0.0]))
    n, d = R[:, 2], R[:, 2] @ T[:3, 3]
    rays = np.stack([(U - 319.5) / F, (V - 239.5) / F, np.ones_like(U, float)], -1)
    z_board = d / (rays @ n)
    rng = np.random.default_rng(4)
    sigma = 0.004
    z = z_board + 0.010 + rng.normal(0, sigma, z_board.shape)   # 10 mm behind the board, 4 mm noise
    f = view_figures(BoardDepthView("tilted", z, CAM, T, PATTERN))
    assert f.distance_m == pytest.approx(1.6)
    assert f.signed_plane_error_mm == pytest.approx(10.0, abs=0.3)
    assert f.median_plane_error_mm == pytest.approx(10.0, abs=0.3)
    # the fitted plane absorbs the 10 mm offset and the tilt: only the noise is left
    # (n ≈ 8000 pixels: the σ estimate's own spread is under 1 %)
    assert f.plane_sigma_mm == pytest.approx(4.0, rel=0.03)
    assert f.plane_sigma_ratio == pytest.approx(0.004 / (1.425e-3 * 1.6 ** 2), rel=0.03)
    assert math.isnan(f.edge_offset_px)                  # no sheet outline given


def test_plane_sigma_ignores_a_few_stray_pixels():
    rng = np.random.default_rng(5)
    z = 1.0 + rng.normal(0, 0.002, (480, 640))
    z[210:212, 300:310] += 0.3                            # 20 flying pixels
    f = view_figures(front_view(z))
    assert f.plane_sigma_mm == pytest.approx(2.0, rel=0.03)


def _plane_depth(T):
    """z (480, 640) of the board plane of pose T seen through CAM."""
    n, d = T[:3, 2], T[:3, 2] @ T[:3, 3]
    rays = np.stack([(U - 319.5) / F, (V - 239.5) / F, np.ones_like(U, float)], -1)
    return d / (rays @ n)


def _tilted_pose(deg, at_m=1.6):
    R = R_from_axis_angle([0, 1, 0], np.radians(deg))
    return make_T(R, np.array([0, 0, at_m]) - R @ np.array([0.14, 0.10, 0.0]))


def test_paper_frame_from_exact_depth_is_the_pose():
    T = _tilted_pose(35)
    f = view_figures(BoardDepthView("exact", _plane_depth(T), CAM, T, PATTERN, pattern_size=(8, 6)))
    # each corner's z is the median of the window around its *rounded* pixel: on a 35° plane at
    # 1.6 m the plane rises 2.2 mm per pixel, so up to 1.1 mm per corner (measured: 0.05°, 0.32 mm)
    assert f.paper_normal_error_deg < 0.15
    assert f.paper_centre_error_mm < 1.0


@pytest.mark.parametrize("extra_deg", [2.0, 5.0])
def test_paper_frame_error_is_the_depth_planes_own_tilt(extra_deg):
    # depth of a plane turned ``extra_deg`` further about the board's centre line (the board's
    # y axis through its centre): the paper's normal from it is off by exactly that angle, its
    # centre by nothing (the turn's axis passes through it)
    T, T_depth = _tilted_pose(30), _tilted_pose(30 + extra_deg)
    f = view_figures(BoardDepthView("turned", _plane_depth(T_depth), CAM, T, PATTERN, pattern_size=(8, 6)))
    assert f.paper_normal_error_deg == pytest.approx(extra_deg, abs=0.05)
    assert f.paper_centre_error_mm < 1.0


def test_paper_frame_needs_a_pattern_and_its_corners_in_view():
    T = _tilted_pose(20)
    z = _plane_depth(T)
    assert math.isnan(view_figures(BoardDepthView("plain", z, CAM, T, PATTERN)).paper_normal_error_deg)
    z_holed = z.copy()
    z_holed[:, 300:] = np.nan                          # half the corners without any depth near them
    f = view_figures(BoardDepthView("holed", z_holed, CAM, T, PATTERN, pattern_size=(8, 6)))
    assert math.isnan(f.paper_normal_error_deg) and math.isnan(f.paper_centre_error_mm)
    with pytest.raises(ModelError, match="7×6 inner corners"):
        BoardDepthView("wrong", z, CAM, T, PATTERN, pattern_size=(7, 6))


@pytest.mark.parametrize("k", [0, 1, 3, 5])
def test_edge_offset_of_a_silhouette_grown_by_k_px(k):
    f = view_figures(front_view(silhouette(grow=k)))
    assert f.edge_offset_px == pytest.approx(k, abs=0.05)
    assert np.allclose(f.edge_offsets_px, k, atol=0.05)


def test_edge_offset_of_a_silhouette_shrunk_by_2_px():
    f = view_figures(front_view(silhouette(grow=-2)))
    assert f.edge_offset_px == pytest.approx(-2, abs=0.05)


def test_edge_offset_of_a_silhouette_shifted_by_k_px():
    k = 3
    f = view_figures(front_view(silhouette(shift=k)))
    left, right, top, bottom = f.edge_offsets_px
    assert left == pytest.approx(-k, abs=0.05) and right == pytest.approx(k, abs=0.05)
    # top and bottom: the shift moves the silhouette along them, not across (the corner
    # squares, where it shows, belong to no side)
    assert top == pytest.approx(0, abs=1e-12) and bottom == pytest.approx(0, abs=1e-12)
    assert f.edge_offset_px == pytest.approx(0, abs=1e-12)


def test_edge_offset_with_no_depth_beside_the_board():
    # a projector shadow (no depth) outside the board is not fattening
    z = silhouette(grow=2)
    z[:, :150] = np.nan
    f = view_figures(front_view(z))
    assert f.edge_offsets_px[1] == pytest.approx(2, abs=0.05)
    assert f.edge_offsets_px[0] == pytest.approx(2, abs=0.05)


def test_bad_input():
    with pytest.raises(ImageInputError, match="does not match its camera"):
        front_view(np.ones((240, 320)))
    with pytest.raises(ModelError, match="interior_scale"):
        view_figures(front_view(np.ones((480, 640))), interior_scale=0)
    # a board with no depth at all: share 0, the other figures NaN, no crash
    f = view_figures(front_view(np.full((480, 640), np.nan)))
    assert f.interior_share == 0 and math.isnan(f.median_plane_error_mm) and math.isnan(f.plane_sigma_mm)


def _fig(d, share=1.0, err=1.0):
    return ViewFigures("v", d, 100, share, err, err, 1.0, 1.0)


def test_band_table_groups_views_by_distance():
    figs = [_fig(0.7, 0.9, 2.0), _fig(0.8, 0.7, 4.0), _fig(1.2), _fig(3.5), _fig(4.0)]
    t = band_table(figs)
    assert [b.views for b in t] == [2, 1, 0, 0, 1]
    assert t[0].interior_share == pytest.approx(0.8) and t[0].median_plane_error_mm == pytest.approx(3.0)
    assert math.isnan(t[2].interior_share)
    text = format_table({"real": t, "sim": t})
    assert "| board interior with depth | 0.5–1 | 0.800 (2) | 0.800 (2) |" in text
    assert "| board interior with depth | 1.5–2 | — | — |" in text


# --- the real subset, if present ----------------------------------------------------------------
REAL_DIR = os.environ.get("KINECTNET_REAL_KINECT_DIR")


@pytest.mark.skipif(not REAL_DIR or not (Path(REAL_DIR) / "small_set.yml").is_file(),
                    reason="real Kinect v1 subset not present: clone github.com/PyojinKim/Kinect_calibration_toolbox, "
                           "run `python bench/fetch_real_kinect.py CLONE` and set KINECTNET_REAL_KINECT_DIR")
def test_real_board_has_depth_over_its_interior():
    from hardware.herrera_set import read_herrera_set
    from kinectnet.fidelity import views_from_herrera_set
    s = read_herrera_set(REAL_DIR)
    views, skipped = views_from_herrera_set(s, view_ids=[s.views[0].view_id, s.views[-1].view_id])
    assert len(views) == 2, skipped
    for v in views:
        f = view_figures(v)
        # a real Kinect: the printed squares leave no trace in depth (issue 16)
        assert f.interior_share > 0.97
        # board plane from colour corners + published calibration: within a few cm
        assert f.median_plane_error_mm < 40
        assert 0.5 < f.plane_sigma_ratio < 3
        # the paper's board normal from this depth against the colour pose's (0.30° at 0.63 m,
        # 1.16° at 1.92 m measured; 3.5–7.7° at 2.4–3.1 m, docs/fidelity.md)
        assert f.paper_normal_error_deg < 3.0 and f.paper_centre_error_mm < 20


def test_capture_folder_path_undoes_the_depth_offset(tmp_path):
    """A capture folder as a render writes it: raw depth with the (5, 4) px offset, board truth.
    The figures come out right only if the raw is aligned to the IR camera before use."""
    from calib.transforms import invert_T
    from hardware.capture_folder import BoardTruth, CaptureWriter, FrameTruth, read_capture_folder
    from kinectnet.fidelity import views_from_capture_folder
    from scenes.paper_rig import paper_rig
    rig = paper_rig()
    name = rig.names[0]
    k = rig.kinect(name)
    T_world_ir = rig.T_world_sensor(name)
    T_ir_board = make_T(np.eye(3), [-0.14, -0.10, 1.5])
    # true z at the IR pixel centres: the sheet (A3, centred on the pattern) at 1.5 m, a wall at 3 m
    rays = k.ir.rays(k.ir.pixel_grid(), normalize=False)
    xb, yb = rays[..., 0] * 1.5 + 0.14, rays[..., 1] * 1.5 + 0.10
    on_sheet = (np.abs(xb - 0.14) <= 0.21) & (np.abs(yb - 0.10) <= 0.1485)
    z = np.where(on_sheet, 1.5, 3.0)
    raw = k.apply_depth_offset(k.depth.raw_from_z(z))
    n = 8 * 6
    truth = FrameTruth(T_world_ir, T_world_ir @ k.T_ir_rgb,
                       BoardTruth((9, 7), 0.04, T_world_ir @ T_ir_board, np.zeros((n, 2)), np.zeros((n, 2))))
    with CaptureWriter(tmp_path / "cap", rig) as w:
        w.add(name, depth_raw=raw, truth=truth)
        w.add(name, depth_raw=raw)                   # no truth: skipped, with a reason
    views, skipped = views_from_capture_folder(read_capture_folder(tmp_path / "cap"))
    assert len(views) == 1 and len(skipped) == 1 and "no board truth" in skipped[0].reason
    v = views[0]
    np.testing.assert_allclose(v.T_cam_board, invert_T(T_world_ir) @ truth.board.T_world_board, atol=1e-12)
    f = view_figures(v)
    assert f.distance_m == pytest.approx(1.5)
    assert f.interior_share == 1.0
    # only the raw code's rounding is left: at most half a quantisation step
    assert f.median_plane_error_mm <= 1000 * k.depth.quantization_step_m(1.5) / 2 + 1e-6
    # the silhouette is where the sheet is, on every side (5 px off on one side if the offset
    # were not undone); the raw rounding of the edge pixels' depth moves nothing here
    assert np.allclose(f.edge_offsets_px, 0, atol=0.6), f.edge_offsets_px
