"""The built-in rig is the paper's: Tables 1 and 2 exactly, and the §4.1 / Fig. 5 layout."""
import numpy as np
import pytest

from calib.transforms import euler_xyz_deg_from_R
from scenes.paper_rig import (PAPER_PAIRS, SENSOR_NAMES, TABLE1_IR, TABLE1_IR_DIST, TABLE1_RGB,
                              TABLE1_RGB_DIST, TABLE2, WORKING_RANGE_M, paper_rig)
from planner.analysis import FACES, analyse_layout, vehicle_geometry


@pytest.fixture(scope="module")
def rig():
    return paper_rig()


def test_intrinsics_are_table1_exactly(rig):
    for name in SENSOR_NAMES:
        k = rig.kinect(name)
        for cam, table, dist in ((k.ir, TABLE1_IR, TABLE1_IR_DIST), (k.rgb, TABLE1_RGB, TABLE1_RGB_DIST)):
            assert (cam.fx, cam.fy, cam.cx, cam.cy) == table[name][:4], name
            assert tuple(cam.dist) == dist[name], name
            assert cam.size == (640, 480)
    # spot values typed from the paper, so a mistyped table cannot pass by agreeing with itself
    assert rig.kinect("K3").ir.fx == 599.0 and rig.kinect("K2").rgb.cy == 252.8
    assert tuple(rig.kinect("K4").ir.dist) == (-0.1394, 0.7395, 0.0019, 0.0018, -1.2704)
    assert tuple(rig.kinect("K1").rgb.dist) == (0.2918, -1.0374, -0.0012, -0.0056, 1.4310)


def test_rgb_ir_extrinsics_are_table2(rig):
    for name in SENSOR_NAMES:
        tx, ty, tz, rx, ry, rz = TABLE2[name]
        T_ir_rgb = rig.kinect(name).T_ir_rgb
        # the RGB camera's centre in the IR frame, in cm: +2.5 cm along x, as on the device
        np.testing.assert_allclose(T_ir_rgb[:3, 3] * 100, [tx, ty, tz], atol=1e-12)
        np.testing.assert_allclose(euler_xyz_deg_from_R(T_ir_rgb[:3, :3]), [rx, ry, rz], atol=1e-9)
    assert abs(rig.kinect("K0").T_ir_rgb[0, 3] - 0.0250) < 1e-12


def test_depth_model_uses_each_ir_focal(rig):
    for name in SENSOR_NAMES:
        k = rig.kinect(name)
        assert k.depth.focal_px == k.ir.fx
        assert k.depth.baseline_m == pytest.approx(0.075)
        assert k.depth.offset_px == (5.0, 4.0)


def test_reference_and_mounting(rig):
    assert rig.reference == "K1"
    np.testing.assert_array_equal(rig.sensor("K1").T_ref_sensor, np.eye(4))
    for name in SENSOR_NAMES:
        T = rig.T_world_sensor(name)
        assert T[2, 3] == pytest.approx(1.0, abs=1e-12), f"{name} is not 1.0 m above the floor"
        # parallel to the floor: the optical axis (z) is horizontal, image x horizontal too
        assert abs(T[2, 2]) < 1e-12 and abs(T[2, 0]) < 1e-12, name
    axis = {n: rig.T_world_sensor(n)[:3, 2] for n in SENSOR_NAMES}
    for n in ("K0", "K2"):
        assert np.degrees(np.arccos(np.clip(axis[n] @ axis["K1"], -1, 1))) < 1e-9
    for n in ("K3", "K4"):
        ang = np.degrees(np.arccos(np.clip(axis[n] @ axis["K1"], -1, 1)))
        assert ang == pytest.approx(65.0, abs=1e-9), f"{n} turned {ang:.2f}°, paper says ≈ 65°"
    # K3 and K4 turn towards the vehicle's ends: K3 at +x looks toward −x, K4 the other way
    assert axis["K3"][0] < 0 < axis["K4"][0]


@pytest.fixture(scope="module", params=["car", "van"])
def analysis(request, rig):
    """The planner's analysis of the paper's layout (what `kinectnet plan --rig paper` reports)
    around the simulator's car or van, samples 5 cm apart."""
    return analyse_layout(rig, vehicle_geometry(request.param, 0.05))


def test_layout_ranges_and_overlaps(analysis):
    """§4.1 and Fig. 5: the three side sensors see the side within 0.8–3 m and over its full
    height; neighbours overlap 0.5–1 m; the pairs that overlap are the pairs the paper
    calibrates. (K3 and K4 see the ends obliquely, from further away: half their readings lie
    beyond 3 m, where the analysis and §4.1's text part, docs/planning.md.)"""
    an = analysis
    vg = an.vehicle
    lo, hi = WORKING_RANGE_M
    side = vg.face == FACES.index("side −y")
    for name in SENSOR_NAMES:
        v = an.views[name]
        assert vg.area_m2[v.in_range].sum() > 0.5, f"{name} sees almost nothing of the {vg.name} within {hi} m"
        assert an.sensors[name].z_min_m >= lo, f"{name} sees the {vg.name} nearer than {lo} m"
    for name in ("K0", "K1", "K2"):
        v = an.views[name]
        assert an.sensors[name].in_range_share >= 0.95, (name, an.sensors[name].in_range_share)
        seen = v.in_range & side
        x = vg.points[seen, 0]
        below = side & (vg.points[:, 0] >= x.min()) & (vg.points[:, 0] <= x.max())   # the side it faces
        zs, z_side = vg.points[seen, 2], vg.points[below, 2]
        assert zs.min() < z_side.min() + 0.1 and zs.max() > z_side.max() - 0.05, \
            (f"{name} does not cover the side's full height: sees {zs.min():.2f}–{zs.max():.2f} m of "
             f"{z_side.min():.2f}–{z_side.max():.2f} m")
    for p in an.neighbour_pairs:
        assert 0.5 <= an.overlaps[p].size_m <= 1.0, f"overlap {p} is {an.overlaps[p].size_m:.2f} m, paper wants 0.5–1 m"
    assert {frozenset(p) for p in an.neighbour_pairs} == {frozenset(p) for p in PAPER_PAIRS}
    assert {frozenset(p) for p in an.calibration_pairs} == {frozenset(p) for p in PAPER_PAIRS}
    assert an.coverage_by_face["side −y"] > 0.8, "the side is not covered"
