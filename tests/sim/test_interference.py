"""Where another Kinect's projector lights what this one sees, and the depth it costs there."""
import numpy as np
import pytest

from calib.kinect import RAW_INVALID
from calib.transforms import make_T
from scenes.geometry import Box, SceneObject, wall
from scenes.materials import MATTE_WHITE
from scenes.scene import Scene
from sim.interference import DepthLoss, InterferenceReport, depth_loss, lit_by, overlap_region
from tests import seeds

WALL_Z_M = 2.0
OTHER_X_M = 0.6          # the other projector stands this far along +x, looking the same way
EDGE_MARGIN_PX = 12      # outside the region by more than a correlation window (9) + shiftable (1) + rounding
MIN_LOST = 0.05          # of the depth in the region (test_sim_depth: Maimone & Fuchs saw 16.6 % with six units)


def other_projector(renderer_k1, x=OTHER_X_M):
    from scenes.paper_rig import paper_kinect
    from sim.renderer import KinectRenderer
    return KinectRenderer(paper_kinect("K2"), renderer_k1.settings, name="K2").projector(make_T(np.eye(3), [x, 0.0,
                                                                                                            0.0]))


def test_lit_by_frustum_facing_and_shadow(renderer_k1):
    from sim.raycast import MitsubaScene
    pr = other_projector(renderer_k1, 1.0)
    box = SceneObject("box", Box((0.3, 0.3, 0.3)), MATTE_WHITE, make_T(np.eye(3), [1.0 + 0.075, 0.0, 1.5]))
    sc = Scene((wall([0, 0, 3.0], [0, 0, -1], 12, 12), box))
    ms = MitsubaScene(sc, "nir")
    c = pr.T_world_proj[:3, 3]
    half_x = np.radians(pr.pattern.fov_deg()[0] / 2)
    edge_x = c[0] + (3.0 - c[2]) * np.tan(half_x)            # the frustum's +x edge on the wall
    pts = np.array([[c[0] - 0.7, c[1], 3.0],                  # lit
                    [c[0] + 0.07, c[1], 3.0],                 # behind the box, seen from the projector
                    [edge_x - 0.05, c[1], 3.0],               # just inside the field
                    [edge_x + 0.05, c[1], 3.0],               # just outside
                    [c[0] - 0.7, c[1], 3.0],                  # lit point, but the viewer is behind the wall
                    [np.nan, np.nan, np.nan]])
    towards_viewer = np.tile([0.0, 0.0, -1.0], (len(pts), 1))
    towards_viewer[4] = [0.0, 0.0, 1.0]
    assert lit_by(ms, pts, towards_viewer, pr).tolist() == [True, False, True, False, False, False]


@pytest.fixture(scope="module")
def wall_pair(renderer_k1):
    sc = Scene((wall([0, 0, WALL_Z_M], [0, 0, -1], 10, 10),))
    pr = other_projector(renderer_k1)
    region = overlap_region(renderer_k1, sc, np.eye(4), [pr])
    alone = renderer_k1.render(sc, np.eye(4), streams=("depth",), seed=seeds.seed(4))
    both = renderer_k1.render(sc, np.eye(4), streams=("depth",), seed=seeds.seed(4), other_projectors=[pr])
    return sc, pr, region, alone, both


def test_overlap_region_is_the_other_projectors_field(wall_pair, k1, renderer_k1):
    sc, pr, region, alone, _ = wall_pair
    # each pixel's point on the wall (from the true z through the lens), seen from the other
    # projector: inside its field where both angles are below its half fields of view
    rays = k1.ir.rays(k1.ir.pixel_grid().reshape(-1, 2)).reshape(480, 640, 3)
    q = rays / rays[..., 2:] * alone.z_true[..., None] - pr.T_world_proj[:3, 3]
    assert np.allclose(pr.T_world_proj[:3, :3], np.eye(3), atol=1e-3)   # it looks along +z, as K1
    tx, ty = (np.tan(np.radians(a / 2)) for a in pr.pattern.fov_deg())
    margin = 2.0 / k1.ir.fx                                    # two pixels, as a tangent
    inside = (np.abs(q[..., 0] / q[..., 2]) < tx - margin) & (np.abs(q[..., 1] / q[..., 2]) < ty - margin)
    outside = (np.abs(q[..., 0] / q[..., 2]) > tx + margin) | (np.abs(q[..., 1] / q[..., 2]) > ty + margin)
    assert region[inside].all() and not region[outside].any()
    assert 0.3 < region.mean() < 0.95 and outside.sum() > 20000
    assert not overlap_region(renderer_k1, sc, np.eye(4), []).any()      # no other projector on


def test_depth_is_lost_in_the_region_only(wall_pair, k1):
    _, _, region, alone, both = wall_pair
    loss = depth_loss(k1, alone.raw_depth, both.raw_depth, region, "K1")
    assert loss.region_px == int(region.sum()) and loss.valid_alone_px > 0.9 * loss.region_px
    assert loss.lost_fraction >= MIN_LOST, f"only {loss.lost_fraction:.1%} of the overlap's depth lost"
    # same seed, same noise: away from the region the depth is the same, bit for bit
    import cv2
    near = cv2.dilate(region.astype(np.uint8), np.ones((2 * EDGE_MARGIN_PX + 1,) * 2, np.uint8)).astype(bool)
    a, b = (k1.undo_depth_offset(f.raw_depth) for f in (alone, both))
    assert (~near).sum() > 20000
    np.testing.assert_array_equal(a[~near], b[~near])
    outside = depth_loss(k1, alone.raw_depth, both.raw_depth, ~near, "K1")
    assert outside.lost_px == outside.moved_px == outside.gained_px == 0


def test_depth_loss_counts(k1):
    a = np.full((480, 640), 1000, np.uint16)
    region = np.zeros((480, 640), bool)
    region[100:200, 100:300] = True                          # 20 000 px, far from the offset's border
    a[150, 100:150] = RAW_INVALID                            # 50 px with no depth alone ...
    b = a.copy()
    b[150, 100:150] = 990                                    # ... that the others' light gives depth
    b[100:105, 100:200] = RAW_INVALID                        # 500 px lost
    b[110:113, 100:200] = 1020                               # 300 px moved by 20 codes (> one pixel of disparity)
    b[111, 100:200] = 1005                                   # ... of which 100 by 5 only: not moved
    b[300:302, 0:100] = RAW_INVALID                          # outside the region: not counted
    d = depth_loss(k1, k1.apply_depth_offset(a), k1.apply_depth_offset(b), region, "K1")
    assert (d.region_px, d.valid_alone_px, d.lost_px, d.moved_px, d.gained_px) == (20000, 19950, 500, 200, 50)
    assert d.lost_fraction == pytest.approx(500 / 19950)
    with pytest.raises(ValueError, match="K1"):
        depth_loss(k1, a, b, region[:, :600], "K1")


def test_report_pools_pixels_over_sensors():
    r = InterferenceReport((DepthLoss("A", 100, 80, 8, 1, 0), DepthLoss("B", 50, 20, 12, 0, 0),
                            DepthLoss("C", 0, 0, 0, 0, 0)))
    assert r.lost_fraction == pytest.approx(20 / 100)            # pooled, not the mean of 10 % and 60 %
    assert np.isnan(r.by_sensor["C"].lost_fraction)
    assert np.isnan(InterferenceReport((DepthLoss("C", 0, 0, 0, 0, 0),)).lost_fraction)
    t = r.table().splitlines()
    assert len(t) == 5 and t[-1].split()[:5] == ["all", "150", "100", "20", "20.00"] and "—" in t[3]
