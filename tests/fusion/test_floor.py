"""The floor under a vehicle from a synthetic cloud of known geometry: floor patches 1 m below a
level sensor (2.5–4 m away, 5 mm noise), a vehicle's side and roof above them; the floor found
with its normal, offset and points, a tilt the patches show followed, and clouds without a floor
refused, saying what was missing."""
import numpy as np
import pytest

from calib.transforms import R_from_euler_xyz_deg, make_T
from fusion.cloud import FusedCloud
from fusion.errors import MeasurementError
from fusion.floor import Plane, floor_plane, up_hint
from tests import seeds

UP = np.array([0.0, -1.0, 0.0])          # the sensor's image y points down


def _cloud(points, T=np.eye(4)):
    n = len(points)
    return FusedCloud(points, np.zeros((n, 3), np.uint8), np.zeros(n, bool), np.zeros(n, np.uint8), ("K1",),
                      points[:, 2].copy(), np.zeros((n, 2)), {"K1": T}, "K1")


def _scene(tilt_deg=0.0, seed=0):
    """(points, is_floor): floor patches on the plane y = 1 m turned ``tilt_deg`` about the
    sensor's x axis through (0, 1, 3), a vehicle's vertical side (z = 2 m) and its roof 1.4 m
    above the floor (z 2.0–2.4 m: not over the floor patches, which it would hide)."""
    rng = seeds.rng(seed)
    floor = []
    for cx in (-1.8, -0.9, 0.0, 0.9, 1.8):                   # five 40 × 40 cm patches …
        for cz in (2.7, 3.7):                                 # … at two distances
            floor.append(np.column_stack([rng.uniform(cx - 0.2, cx + 0.2, 400), np.zeros(400),
                                          rng.uniform(cz - 0.2, cz + 0.2, 400)]))
    floor = np.concatenate(floor)
    floor[:, 1] += rng.normal(0, 0.005, len(floor))
    R = R_from_euler_xyz_deg(tilt_deg, 0, 0)
    floor = (floor - [0, 0, 3.0]) @ R.T + [0, 1.0, 3.0]
    side = np.column_stack([rng.uniform(-2, 2, 3000), rng.uniform(-0.3, 0.7, 3000), np.full(3000, 2.0)])
    roof = np.column_stack([rng.uniform(-2, 2, 2000), np.full(2000, -0.4), rng.uniform(2.0, 2.4, 2000)])
    pts = np.concatenate([floor, side, roof])
    return pts, np.arange(len(pts)) < len(floor)


def test_the_floor_below_a_level_sensor_with_its_points():
    pts, is_floor = _scene()
    plane, mask = floor_plane(_cloud(pts))
    assert np.degrees(np.arccos(plane.normal @ UP)) < 0.1
    assert plane.d == pytest.approx(1.0, abs=0.003)          # n·p + d = 0 at y = 1 m: d = 1 m
    # the floor's points, none of the vehicle's; a cell of the patches' ragged edges with fewer
    # than 3 points is no surface (400 points on 64 cells: ≈ 6 a cell)
    assert not mask[~is_floor].any() and mask[is_floor].mean() > 0.9 and plane.inliers == mask.sum()
    assert plane.rms_m == pytest.approx(0.005, rel=0.15)     # the floor's own noise
    assert plane.distance([[0.0, 1.0, 3.0], [0.0, 0.0, 3.0]]) == pytest.approx([0.0, 1.0], abs=0.003)


def test_a_tilt_the_patches_span_is_followed_and_up_comes_from_the_mounting():
    pts, _ = _scene(tilt_deg=3.0)
    plane, _ = floor_plane(_cloud(pts))
    want = R_from_euler_xyz_deg(3.0, 0, 0) @ UP
    assert np.degrees(np.arccos(plane.normal @ want)) < 0.3    # the 1° prior costs a little of 3°
    # a sensor rolled 90° about its optical axis: its image's −y is the reference's x
    rolled = make_T(R_from_euler_xyz_deg(0, 0, 90), [0.0, 0.0, 0.0])
    assert up_hint(_cloud(pts, rolled)) == pytest.approx([1.0, 0.0, 0.0], abs=1e-12)


def test_no_floor_in_view_is_refused_saying_what_was_missing():
    pts, is_floor = _scene()
    with pytest.raises(MeasurementError, match=r"^floor: expected patches of flat floor \(5 cm cells whose points "
                                               r"span < 8 cm in height\), found 0 such cells$"):
        floor_plane(_cloud(pts[~is_floor][pts[~is_floor][:, 1] > -0.35]))     # the side only: walls
    # six flat cells of 4 points: a floor, but fewer than the 30 points one needs
    rng = seeds.rng(3)
    cells = np.array([[x, 1.0, z] for x in (-1.025, 0.025, 1.025) for z in (2.825, 3.625)])   # cell centres
    few = np.repeat(cells, 4, axis=0) + rng.uniform(-0.01, 0.01, (24, 3)) * [1, 0.5, 1]
    with pytest.raises(MeasurementError, match=r"^floor: expected a lower face within 15° of up with at least 30 "
                                               r"points on it, found none \(24 points in 6 flat cells\)$"):
        floor_plane(_cloud(few))
    sparse = pts[is_floor][::400][:10]                       # one point in each patch: no flat cell
    with pytest.raises(MeasurementError, match=r"found 0 such cells$"):
        floor_plane(_cloud(sparse))
    line = np.column_stack([np.linspace(-2, 2, 400), np.full(400, 1.0), np.full(400, 3.0)])
    with pytest.raises(MeasurementError, match=r"^floor: the \d+ lowest flat points are degenerate"):
        floor_plane(_cloud(line))


def test_a_plane_is_its_signed_distance():
    p = Plane(np.array([0.0, 0.0, 1.0]), -2.0)
    assert p.distance([[5.0, 5.0, 2.5], [0.0, 0.0, 1.0]]).tolist() == [0.5, -1.0]
