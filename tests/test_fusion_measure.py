"""fusion.measure: height, length and wheelbase from a fused scan, against the vehicles' truth.

Rendered scans of the paper's car and van (Table 3 dimensions) fused with the true rig; the
measurement sees only the cloud. Tolerances (the issue's, for an exact calibration), where a
reader sees them; measured on these scans (docs/measuring.md has five noise seeds):
- height ≤ 0.3 %   (car −0.05 %, van +0.11 %; over five noise seeds −0.52 … +0.28 %: see the
  docs for why the height misses 0.3 % on 3 of 10 scans)
- length ≤ 0.5 %   (car −0.24 %, van −0.13 %)
- wheelbase ≤ 0.5 % (car +0.04 %, van +0.08 %)
- wheel centres (near side) within 10 mm of the true ones along the vehicle, 15 mm in height;
- floor normal within 0.5° of the true one, floor within 10 mm of it under the vehicle;
- long axis within 0.2° of the true one.
"""
import numpy as np
import pytest

from calib.transforms import invert_T, transform_points
from fusion.errors import FusionInputError, MeasurementError
from fusion.measure import measure_vehicle
from scenes.vehicles import vehicle_truth
from tests.fusion_scans import scan

HEIGHT_TOL_PCT = 0.3
LENGTH_TOL_PCT = 0.5
WHEELBASE_TOL_PCT = 0.5
WHEEL_ALONG_TOL_MM = 10.0
WHEEL_HEIGHT_TOL_MM = 15.0
FLOOR_TILT_TOL_DEG = 0.5
FLOOR_OFFSET_TOL_MM = 10.0
AXIS_TOL_DEG = 0.2


@pytest.fixture(scope="module", params=["car", "van"])
def measured(request):
    sc = scan(request.param)
    return sc, measure_vehicle(sc.cloud), vehicle_truth(sc.spec)


def pct(value, truth):
    return 100.0 * (value - truth) / truth


def test_height_length_wheelbase_match_the_truth(measured):
    sc, m, truth = measured
    errors = {"height": pct(m.height_mm, truth.height_mm), "length": pct(m.length_mm, truth.length_mm),
              "wheelbase": pct(m.wheelbase_mm, truth.wheelbase_mm)}
    report = ", ".join(f"{k} {v:+.2f} %" for k, v in errors.items())
    assert abs(errors["height"]) <= HEIGHT_TOL_PCT, report
    assert abs(errors["length"]) <= LENGTH_TOL_PCT, report
    assert abs(errors["wheelbase"]) <= WHEELBASE_TOL_PCT, report


def test_floor_and_axis_match_the_world(measured):
    sc, m, truth = measured
    T_ref_world = invert_T(sc.rig.T_world_ref)
    up_true = T_ref_world[:3, :3] @ [0.0, 0.0, 1.0]
    tilt = np.degrees(np.arccos(np.clip(m.floor.normal @ up_true, -1, 1)))
    assert tilt <= FLOOR_TILT_TOL_DEG
    # the floor's height under the vehicle's near side, where the height is measured from
    under = transform_points(T_ref_world, np.array([[x, -sc.spec.width / 2, 0.0] for x in (-1.0, 0.0, 1.0)]))
    assert np.abs(m.floor.distance(under)).max() * 1e3 <= FLOOR_OFFSET_TOL_MM
    axis_true = T_ref_world[:3, :3] @ [1.0, 0.0, 0.0]
    assert np.degrees(np.arccos(min(1.0, abs(m.axis_ref @ axis_true)))) <= AXIS_TOL_DEG
    # the measurement frame: (u, w, h) right-handed, h along the floor's normal
    R = m.T_ref_measure[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(m.uwh[:, 2], m.floor.distance(sc.cloud.points), atol=1e-9)


def test_wheel_centres_are_the_near_side_wheels(measured):
    sc, m, truth = measured
    centres_world = transform_points(sc.rig.T_world_ref, m.wheel_centres_ref)
    # the sensors face the vehicle's right side: its front right and rear right wheels
    near = truth.wheel_centres_world[[3, 1]]          # sorted by u = world x: rear, front
    along = np.abs(centres_world[:, 0] - near[:, 0]) * 1e3
    height = np.abs(centres_world[:, 2] - near[:, 2]) * 1e3
    assert along.max() <= WHEEL_ALONG_TOL_MM, along
    assert height.max() <= WHEEL_HEIGHT_TOL_MM, height
    for w in m.wheels:
        assert len(w.edge_uh) >= 50 and w.radius_m > sc.spec.wheel_radius


def test_masks_mark_what_was_measured(measured):
    sc, m, truth = measured
    world = transform_points(sc.rig.T_world_ref, sc.cloud.points)
    assert np.abs(world[m.floor_mask, 2]).max() < 0.05, "floor points are on the floor"
    assert world[m.vehicle_mask, 2].min() > 0.02, "vehicle points stand above it"
    assert m.top_mask.sum() >= 10 and np.all(m.uwh[m.top_mask, 2] >= m.height_mm / 1e3 - 0.011)
    lo, hi = m.end_masks
    assert lo.sum() > 1000 and hi.sum() > 1000
    assert np.median(world[hi, 0]) > np.median(world[lo, 0])


def test_a_cloud_without_floor_cannot_be_measured():
    sc = scan("car")
    world = transform_points(sc.rig.T_world_ref, sc.cloud.points)
    wall = (np.abs(world[:, 1] + sc.spec.width / 2) < 0.02) & (world[:, 2] > 0.2)   # the side alone
    with pytest.raises(MeasurementError, match="floor: expected patches of flat floor"):
        measure_vehicle(sc.cloud.select(wall))


def test_a_cloud_without_wheel_arches_cannot_be_measured():
    sc = scan("car")
    world = transform_points(sc.rig.T_world_ref, sc.cloud.points)
    no_arches = (world[:, 2] < 0.05) | (world[:, 2] > 0.75) | (np.abs(world[:, 0]) > 1.7)
    with pytest.raises(MeasurementError, match="wheelbase: expected two wheel arches"):
        measure_vehicle(sc.cloud.select(no_arches))


def test_measure_vehicle_wants_a_fused_cloud():
    with pytest.raises(FusionInputError, match="expects a FusedCloud"):
        measure_vehicle(np.zeros((100, 3)))
