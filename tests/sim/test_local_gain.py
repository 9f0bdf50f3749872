"""The matcher's local gain (``MatcherSettings.local_gain_radius_px``, issue 16 item 3): a printed
board's toner squares keep their depth when the light they return suffices.

The scene isolates the matching from the sensor's sensitivity: a 9 × 7-square, 40 mm board
square-on at 1.75 m before the default sensor, where a board printed all in toner gets depth
almost everywhere (0.989 of it), with the projector's glow under the dots (the default 0.2, which
the paper's method needs to see the board in the projector-on IR image, and which makes a
printed edge hardest for the correlation); what is left to lose is what a window straddling a
printed edge (paper and toner, 8 : 1 in the near-IR) does to the correlation.
"""
import dataclasses

import numpy as np
import pytest

from calib.transforms import make_T
from kinectnet.scenarios import board_scene_objects
from scenes.scene import Scene
from scenes.targets import Checkerboard
from sim.renderer import KinectRenderer, RenderSettings
from tests import seeds

BOARD = Checkerboard(squares=(9, 7), square_size_m=0.04)
DISTANCE_M = 1.75
# Share of the inner toner squares' pixels (edges included) with depth within 0.5 px of the truth.
# Measured over seeds 1, 2, 3: 0.986–0.993 with the gain (radius 2); 0.665–0.678 without it (the
# guard, broken on purpose: local_gain_radius_px=0 fails this bound). The bound sits 4× the seeds'
# spread below the lowest (another CPU's float results move the matching a little).
MIN_TONER_SHARE = 0.95


def _toner_share(local_gain_radius_px: int, seed: int, k1) -> float:
    from scenes.rigs import get_rig
    paper_rig = get_rig("paper")
    base = RenderSettings()
    settings = dataclasses.replace(base, matcher=dataclasses.replace(base.matcher,
                                                                     local_gain_radius_px=local_gain_radius_px))
    r = KinectRenderer(k1, settings, "K1")
    Tw = paper_rig.T_world_sensor("K1")
    T_ir_board = make_T(np.eye(3), [-BOARD.center_m[0], -BOARD.center_m[1], DISTANCE_M])
    f = r.render(Scene(board_scene_objects(Tw, Tw @ T_ir_board, BOARD), ()), Tw, ("depth",), seed=seed)
    d = r.matcher.depth
    disp = d.disparity_from_raw(k1.undo_depth_offset(f.raw_depth).astype(np.float64))
    d_true = d.disparity_from_z(f.z_true.astype(np.float64))
    # board coordinates of each IR pixel's ray on the board plane (square-on: z = DISTANCE_M)
    ray = k1.ir.normalized_from_pixels(k1.ir.pixel_grid().reshape(-1, 2))
    q = BOARD.square_size_m
    ix = np.floor((ray[:, 0] * DISTANCE_M + BOARD.center_m[0] + q) / q).reshape(d_true.shape)
    iy = np.floor((ray[:, 1] * DISTANCE_M + BOARD.center_m[1] + q) / q).reshape(d_true.shape)
    toner = (ix >= 1) & (ix <= 7) & (iy >= 1) & (iy <= 5) & ((ix + iy) % 2 == 0)
    good = np.abs(disp - d_true) <= 0.5
    return float(np.mean(good[toner]))


@pytest.mark.parametrize("seed", [1])
def test_toner_squares_keep_their_depth_with_the_local_gain(seed, k1):
    share = _toner_share(2, seeds.seed(seed), k1)
    assert share >= MIN_TONER_SHARE, (f"{share:.3f} of the toner squares' pixels have depth within 0.5 px "
                                      f"of the truth, expected ≥ {MIN_TONER_SHARE}")
