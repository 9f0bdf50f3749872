"""sim.matching's albedo pass (``MatcherSettings.albedo_passes``, one by default, issue 16 item 3):
matching again with each pixel's reflectance divided out takes a printed board's extra
disparity error away, leaves an unprinted one as it was, and leaves windows across a depth edge
alone.

The scene: the paper board turned 35° at 2.5 m in front of K1 (36 mm squares ≈ 7 px: every
9 px window straddles printed edges). Over seeds 0–10 (speckle shape 300) the robust σ
(1.4826·MAD) of the disparity error over the pattern's interior falls to 0.58–0.82 of the
pass-free matcher's with the default one pass, and the share of its pixels with depth rises by
0.016–0.074 (at speckle shape 60, seeds 0–6: 0.66–0.78 and 0.032–0.079). Bounds: ratio < 0.95,
gain > 0.005 — between the worst seed and a broken pass, whose ratio is exactly 1.0 and gain 0
(the same image matched the same way); the unprinted sheet's σ within 10 % (seeds 0–10: 1.000,
its share unchanged; 0.994–1.002 at shape 60).
"""
import dataclasses

import cv2
import numpy as np
import pytest

from calib.transforms import R_from_rotvec, invert_T, make_T
from kinectnet.scenarios import board_scene_objects
from scenes.materials import PAPER
from scenes.rigs import get_rig
from scenes.scene import Scene
from scenes.targets import PAPER_BOARD
from sim.matching import MatcherSettings
from sim.renderer import KinectRenderer, RenderSettings
from tests import seeds

MAX_SIGMA_RATIO = 0.95  # 0.58–0.82 over seeds 0–10; a broken pass 1.0 exactly
MIN_SHARE_GAIN = 0.005  # gains 0.016–0.074 over seeds 0–10; a broken pass 0 exactly
WHITE_SIGMA_TOL = 0.10
EDGE_SAME_MIN = 0.85


def _errors(board, seed):
    """(robust σ px, share with depth) of the interior's disparity error, without the albedo pass
    and with the default's, on one rendered IR image."""
    rig = get_rig("paper")
    k, Tw = rig.kinect("K1"), rig.T_world_sensor("K1")
    R = R_from_rotvec([0, np.radians(35), 0])
    T = make_T(R, np.array([0, 0, 2.5]) - R @ board.center_m)
    scene = Scene(board_scene_objects(Tw, Tw @ T, board), ())
    rays = np.c_[k.ir.normalized_from_pixels(k.ir.pixel_grid().reshape(-1, 2)), np.ones(k.ir.width * k.ir.height)]
    n, o, Ti = T[:3, 2], T[:3, 3], invert_T(T)
    pb = (Ti[:3, :3] @ (rays * ((n @ o) / (rays @ n))[:, None]).T).T + Ti[:3, 3]
    fx, fy = pb[:, 0] / board.square_size_m, pb[:, 1] / board.square_size_m
    inside = (fx > 1) & (fx < board.squares[0] - 1) & (fy > 1) & (fy < board.squares[1] - 1)
    base = RenderSettings()
    out = []
    ir = z = None
    for passes in (0, MatcherSettings().albedo_passes):
        r = KinectRenderer(k, dataclasses.replace(base, matcher=dataclasses.replace(base.matcher,
                                                                                    albedo_passes=passes)),
                           "K1")
        if ir is None:
            ir, z = r.render_ir(scene, Tw, True, (), np.random.default_rng(seeds.seed(seed)))
        d = r.matcher.disparity(ir).ravel()
        e = (d - r.matcher.depth.disparity_from_z(z.astype(np.float64)).ravel())[inside & np.isfinite(z.ravel())]
        ok = np.isfinite(e)
        out.append((1.4826 * float(np.median(np.abs(e[ok] - np.median(e[ok])))), float(ok.mean())))
    return out


@pytest.mark.parametrize("seed", [0, 3])
def test_the_albedo_pass_takes_the_printed_boards_extra_error_away(seed):
    (s0, f0), (s2, f2) = _errors(PAPER_BOARD, seed)
    print(f"\nseed {seed}: robust σ {s0:.3f} → {s2:.3f} px (× {s2 / s0:.2f}), with depth {f0:.3f} → {f2:.3f}")
    assert s2 < MAX_SIGMA_RATIO * s0
    assert f2 > f0 + MIN_SHARE_GAIN


def test_an_unprinted_sheet_is_matched_as_before():
    (s0, f0), (s2, f2) = _errors(dataclasses.replace(PAPER_BOARD, ink=PAPER), 0)
    assert abs(s2 / s0 - 1) < WHITE_SIGMA_TOL and f2 >= f0 - 0.005, (s0, s2, f0, f2)


def _depth_edge_band(disparity: np.ndarray, reach: int = 9, step_px: float = 4.0) -> np.ndarray:
    """Pixels (H, W) bool whose reach × reach neighbourhood spans a step of more than ``step_px``
    in the true disparity (a depth edge, not a slope: the floor's grazing view spreads < 1 px).
    With 9: the edge lies in the reach (window and shiftable step, 11 × 11) of the pixel and of
    each neighbour whose window the shiftable step may give it, so none of them is matched again."""
    d = np.nan_to_num(disparity.astype(np.float32), nan=0.0)
    k = np.ones((reach, reach), np.uint8)
    return cv2.dilate(d, k) - cv2.erode(d, k) > step_px


@pytest.mark.parametrize("seed", [0, 3])
def test_the_pass_leaves_windows_across_a_depth_edge_alone(seed):
    """The board 1.5 m away before the board scene's wall (3.5 m): its outline is a printed and a depth edge at
    once. A window across it, both sides' reflectance divided out, would weigh the two surfaces
    alike and put points between them (flying pixels 30 mm above a van's roof); the pass leaves
    such windows as they were. In the band along the outline the depth is the pass-free
    matcher's on 0.950–0.960 of the pixels (seeds 0 and 3 at offsets 0–3; the rest beside the
    board's projector shadow, a patch without a match small enough to count as a hole), and on
    0.10–0.13 with windows across the edge matched again; on the board's print it changes.
    Bound 0.85."""
    rig = get_rig("paper")
    k, Tw = rig.kinect("K1"), rig.T_world_sensor("K1")
    board = PAPER_BOARD
    T = make_T(np.eye(3), np.array([0, 0, 1.5]) - board.center_m)
    scene = Scene(board_scene_objects(Tw, Tw @ T, board), ())
    base = RenderSettings()
    rend = [KinectRenderer(k, dataclasses.replace(base, matcher=dataclasses.replace(base.matcher, albedo_passes=n)),
                           "K1")
            for n in (0, 1)]
    ir, z = rend[0].render_ir(scene, Tw, True, (), np.random.default_rng(seeds.seed(seed)))
    d0, d1 = (r.matcher.disparity(ir) for r in rend)
    band = _depth_edge_band(rend[0].matcher.depth.disparity_from_z(z.astype(np.float64)))
    same = (d0 == d1) | (np.isnan(d0) & np.isnan(d1))
    print(f"\nseed {seed}: {band.sum()} band pixels, the same in {same[band].mean():.4f}; "
          f"changed elsewhere {(~same[~band]).sum()}")
    assert band.sum() > 1000
    assert same[band].mean() >= EDGE_SAME_MIN
    assert (~same[~band]).sum() > 1000
