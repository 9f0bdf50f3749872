"""sim.matching's albedo passes (``MatcherSettings.albedo_passes``, an option, issue 16 item 3):
matching again with each pixel's reflectance divided out takes a printed board's extra
disparity error away, and leaves an unprinted one as it was.

The scene: the paper board turned 35° at 2.5 m in front of K1 (36 mm squares ≈ 7 px: every
9 px window straddles printed edges). Over seeds 0–6 the robust σ (1.4826·MAD) of the disparity
error over the pattern's interior goes from 0.137–0.173 px to 0.093–0.123 px with two passes
(ratio 0.60–0.75), the share of its pixels with depth from 0.880–0.931 to 0.937–0.983 (+0.048
… +0.091). Bounds: ratio < 0.9, gain > 0.02 (broken, the ratio is 1.0); the unprinted sheet's σ
within 10 %.
"""
import dataclasses

import numpy as np
import pytest

from calib.transforms import R_from_rotvec, invert_T, make_T
from kinectnet.scenarios import board_scene_objects
from scenes.materials import PAPER
from scenes.rigs import get_rig
from scenes.scene import Scene
from scenes.targets import PAPER_BOARD
from sim.renderer import KinectRenderer, RenderSettings

MAX_SIGMA_RATIO = 0.9
MIN_SHARE_GAIN = 0.02
WHITE_SIGMA_TOL = 0.10


def _errors(board, seed):
    """(robust σ px, share with depth) of the interior's disparity error, without and with two
    albedo passes, on one rendered IR image."""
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
    for passes in (0, 2):
        r = KinectRenderer(k, dataclasses.replace(base, matcher=dataclasses.replace(base.matcher, albedo_passes=passes)),
                           "K1")
        if ir is None:
            ir, z = r.render_ir(scene, Tw, True, (), np.random.default_rng(seed))
        d = r.matcher.disparity(ir).ravel()
        e = (d - r.matcher.depth.disparity_from_z(z.astype(np.float64)).ravel())[inside & np.isfinite(z.ravel())]
        ok = np.isfinite(e)
        out.append((1.4826 * float(np.median(np.abs(e[ok] - np.median(e[ok])))), float(ok.mean())))
    return out


@pytest.mark.parametrize("seed", [0, 3])
def test_two_albedo_passes_take_the_printed_boards_extra_error_away(seed):
    (s0, f0), (s2, f2) = _errors(PAPER_BOARD, seed)
    print(f"\nseed {seed}: robust σ {s0:.3f} → {s2:.3f} px (× {s2 / s0:.2f}), with depth {f0:.3f} → {f2:.3f}")
    assert s2 < MAX_SIGMA_RATIO * s0
    assert f2 > f0 + MIN_SHARE_GAIN


def test_an_unprinted_sheet_is_matched_as_before():
    (s0, f0), (s2, f2) = _errors(dataclasses.replace(PAPER_BOARD, ink=PAPER), 0)
    assert abs(s2 / s0 - 1) < WHITE_SIGMA_TOL and f2 >= f0 - 0.005, (s0, s2, f0, f2)
