"""Geometry is exact: frames, pixel centres and lens distortion of both cameras.

Board corners found by OpenCV in the rendered lamp-lit IR and RGB images must lie within
0.15 px RMS of the truth projected through the model; the same detections compared with a
model off by half a pixel (principal point), without its distortion, or with a frame flipped,
must miss that tolerance — so the test fails if any of them is wrong.
"""
import numpy as np
import pytest

from calib.corners import find_board_corners
from calib.transforms import R_from_axis_angle, make_T, transform_points
from scenes.board_poses import sample_board_poses
from scenes.geometry import Rectangle, SceneObject, wall
from scenes.materials import MATTE_WHITE
from scenes.scene import Lamp, Scene, lamps_beside
from scenes.targets import PAPER_BOARD
from sim.truth import board_corners_truth
from tests import seeds

CORNER_RMS_PX = 0.15        # issue 2's bound; 11 seeds (bench/seed_spread.py): IR 0.077–0.092 px, RGB 0.111–0.123 px
N_POSES = 24      # sampled; at least MIN_FOUND of them must be detected in each camera
MIN_FOUND = 20


def detect(image: np.ndarray):
    return find_board_corners(image, PAPER_BOARD.pattern_size)


def aligned(found: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """The 9×7 board is symmetric under 180°: OpenCV may number from either end."""
    if np.linalg.norm(found[0] - truth[0]) > np.linalg.norm(found[0] - truth[-1]):
        return found[::-1]
    return found


def rms(a, b):
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_projected_point_pins_the_frames(renderer_k1, k1, seed):
    """A 4 cm white square at a known point right of and below the axis lands where the model
    projects it: (x right, y down, z forward) and pixel centres at integers, both cameras."""
    p = np.array([0.31, 0.17, 1.4])
    # turned 30° in its plane so its edges cross pixels at every phase (no aliasing bias)
    R = R_from_axis_angle([0, 0, 1], np.radians(30))
    sq = SceneObject("dot", Rectangle(0.04, 0.04), MATTE_WHITE, make_T(R, p))
    scene = Scene((sq,), (Lamp((0.0, 0.0, 0.0), 1.0, (1.0, 1.0, 1.0)),), ambient_nir=0.0, ambient_rgb=(0, 0, 0))
    f = renderer_k1.render(scene, np.eye(4), streams=("ir_lamps", "rgb"), seed=seeds.seed(seed))
    # the square's image centre: its points projected through the model, averaged
    g = np.stack(np.meshgrid(np.linspace(-0.02, 0.02, 81), np.linspace(-0.02, 0.02, 81)), -1).reshape(-1, 2)
    pts = p + np.c_[g, np.zeros(len(g))] @ R.T
    for img, cam, p_cam in ((f.ir.astype(float), k1.ir, pts),
                            (f.rgb.astype(float).mean(axis=2), k1.rgb, transform_points(k1.T_rgb_ir, pts))):
        uv = cam.project(p_cam).mean(axis=0)
        assert uv[0] > cam.cx + 50 and uv[1] > cam.cy + 30, "x right, y down"
        u0, v0 = np.rint(uv).astype(int)
        win = img[v0 - 20: v0 + 21, u0 - 20: u0 + 21]
        w = np.clip(win - np.median(img), 0, None)
        ys, xs = np.mgrid[v0 - 20: v0 + 21, u0 - 20: u0 + 21]
        c = np.array([(w * xs).sum(), (w * ys).sum()]) / w.sum()
        assert np.abs(c - uv).max() < 0.1, f"square seen at {c}, model puts it at {uv}"


@pytest.fixture(scope="module")
def board_views(renderer_k1, k1):
    poses = sample_board_poses(N_POSES, PAPER_BOARD, k1.ir, seeds.rng(3), k1.T_ir_rgb, k1.rgb)
    views = []
    for i, T in enumerate(poses):
        scene = Scene((PAPER_BOARD.scene_object(T), wall([0, 0, 4.0], [0, 0, -1], 12, 12)), lamps_beside(np.eye(4)))
        f = renderer_k1.render(scene, np.eye(4), streams=("ir_lamps", "rgb"), seed=seeds.seed(i))
        views.append((T, detect(f.ir), detect(f.rgb)))
    return views


def test_board_corners_match_truth(board_views, k1):
    found = {"ir": [], "rgb": []}
    missed = []
    for i, (T, c_ir, c_rgb) in enumerate(board_views):
        tr = board_corners_truth(PAPER_BOARD, T, k1, np.eye(4))
        for key, c in (("ir", c_ir), ("rgb", c_rgb)):
            if c is None:
                missed.append((i, key))
                continue
            found[key].append((aligned(c, tr[f"corners_{key}_px"]), tr[f"corners_{key}_px"]))
    for key, pairs in found.items():
        assert len(pairs) >= MIN_FOUND, f"{key}: board found in {len(pairs)} of {N_POSES} views (missed: {missed})"
        err = rms(np.concatenate([a for a, _ in pairs]), np.concatenate([b for _, b in pairs]))
        assert err <= CORNER_RMS_PX, f"{key}: corners {err:.3f} px RMS from truth (tolerance {CORNER_RMS_PX})"


def test_half_pixel_errors_would_fail(board_views, k1):
    """The same detections against a slightly wrong model exceed the tolerance."""
    from dataclasses import replace
    wrong = {
        "principal point +0.5 px": k1.with_(ir=replace(k1.ir, cx=k1.ir.cx + 0.5), rgb=replace(k1.rgb,
                                                                                              cx=k1.rgb.cx + 0.5)),
        "pixel centres at +0.5": k1.with_(ir=replace(k1.ir, cx=k1.ir.cx + 0.5, cy=k1.ir.cy + 0.5),
                                          rgb=replace(k1.rgb, cx=k1.rgb.cx + 0.5, cy=k1.rgb.cy + 0.5)),
        "no distortion": k1.with_(ir=k1.ir.without_distortion(), rgb=k1.rgb.without_distortion()),
    }
    for what, model in wrong.items():
        for key, idx in (("ir", 1), ("rgb", 2)):
            a, b = [], []
            for v in board_views:
                if v[idx] is None:
                    continue
                tr = board_corners_truth(PAPER_BOARD, v[0], model, np.eye(4))[f"corners_{key}_px"]
                a.append(aligned(v[idx], tr))
                b.append(tr)
            err = rms(np.concatenate(a), np.concatenate(b))
            assert err > 2 * CORNER_RMS_PX, f"{what}, {key}: {err:.3f} px would pass"
    # a flipped frame (Mitsuba's x-left, y-up camera taken as OpenCV's) mirrors the image
    T, c_ir, _ = board_views[0]
    flip = np.diag([-1.0, -1.0, 1.0, 1.0])
    tr = board_corners_truth(PAPER_BOARD, flip @ T, k1, np.eye(4))["corners_ir_px"]
    assert rms(aligned(c_ir, tr), tr) > 10
