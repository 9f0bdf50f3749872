"""Layout analysis (planner.analysis) on the paper's rig and on layouts built to break: coverage, ranges,
overlaps against their geometric values, board positions against kinectnet.pair_views, the
interference graph, and the errors a bad layout gets."""
from __future__ import annotations

import numpy as np
import pytest

from calib.transforms import make_T
from planner.overlap import board_positions, sees_whole
from scenes.layout_file import SensorMount, nominal_kinect, rig_from_mounts
from scenes.paper_rig import LAYOUT, MOUNT_HEIGHT_M, PAPER_PAIRS, SIDE_STANDOFF_Y_M, paper_rig
from scenes.targets import PAPER_BOARD
from scenes.vehicles import ARCH_GAP_M, CAR
from planner.analysis import FACES, OVERLAP_WANTED_M, WORKING_RANGE_M, analyse_layout, vehicle_geometry
from planner.errors import LayoutError
from sim.time_slots import check_slots

SPACING_M = 0.03            # the analysis's default (planner.analysis.SAMPLE_SPACING_M)


@pytest.fixture(scope="module")
def car():
    return vehicle_geometry("car", SPACING_M)


@pytest.fixture(scope="module")
def paper(car):
    return analyse_layout(paper_rig(), car)


def _pairs(pairs):
    return {frozenset(p) for p in pairs}


def test_surface_samples_stand_for_the_surface_that_returns_depth(car):
    # the body, tyres and tinted glass: the samples' areas add up to the meshes' areas
    from scenes.triangles import object_triangles
    from planner.analysis import _depth_surface
    total = 0.0
    for o in car.objects:
        if _depth_surface(o):
            V, F = object_triangles(o)
            total += 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1).sum()
    assert car.total_area_m2 == pytest.approx(total, rel=0.02)
    assert len(car) == pytest.approx(total / SPACING_M ** 2, rel=0.05)
    assert (car.height_m, car.length_m, car.wheelbase_m) == (CAR.height, CAR.length, CAR.wheelbase)
    # no sample on clear glass or the cabin behind it
    names = {o.name for o in car.objects if not _depth_surface(o)}
    assert any("windshield" in n for n in names) and any("cabin" in n for n in names)


def test_the_papers_layout_covers_one_side_and_part_of_each_end(paper):
    f = paper.coverage_by_face
    assert f["side −y"] >= 0.95                       # the side the five face
    # most of front and back (68.6 % and 61.4 % at the default sampling; the bumpers' lower
    # corners and the far side's edge unseen), once the wheels are not counted in them
    assert 0.5 <= f["end +x"] <= 0.8 and 0.5 <= f["end −x"] <= 0.8
    assert f["side +y"] <= 0.01                       # the far side: nothing
    assert f["top"] <= 0.10                           # level sensors at 1 m, under a 1.46 m roof
    assert f["underside"] <= 0.01                     # facing the floor
    vg = paper.vehicle
    A, reach = vg.area_m2, vg.reachable
    assert paper.coverage == pytest.approx(A[(paper.count > 0) & reach].sum() / A[reach].sum())
    assert not paper.problems, paper.problems


def test_wheels_and_the_underside_are_faces_of_their_own(car):
    i = {f: FACES.index(f) for f in FACES}
    up = car.normals[:, 2]
    d = car.points[:, None, :] - car.wheel_centres_m[None]           # (N, 4, 3) from each wheel centre
    r_xz = np.hypot(d[..., 0], d[..., 2])
    on_tyre = np.any((r_xz <= CAR.wheel_radius + 1e-6) & (np.abs(d[..., 1]) <= CAR.tyre_width / 2 + 1e-6), axis=1)
    assert on_tyre.sum() > 1000 and np.all(car.face[on_tyre] == i["wheels"])     # treads and sidewalls
    # the arch's interior (its liner, ARCH_GAP_M beyond the tyre) is the wheels', not an end's or the top's
    near_arch = np.any(r_xz <= CAR.wheel_radius + ARCH_GAP_M + 0.02, axis=1) & (np.abs(car.normals[:, 1]) < 0.5)
    assert near_arch.sum() > on_tyre.sum() and np.all(car.face[near_arch] == i["wheels"])
    ends_top = np.isin(car.face, [i["end +x"], i["end −x"], i["top"]])
    assert not np.any(ends_top & np.any(r_xz <= CAR.wheel_radius + ARCH_GAP_M, axis=1))
    # the underside faces the floor; the rest of what faces the floor is over the wheels
    under = car.face == i["underside"]
    assert np.all(up[under] <= -np.cos(np.radians(45))) and np.all(car.face[up <= -0.71] != i["top"])
    assert not car.reachable[under].any() and car.reachable[~under].all()
    assert car.reachable_area_m2 == pytest.approx(car.total_area_m2 - car.area_m2[under].sum())
    assert sum(car.face_area_m2().values()) == pytest.approx(car.total_area_m2)
    assert 4.0 <= car.area_m2[under].sum() <= 6.0                   # 4.3 m × 1.75 m less the arches


def test_the_papers_ranges_match_the_geometry_and_section_4_1(paper):
    side_distance = -SIDE_STANDOFF_Y_M - CAR.width / 2          # from K0–K2 to the car's flat side
    for n in ("K0", "K1", "K2"):
        r = paper.sensors[n]
        assert r.z_median_m == pytest.approx(side_distance, abs=0.02)
        assert r.z_min_m >= WORKING_RANGE_M[0] and r.in_range_share >= 0.95
    for n in ("K3", "K4"):                                        # the ends, from further away
        r = paper.sensors[n]
        assert WORKING_RANGE_M[0] <= r.z_min_m <= r.z_median_m <= WORKING_RANGE_M[1] + 0.1
        assert r.in_range_share >= 0.4
    # σ(z) of the side sensors is the model's at that distance
    from calib.kinect import DepthModel
    assert paper.sensors["K1"].sigma_z_median_mm == pytest.approx(DepthModel.sigma_z_m(side_distance) * 1e3, rel=0.02)


def test_the_papers_neighbours_overlap_by_half_a_metre_to_a_metre_and_are_the_calibrated_pairs(paper):
    assert _pairs(paper.neighbour_pairs) == _pairs(PAPER_PAIRS)
    assert _pairs(paper.calibration_pairs) == _pairs(PAPER_PAIRS)
    for p in paper.neighbour_pairs:
        assert OVERLAP_WANTED_M[0] <= paper.overlaps[p].size_m <= OVERLAP_WANTED_M[1], p
        assert paper.boards[p].calibratable
    assert not paper.unlinked


def test_an_overlap_size_is_the_two_fields_of_view_on_the_side(tmp_path):
    # a block whose side is flat and whose top no level sensor at 1 m sees, and two
    # distortion-free Kinects at K0 and K1's mounts: on the side, D away, their views meet over
    # x_K0 + D·(W − 0.5 − cx)/f − (x_K1 − D·(cx + 0.5)/f)
    import trimesh
    box = trimesh.creation.box(extents=(4.0, 1.8, 1.5))
    box.apply_translation((0.0, 0.0, 0.75))
    box.export(tmp_path / "block.obj")
    vg = vehicle_geometry(tmp_path / "block.obj", 0.02)
    k = nominal_kinect()
    mounts = [SensorMount(n, (LAYOUT[n][0][0], LAYOUT[n][0][1], MOUNT_HEIGHT_M), 0.0) for n in ("K0", "K1")]
    an = analyse_layout(rig_from_mounts(mounts), vg)
    D = -SIDE_STANDOFF_Y_M - 0.9
    # (to the pixels' outer edges: u from −0.5 to 639.5)
    expected = (LAYOUT["K0"][0][0] + D * (639.5 - k.ir.cx) / k.ir.fx
                - (LAYOUT["K1"][0][0] - D * (k.ir.cx + 0.5) / k.ir.fx))
    assert an.overlaps[("K0", "K1")].size_m == pytest.approx(expected, abs=0.01)
    # and over the side's height that both see: from 1 m − D·(cy + 0.5)/f up to the top's 1.5 m
    seen_height = 1.5 - (MOUNT_HEIGHT_M - D * (k.ir.cy + 0.5) / k.ir.fy)
    assert an.overlaps[("K0", "K1")].area_m2 == pytest.approx(expected * seen_height, rel=0.05)


def test_every_board_position_is_seen_whole_by_both_sensors_as_the_network_capture_checks_it():
    rig = paper_rig()
    bp = board_positions(rig, "K1", "K2")
    assert bp.calibratable and len(bp.centres) >= 20
    rng = np.random.default_rng(0)
    for c in bp.centres[rng.choice(len(bp.centres), 10, replace=False)]:
        u = [rig.T_world_sensor(s)[:3, 3] - c for s in ("K1", "K2")]
        n = sum(v / np.linalg.norm(v) for v in u)
        z = -n / np.linalg.norm(n)
        x = np.cross([0.0, 0.0, -1.0], z)
        x /= np.linalg.norm(x)
        R = np.stack([x, np.cross(z, x), z], 1)
        T = make_T(R, c - R @ PAPER_BOARD.center_m)
        for s in ("K1", "K2"):
            assert sees_whole(rig, s, PAPER_BOARD, T)


def test_sensors_that_look_away_from_each_other_cannot_share_a_board():
    mounts = [SensorMount("A", (0.0, -3.0, 1.0), 60.0), SensorMount("B", (0.5, -3.0, 1.0), -60.0)]
    bp = board_positions(rig_from_mounts(mounts), "A", "B")
    assert not bp.calibratable
    assert bp.why_not.startswith("the board fits at 0 of") and "to A" in bp.why_not


def test_the_interference_graph_and_its_slots(paper):
    # the pairs whose projectors light what the other measures: the graph the rendered scan
    # measured (issue 5: K1's pattern reaches K3 and K4 from 4–5 m), not the paper's chain
    assert _pairs(paper.interference_pairs) == _pairs([("K0", "K1"), ("K0", "K4"), ("K1", "K2"), ("K1", "K3"),
                                                        ("K1", "K4"), ("K2", "K3")])
    check_slots(paper.slots, paper.rig.names, paper.interference_pairs)
    assert len(paper.slots) == 3
    assert paper.lit_share[("K2", "K3")] > 0.5 and paper.lit_share[("K0", "K2")] == 0.0


def test_a_sensor_inside_the_vehicle_is_an_error_naming_it(car):
    mounts = [SensorMount("K0", (-1.7, -3.1, 1.0), 0.0), SensorMount("K9", (0.3, 0.1, 0.8), 0.0)]
    with pytest.raises(LayoutError, match=r"\['K9'\].*inside the car"):
        analyse_layout(rig_from_mounts(mounts), car)


def test_a_pair_with_no_overlap_is_named_and_its_sensor_left_unlinked(car):
    # K0 on the side, K1 at the far end looking at the rear: nothing in common
    mounts = [SensorMount("K0", (0.0, -3.1, 1.0), 0.0), SensorMount("K1", (-4.5, 0.0, 1.0), -90.0)]
    an = analyse_layout(rig_from_mounts(mounts, "K0"), car)
    assert an.unlinked == ["K1"]
    assert not an.overlaps[("K0", "K1")].neighbours
    assert any("K1 shares no overlap" in p and "reference K0" in p for p in an.problems), an.problems


def test_a_sensor_too_near_or_looking_away_is_reported(car):
    mounts = [SensorMount("K0", (0.0, -1.62, 1.0), 0.0), SensorMount("K1", (0.0, -3.1, 1.0), 180.0)]
    an = analyse_layout(rig_from_mounts(mounts), car)
    assert any("sensor K0 sees the car only outside the working range 0.8–3 m (depths 0.7" in p
               for p in an.problems), an.problems
    assert any("sensor K1 sees none of the car" in p for p in an.problems), an.problems


def test_bad_ranges_and_unknown_vehicles_are_refused(car, tmp_path):
    with pytest.raises(LayoutError, match="working range"):
        analyse_layout(paper_rig(), car, range_m=(3.0, 0.8))
    with pytest.raises(LayoutError, match="built-in vehicles"):
        vehicle_geometry("lorry")
    with pytest.raises(LayoutError, match="does not exist"):
        vehicle_geometry(tmp_path / "missing.obj")


def test_a_mesh_file_is_measured_from_its_extents(tmp_path):
    import trimesh
    box = trimesh.creation.box(extents=(4.0, 1.8, 1.5))
    box.apply_translation((0.0, 0.0, 0.75))
    path = tmp_path / "block.obj"
    box.export(path)
    vg = vehicle_geometry(path, 0.1)
    assert (vg.length_m, vg.width_m, vg.height_m) == pytest.approx((4.0, 1.8, 1.5))
    assert np.isnan(vg.wheelbase_m)
    assert vg.total_area_m2 == pytest.approx(2 * (4 * 1.8 + 4 * 1.5 + 1.8 * 1.5), rel=1e-6)
    # the faces by normal: each box face in its class
    A = {f: vg.area_m2[vg.face == i].sum() for i, f in enumerate(FACES)}
    assert A["end +x"] == pytest.approx(1.8 * 1.5, rel=1e-6) and A["top"] == pytest.approx(4 * 1.8, rel=1e-6)
    # the bottom faces the floor: unreachable; a mesh's wheels are not told apart
    assert A["underside"] == pytest.approx(4 * 1.8, rel=1e-6) and A["wheels"] == 0
    assert vg.reachable_area_m2 == pytest.approx(vg.total_area_m2 - 4 * 1.8, rel=1e-6)


# --------------------------------------------------------------------------- physical checks


def _box(tmp_path, name="block.obj", extents=(4.0, 1.8, 1.5), invert=False):
    import trimesh
    box = trimesh.creation.box(extents=extents)
    box.apply_translation((0.0, 0.0, extents[2] / 2))
    if invert:
        box.invert()                          # triangles wound inward: normals into the box
    path = tmp_path / name
    box.export(path)
    return path


def test_a_sensor_below_the_floor_is_an_error_naming_it(car):
    # it would "see" 2.65 m² of the car through the floor
    mounts = [SensorMount("K0", (-1.7, -3.1, 1.0), 0.0), SensorMount("K1", (0.0, -3.1, -0.3), 0.0, 10.0)]
    with pytest.raises(LayoutError, match=r"^sensor\(s\) \['K1'\] stand below the floor \(K1 at z = -0\.30 m\): "
                                          r"expected heights z ≥ 0 m"):
        analyse_layout(rig_from_mounts(mounts), car)


def test_back_facing_samples_are_never_seen(tmp_path):
    # the paper's rig is symmetric about x = 0 and so is a box: K3 and K4 see alike. Counting
    # ray·normal's absolute value let K4 "see" the box's −y face from behind at its far edge
    # (its farthest depth 6.26 m against K3's 3.99 m)
    vg = vehicle_geometry(_box(tmp_path), 0.03)
    an = analyse_layout(paper_rig(), vg)
    for n, v in an.views.items():
        towards = an.rig.T_world_sensor(n)[:3, 3] - vg.points[v.seen]
        assert np.all(np.einsum("ij,ij->i", towards, vg.normals[v.seen]) > 0), n
    assert an.sensors["K3"].z_max_m == pytest.approx(an.sensors["K4"].z_max_m, abs=0.05)
    assert an.sensors["K4"].z_max_m < 4.2
    # a mesh wound inward is turned outward: the same samples seen
    inv = vehicle_geometry(_box(tmp_path, "inward.obj", invert=True), 0.03)
    assert np.allclose(inv.normals, vg.normals) and inv.two_sided is None
    assert analyse_layout(paper_rig(), inv).coverage == pytest.approx(an.coverage, abs=0.005)   # other samples


def test_an_open_mesh_is_seen_from_either_side(tmp_path):
    # a box without its −y side: open, so its normals say nothing of where its outside is; a
    # sensor at −y looks in and sees the inside of the +y side, whose normal points away from it
    import trimesh
    from planner.analysis import sensor_views
    box = trimesh.creation.box(extents=(4.0, 1.8, 1.5))
    box.apply_translation((0.0, 0.0, 0.75))
    keep = box.face_normals[:, 1] > -0.5
    path = tmp_path / "open.obj"
    trimesh.Trimesh(box.vertices, box.faces[keep], process=False).export(path)
    vg = vehicle_geometry(path, 0.05)
    assert vg.two_sided is not None and vg.two_sided.all()
    far = vg.face == FACES.index("side +y")
    assert np.all(vg.normals[far, 1] > 0.99)
    v = sensor_views(rig_from_mounts([SensorMount("K0", (0.0, -3.5, 0.75), 0.0)]), vg)["K0"]
    assert v.seen[far].mean() > 0.5
    # closed, the same side is seen by nobody at −y: its back faces the sensor
    closed = vehicle_geometry(_box(tmp_path), 0.05)
    v = sensor_views(rig_from_mounts([SensorMount("K0", (0.0, -3.5, 0.75), 0.0)]), closed)["K0"]
    assert not v.seen[closed.face == FACES.index("side +y")].any()


def test_a_sensor_standing_in_anothers_view_is_flagged(car):
    # K1 0.7 m in front of K0 and a little to its side, both facing the car's side
    mounts = [SensorMount("K0", (0.0, -3.1, 1.0), 0.0), SensorMount("K1", (0.4, -2.4, 1.0), 0.0)]
    an = analyse_layout(rig_from_mounts(mounts), car)
    assert [(v.viewer, v.sensor) for v in an.in_view] == [("K0", "K1")]
    v = an.in_view[0]
    assert v.z_m == pytest.approx(0.7, abs=1e-9) and v.hidden_m2 > 0.05
    assert f"K1 stands in K0's view at 0.70 m (in front of {v.hidden_m2:.2f} m² of what K0 sees)" in an.problems
    assert not an.meets_every_constraint
    assert an.summary()["in_view"] == [{"viewer": "K0", "sensor": "K1", "z_m": v.z_m, "hidden_m2": v.hidden_m2}]


def test_sensors_that_see_each_other_only_through_the_vehicle_are_not_in_view(car):
    # face to face across the car, 2.6 m apart: each stands in the middle of the other's image
    # within range, but the car is between them
    mounts = [SensorMount("K0", (0.0, -1.3, 1.0), 0.0), SensorMount("K1", (0.0, 1.3, 1.0), 180.0)]
    assert analyse_layout(rig_from_mounts(mounts), car).in_view == []
    # the same two with the car away: each in the other's view
    mounts = [SensorMount("K0", (0.0, -4.3, 1.0), 0.0), SensorMount("K1", (0.0, -1.7, 1.0), 180.0)]
    an = analyse_layout(rig_from_mounts(mounts), car)
    assert {(v.viewer, v.sensor) for v in an.in_view} == {("K0", "K1"), ("K1", "K0")}


def test_a_mesh_whose_size_is_no_vehicles_is_refused_with_the_units_that_fit(tmp_path):
    mm = _box(tmp_path, "car_mm.obj", extents=(4300.0, 1800.0, 1460.0))
    with pytest.raises(LayoutError, match=r"\(--mesh-units m\): expected a vehicle 0\.5–20 m long, found 4300 m long "
                                          r".*: is the mesh in millimetres\? use --mesh-units mm$"):
        vehicle_geometry(mm, 0.1)
    with pytest.raises(LayoutError, match=r"found 43 m long.*use --mesh-units mm$"):
        vehicle_geometry(mm, 0.1, mesh_units="cm")
    vg = vehicle_geometry(mm, 0.1, mesh_units="mm")
    assert (vg.length_m, vg.width_m, vg.height_m) == pytest.approx((4.3, 1.8, 1.46))
    with pytest.raises(LayoutError, match=r"\(--mesh-units mm\): .*found 0\.004 m long .*use --mesh-units m$"):
        vehicle_geometry(_box(tmp_path), 0.1, mesh_units="mm")
    with pytest.raises(LayoutError, match=r"found 0\.2 m long \(0\.2 × 0\.1 × 0\.1 m along x, y, z\)$"):
        vehicle_geometry(_box(tmp_path, "toy.obj", extents=(0.2, 0.1, 0.1)), 0.01)      # no unit makes it one
    with pytest.raises(LayoutError, match=r"found 25 m long \(25 × 2 × 3 m along x, y, z\)$"):
        vehicle_geometry(_box(tmp_path, "train.obj", extents=(25.0, 2.0, 3.0)), 0.5)


def test_a_mesh_without_wheels_says_the_wheelbase_cannot_be_measured(tmp_path):
    vg = vehicle_geometry(_box(tmp_path), 0.1)
    an = analyse_layout(paper_rig(), vg)
    assert an.notes == ["the wheelbase cannot be measured or predicted: the mesh 'block' gives no wheel positions "
                        "(a mesh file carries none; the built-in car and van do)"]
    assert "notes" in an.summary() and an.summary()["notes"] == an.notes


def test_an_island_of_calibratable_sensors_cut_off_from_the_reference_says_so(car):
    # K1 and K2 share a calibratable pair on the +y side; the reference K0 on the −y side sees
    # nothing with them: the message said "(it overlaps ['K2'], but )"
    mounts = [SensorMount("K0", (0.0, -3.1, 1.0), 0.0), SensorMount("K1", (-0.85, 3.1, 1.0), 180.0),
              SensorMount("K2", (0.85, 3.1, 1.0), 180.0)]
    an = analyse_layout(rig_from_mounts(mounts, "K0"), car)
    assert sorted(an.unlinked) == ["K1", "K2"]
    msg = [p for p in an.problems if p.startswith("sensor K1 is linked")]
    assert msg == ["sensor K1 is linked to the reference K0 by no calibratable pair (it overlaps ['K2'], but its "
                   "calibratable partners ['K2'] are not linked to the reference either)"], an.problems
    assert not any(p.endswith("but )") for p in an.problems)


def test_a_coverage_wanted_is_a_constraint(paper):
    an = analyse_layout(paper.rig, paper.vehicle, min_coverage=0.25)
    assert an.problems == [f"the coverage {100 * paper.coverage:.1f} % is below the 25 % wanted"]
    assert analyse_layout(paper.rig, paper.vehicle, min_coverage=0.15).meets_every_constraint
    with pytest.raises(LayoutError, match="coverage wanted: expected a share 0–1, found 25"):
        analyse_layout(paper.rig, paper.vehicle, min_coverage=25)
