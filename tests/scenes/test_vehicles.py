"""Procedural vehicles: exact Table 3 dimensions, closed body, tyres on the floor, IR glass, loading."""
import dataclasses

import numpy as np
import pytest
import trimesh

from calib.errors import ModelError
from calib.transforms import R_from_euler_xyz_deg, make_T
from scenes.geometry import TriangleMesh
from scenes.materials import CABIN, GLASS, TINTED_GLASS
from scenes.vehicles import CAR, VAN, body_profile, build_vehicle, load_vehicle_mesh, vehicle_truth
from tests import seeds

EXACT_M = 1e-9   # height, length, wheelbase: exact up to floating-point rounding
TABLE3 = {"car": (1.460, 4.300, 2.550), "van": (1.748, 5.093, 3.030)}   # height, length, wheelbase (m)


def needs_mitsuba():
    """Skip without Mitsuba. Through sim.mitsuba_backend, which points Dr.Jit at the venv's
    libLLVM before the first import (a bare ``import mitsuba`` would take the system's, which
    crashes in code generation)."""
    from sim.mitsuba_backend import mitsuba
    try:
        mitsuba()
    except ImportError:
        pytest.skip("mitsuba is not installed")


def by_name(objs):
    return {o.name: o for o in objs}


def winding_number(p, V, F):
    """Generalised winding number of points (N, 3) w.r.t. a closed mesh: 1 inside, 0 outside
    (van Oosterom–Strackee solid angles; no spatial index needed)."""
    a, b, c = (V[F[:, k]][None] - p[:, None] for k in range(3))
    la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
    det = np.einsum("nfi,nfi->nf", a, np.cross(b, c))
    den = la * lb * lc + np.einsum("nfi,nfi->nf", a, b) * lc + np.einsum("nfi,nfi->nf", b, c) * la \
        + np.einsum("nfi,nfi->nf", c, a) * lb
    return np.arctan2(det, den).sum(1) / (2 * np.pi)


def distance_to_mesh(p, V, F):
    """Distance (N,) from points (N, 3) to the nearest triangle: the plane where the foot falls
    inside the triangle, else the nearest edge."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    out = []
    for q in p:
        h = np.einsum("fi,fi->f", q - a, n)
        foot = q - h[:, None] * n
        inside = np.ones(len(F), bool)
        for u, w in ((a, b), (b, c), (c, a)):
            inside &= np.einsum("fi,fi->f", np.cross(w - u, foot - u), n) >= 0
        d = np.where(inside, np.abs(h), np.inf)
        for u, w in ((a, b), (b, c), (c, a)):
            e = w - u
            t = np.clip(np.einsum("fi,fi->f", q - u, e) / np.einsum("fi,fi->f", e, e), 0, 1)
            d = np.minimum(d, np.linalg.norm(q - (u + t[:, None] * e), axis=1))
        out.append(d.min())
    return np.array(out)


def world_vertices(o):
    T = o.T_world_obj
    return o.shape.vertices @ T[:3, :3].T + T[:3, 3]


@pytest.mark.parametrize("spec", [CAR, VAN], ids=["car", "van"])
def test_measured_extents_are_table3(spec):
    objs = by_name(build_vehicle(spec))
    body = objs[f"{spec.name}_body"].shape.vertices
    h, l, wb = TABLE3[spec.name]
    assert body[:, 2].max() == pytest.approx(h, abs=EXACT_M)
    assert np.ptp(body[:, 0]) == pytest.approx(l, abs=EXACT_M)
    assert np.ptp(body[:, 1]) == pytest.approx(spec.width, abs=EXACT_M)
    assert body[:, 2].min() == pytest.approx(spec.ground_clearance, abs=EXACT_M)
    # wheelbase from the tyres' bounding-box centres
    ctr = {t: world_vertices(objs[f"{spec.name}_tyre_{t}"]) for t in ("fl", "fr", "rl", "rr")}
    ctr = {t: (v.min(0) + v.max(0)) / 2 for t, v in ctr.items()}
    assert ctr["fl"][0] - ctr["rl"][0] == pytest.approx(wb, abs=EXACT_M)
    assert ctr["fr"][0] - ctr["rr"][0] == pytest.approx(wb, abs=EXACT_M)
    assert ctr["fl"][0] + ctr["rl"][0] == pytest.approx(0.0, abs=EXACT_M)   # origin mid-wheelbase
    truth = vehicle_truth(spec)
    assert (truth.height_mm, truth.length_mm, truth.wheelbase_mm) == pytest.approx((h * 1000, l * 1000, wb * 1000))
    np.testing.assert_allclose(truth.wheel_centres_world, [ctr[t] for t in ("fl", "fr", "rl", "rr")], atol=EXACT_M)


def test_default_pose_puts_the_near_side_where_the_rig_looks():
    car = by_name(build_vehicle(CAR))["car_body"].shape.vertices
    van = by_name(build_vehicle(VAN))["van_body"].shape.vertices
    assert car[:, 1].min() == pytest.approx(-0.875, abs=1e-9)   # paper_rig: car side at y ≈ −0.9
    assert van[:, 1].min() == pytest.approx(-0.95, abs=1e-9)    # van side at y ≈ −1.0


@pytest.mark.parametrize("spec", [CAR, VAN], ids=["car", "van"])
def test_body_and_tyres_are_closed_with_outward_normals(spec):
    for o in build_vehicle(spec):
        if not (o.name.endswith("_body") or "_tyre_" in o.name):
            continue
        m = trimesh.Trimesh(o.shape.vertices, o.shape.faces, process=False)
        assert m.is_watertight and m.is_winding_consistent, o.name
        assert m.volume > 0, f"{o.name}: normals point inwards (volume {m.volume:.4f} m³)"
    # the body's volume: its profile's area across the width, less the rounded edges (< 5 %)
    prof = body_profile(spec)
    x, z = prof[:, 0], prof[:, 1]
    area = 0.5 * np.sum(x * np.roll(z, -1) - np.roll(x, -1) * z)
    assert area > 0   # counter-clockwise, as documented
    body = by_name(build_vehicle(spec))[f"{spec.name}_body"].shape
    vol = trimesh.Trimesh(body.vertices, body.faces, process=False).volume
    assert 0.95 * area * spec.width < vol < area * spec.width


@pytest.mark.parametrize("spec", [CAR, VAN], ids=["car", "van"])
def test_tyres_touch_the_floor_and_are_rubber(spec):
    tyres = [o for o in build_vehicle(spec) if "_tyre_" in o.name]
    assert len(tyres) == 4
    for t in tyres:
        v = world_vertices(t)
        assert v[:, 2].min() == pytest.approx(0.0, abs=EXACT_M)
        assert np.ptp(v[:, 2]) == pytest.approx(2 * spec.wheel_radius, abs=EXACT_M)
        assert np.ptp(v[:, 1]) == pytest.approx(spec.tyre_width, abs=EXACT_M)   # axis across (y)
        assert max(t.material.rgb_albedo) < 0.1 and t.material.nir_albedo < spec.paint.nir_albedo  # dark rubber
        assert np.abs(v[:, 1]).max() < spec.width / 2                            # inside the body's width


@pytest.mark.parametrize("spec", [CAR, VAN], ids=["car", "van"])
def test_windows_are_glass_just_proud_of_the_body(spec):
    objs = build_vehicle(spec)
    glass = [o for o in objs if "window" in o.name or "windshield" in o.name]
    names = {o.name for o in glass}
    assert f"{spec.name}_windshield" in names and f"{spec.name}_rear_window" in names
    assert sum("_window_left_" in n for n in names) == spec.side_windows
    assert sum("_window_right_" in n for n in names) == spec.side_windows
    body = trimesh.Trimesh(objs[0].shape.vertices, objs[0].shape.faces, process=False)
    for o in glass:
        assert o.material.nir_transmission >= 0.5, o.name
        v = o.shape.vertices
        # every pane corner lies outside the body, within 1 cm of its surface
        dist = distance_to_mesh(v, body.vertices, body.faces)
        wn = winding_number(v, body.vertices, body.faces)
        assert (np.abs(wn) < 1e-6).all(), f"{o.name} is inside the body (winding numbers {wn})"
        assert dist.max() < 0.01, f"{o.name} stands {dist.max() * 1000:.1f} mm off the body"
    rear = by_name(objs)[f"{spec.name}_rear_window"]
    assert rear.material is (TINTED_GLASS if spec is VAN else GLASS)
    assert 0.5 <= TINTED_GLASS.nir_transmission <= 0.6 and GLASS.nir_transmission == 1.0


def test_pose_moves_every_object():
    T = make_T(R_from_euler_xyz_deg(0, 0, 30), [1.0, 2.0, 0.0])
    objs = build_vehicle(CAR, T)
    assert all(np.array_equal(o.T_world_obj, T) for o in objs)
    truth = vehicle_truth(CAR, T)
    fl, rl = truth.wheel_centres_world[0], truth.wheel_centres_world[2]
    assert np.linalg.norm(fl - rl) == pytest.approx(CAR.wheelbase, abs=EXACT_M)
    np.testing.assert_allclose((fl - rl) / CAR.wheelbase, [np.cos(np.pi / 6), np.sin(np.pi / 6), 0], atol=1e-12)
    assert truth.wheel_centres_world[:, 2] == pytest.approx([CAR.wheel_radius] * 4)
    with pytest.raises(ModelError, match="T_world_vehicle"):
        build_vehicle(CAR, np.eye(3))


@pytest.mark.parametrize("change, param", [
    ({"wheelbase": 4.4}, "wheelbase must be < length"),
    ({"height": -1.0}, "height"),
    ({"ground_clearance": 0.4}, "ground_clearance"),
    ({"tyre_width": 0.9}, "tyre_width"),
    ({"bonnet": 0.5, "roof": 0.5}, "bonnet \\+ windshield \\+ roof \\+ rear_window"),
    ({"belt": 0.3}, "belt"),
    ({"front_overhang": 1.6}, "front_overhang"),
    ({"side_windows": 0}, "side_windows"),
    ({"edge_radius": 0.5}, "edge_radius"),
])
def test_bad_specs_name_the_parameter(change, param):
    with pytest.raises(ModelError, match=param) as e:
        dataclasses.replace(CAR, **change)
    assert "vehicle 'car'" in str(e.value) and "found" in str(e.value)


def test_wheelbase_error_gives_value_and_range():
    with pytest.raises(ModelError) as e:
        dataclasses.replace(CAR, wheelbase=4.4)
    assert "4.4" in str(e.value) and "4.3" in str(e.value)


@pytest.mark.parametrize("ext", ["ply", "obj", "glb"])
def test_load_vehicle_mesh_round_trip(tmp_path, ext):
    body = build_vehicle(CAR)[0].shape
    path = tmp_path / f"car.{ext}"
    trimesh.Trimesh(body.vertices, body.faces, process=False).export(path)
    T = make_T(np.eye(3), [0.0, 0.5, 0.0])
    obj, dims = load_vehicle_mesh(path, T=T)
    assert obj.name == "car" and isinstance(obj.shape, TriangleMesh)
    assert len(obj.shape.faces) == len(body.faces)
    assert np.array_equal(obj.T_world_obj, T)
    # float32 files: rounding far below a millimetre (the extents: the body spans z from the ground
    # clearance to the roof)
    tol = 1e-6   # trimesh stores vertices as float32 in all three formats
    assert (dims.length_m, dims.width_m, dims.height_m) == pytest.approx(
        (CAR.length, CAR.width, CAR.height - CAR.ground_clearance), abs=tol)


def test_load_vehicle_mesh_errors_name_the_file(tmp_path):
    missing = tmp_path / "nothing_here.ply"
    with pytest.raises(ModelError, match="nothing_here.ply"):
        load_vehicle_mesh(missing)
    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"this is not a mesh\n")
    with pytest.raises(ModelError, match="junk.ply"):
        load_vehicle_mesh(junk)
    pts = tmp_path / "points.ply"
    trimesh.PointCloud(seeds.rng(0).random((10, 3))).export(pts)
    with pytest.raises(ModelError, match="points.ply"):
        load_vehicle_mesh(pts)


def test_raycast_sees_paint_through_rgb_glass_and_past_it_in_the_ir():
    """From K1's position (y = −3.1, 1 m up), a ray across the car's side: the paint below the
    belt in both bands; at window height the pane in colour, not in the IR, which goes on to
    the (dark) cabin behind it, not to the paint."""
    needs_mitsuba()
    from scenes.scene import Scene
    from sim.raycast import MitsubaScene
    sc = Scene(tuple(build_vehicle(CAR)))
    names = [o.name for o in sc.objects]
    origin = np.array([0.3, -3.1, 1.0])
    d = np.array([[0, 1.0, -0.2], [0, 3.1, 0.15]])      # below the belt; to z ≈ 1.15 at the side
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    rgb = MitsubaScene(sc, "rgb").cast(origin, d)
    nir = MitsubaScene(sc, "nir").cast(origin, d)
    assert names[rgb.obj[0]] == names[nir.obj[0]] == "car_body"
    assert rgb.p[0, 1] == pytest.approx(-0.875, abs=1e-5)
    assert names[rgb.obj[1]] == "car_window_right_0"
    assert names[nir.obj[1]] == "car_cabin" and sc.objects[nir.obj[1]].material is CABIN
    assert rgb.p[1, 1] == pytest.approx(-0.875 - 0.004, abs=1e-5)
    assert nir.p[1, 1] == pytest.approx(-0.875 - 0.002, abs=1e-5)   # half-way between pane and paint


def test_lamps_are_lenses_on_the_bumper_faces():
    from sim.raycast import IR_PASS_TRANSMISSION
    for spec in (CAR, VAN):
        objs = by_name(build_vehicle(spec))
        body = objs[f"{spec.name}_body"].shape.vertices
        x_front, x_rear = body[:, 0].max(), body[:, 0].min()
        for kind, x_face, sx in (("headlamp", x_front, 1), ("rear_lamp", x_rear, -1)):
            for side, sy in (("left", 1), ("right", -1)):
                lamp = objs[f"{spec.name}_{kind}_{side}"]
                v = lamp.shape.vertices
                assert lamp.material.nir_transmission >= IR_PASS_TRANSMISSION, lamp.name
                # a lens 4 mm proud of the face, on its side of the car, within the body's outline
                assert np.allclose(v[:, 0], x_face + sx * 0.004, atol=1e-9), lamp.name
                assert (np.sign(v[:, 1]) == sy).all() and np.abs(v[:, 1]).max() < spec.width / 2 - spec.edge_radius
                assert spec.ground_clearance < v[:, 2].min() < v[:, 2].max() < spec.belt * spec.height
        rgb = objs[f"{spec.name}_rear_lamp_left"].material.rgb_albedo
        assert rgb[0] > 5 * rgb[1]


@pytest.mark.parametrize("spec", [CAR, VAN], ids=["car", "van"])
def test_behind_every_pane_and_lens_the_ir_meets_the_dark_cabin_or_a_reflector(spec):
    """A ray through the middle of each pane and lens, from 2 m out: in colour it stops on the
    pane; in the IR it passes clear glass and meets the cabin (or the lamp's reflector) just
    behind it, never the paint; a tinted pane stops the IR ray itself."""
    needs_mitsuba()
    from scenes.scene import Scene
    from sim.raycast import MitsubaScene
    sc = Scene(tuple(build_vehicle(spec)))
    names = [o.name for o in sc.objects]
    rgb, nir = MitsubaScene(sc, "rgb"), MitsubaScene(sc, "nir")
    panes = [o for o in sc.objects if any(k in o.name for k in ("window", "windshield", "lamp_"))
             and not o.name.endswith("reflectors")]
    assert len(panes) == 2 + 2 * spec.side_windows + 4
    for o in panes:
        v = o.shape.vertices
        c = v.mean(0)
        n = np.cross(v[1] - v[0], v[2] - v[0])
        n /= np.linalg.norm(n)
        n = n if np.dot(n, c - [0, 0, spec.height / 2]) > 0 else -n      # outward
        origin, d = c + 2.0 * n, -n[None]
        assert names[rgb.cast(origin, d).obj[0]] == o.name
        seen = names[nir.cast(origin, d).obj[0]]
        if o.material is TINTED_GLASS:
            assert seen == o.name
        else:
            assert seen == f"{spec.name}_{'lamp_reflectors' if 'lamp' in o.name else 'cabin'}", (o.name, seen)


# --- what the paper's rig gets in depth (paper §4.4): rendered once per module -----------------
# The default sensor: no depth on clear glass, lamps mostly missing, tyres reconstructed and the
# tinted pane partly captured, as the paper says (the materials at their physical near-IR albedos,
# the sensor's sensitivity set on real data: scenes/materials.py, docs/fidelity.md).
# Clear glass: what has depth there is the rim, where the correlation window lends the paint's
# depth to pixels on the pane (the windshield 0.47–0.80 % over 7 seeds, 0.59 % with no light
# back from the cabin at all; the rear window, more rim for its area, 1.00–1.32 %; before issue
# 16's sensor 0.1–0.3 %).
GLASS_MAX_DEPTH = 0.02      # windshield, side windows, the car's rear window: fraction of their pixels with depth
LAMP_MAX_DEPTH = 0.20       # lamp lenses, mostly missing (their edges take the paint's depth)
BODY_MIN_DEPTH = 0.75       # the painted body, pooled over K0–K4
TYRE_MIN_DEPTH = 0.60       # tyre pixels with depth, K0–K2 (measured ≈ 83 %; rubber at 0.02 in the near-IR: far fewer)
TINTED_DEPTH = (0.05, 0.60)  # the van's tinted rear window from K4 (measured ≈ 31 %)


def _depth_frames(spec, sensors):
    from calib.kinect import RAW_INVALID
    from scenes.paper_rig import paper_rig
    from scenes.vehicles import scan_scene
    from sim.renderer import KinectRenderer, RenderSettings
    rig = paper_rig()
    sc = scan_scene(spec)
    settings = RenderSettings()
    out = {}
    for i, n in enumerate(sensors):
        k = rig.kinect(n)
        f = KinectRenderer(k, settings, name=n).render(sc, rig.T_world_sensor(n), streams=("depth",),
                                                       seed=seeds.seed(20 + i))
        out[n] = (f, k.undo_depth_offset(f.raw_depth) != RAW_INVALID)
    return out


def _fraction(frames, prefix):
    """(pixels that look at objects named ``prefix``…, fraction of them with depth), pooled."""
    seen = with_depth = 0
    for f, valid in frames.values():
        m = f.object_mask(prefix)
        seen += int(m.sum())
        with_depth += int(valid[m].sum())
    return seen, (with_depth / seen if seen else float("nan"))


@pytest.fixture(scope="module")
def car_depth():
    needs_mitsuba()
    return _depth_frames(CAR, ("K0", "K1", "K2", "K3", "K4"))


def test_no_depth_on_clear_glass_and_little_on_lamps(car_depth):
    for prefix, min_px, limit in (("car_windshield", 5000, GLASS_MAX_DEPTH), ("car_window_", 50000, GLASS_MAX_DEPTH),
                                  ("car_rear_window", 5000, GLASS_MAX_DEPTH),
                                  (("car_headlamp_", "car_rear_lamp_"), 2000, LAMP_MAX_DEPTH)):
        seen, frac = _fraction(car_depth, prefix)
        print(f"{prefix}: {seen} px seen, {100 * frac:.2f} % with depth")
        assert seen >= min_px, f"{prefix}: only {seen} px in view of K0–K4"
        assert frac <= limit, f"{prefix}: {frac:.2%} of {seen} px have depth (at most {limit:.1%})"
    seen, frac = _fraction(car_depth, "car_body")
    print(f"car_body: {seen} px seen, {100 * frac:.2f} % with depth")
    assert frac >= BODY_MIN_DEPTH, f"only {frac:.1%} of the body has depth"


def test_tyres_are_reconstructed(car_depth):
    frames = {n: v for n, v in car_depth.items() if n in ("K0", "K1", "K2")}
    seen, frac = _fraction(frames, "car_tyre_")
    print(f"car tyres {seen} px seen by K0–K2, {100 * frac:.1f} % with depth")
    assert seen > 30000
    assert frac >= TYRE_MIN_DEPTH, f"{frac:.1%} of tyre pixels have depth (at least {TYRE_MIN_DEPTH:.0%})"


def test_tinted_rear_window_is_partly_captured():
    needs_mitsuba()
    frames = _depth_frames(VAN, ("K4",))
    seen, frac = _fraction(frames, "van_rear_window")
    print(f"van rear window {seen} px seen by K4, {100 * frac:.1f} % with depth")
    assert seen > 10000
    lo, hi = TINTED_DEPTH
    assert lo <= frac <= hi, f"{frac:.1%} of the tinted pane has depth, expected partly: {lo:.0%}–{hi:.0%}"
