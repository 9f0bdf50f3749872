"""kinectnet.scan_accuracy: distances of fused points to the true surfaces, hand-computed: two
flat rectangles (a 2 × 2 m "body" at z = 1 m above a 10 × 10 m floor at z = 0), points a known
height off them, the reference sensor at a known pose."""
import numpy as np
import pytest

from calib.errors import ArgumentError
from calib.transforms import make_T
from kinectnet.scan_accuracy import distances_to_objects, surface_agreement
from scenes.geometry import Rectangle, SceneObject
from scenes.materials import MATTE_WHITE

OBJECTS = (SceneObject("car_body", Rectangle(2.0, 2.0), MATTE_WHITE, make_T(np.eye(3), [0.0, 0.0, 1.0])),
           SceneObject("floor", Rectangle(10.0, 10.0), MATTE_WHITE, np.eye(4)))
T_WORLD_REF = make_T(np.eye(3), [1.0, 0.0, 0.5])
# world points: 2, 5 and 10 mm off the body, 1 mm above the floor far from the body
WORLD = np.array([[0.0, 0.0, 1.002], [0.5, 0.5, 0.995], [0.2, -0.3, 1.010], [3.0, 3.0, 0.001]])
MM = 1e-3          # Open3D's distances are float32: ≈ 1e-4 mm at 1 m


def test_each_point_has_its_nearest_object_and_the_distance_to_it():
    idx, d = distances_to_objects(WORLD, OBJECTS)
    assert idx.tolist() == [0, 0, 0, 1]
    np.testing.assert_allclose(d * 1000, [2.0, 5.0, 10.0, 1.0], atol=MM)


def test_agreement_counts_the_points_within_k_sigma_of_their_own_depth():
    # σ(z) = 1.425e-3 z²: 3σ is 4.275 mm at 1 m, 17.1 mm at 2 m
    z = np.array([1.0, 1.0, 2.0, 1.0])
    a = surface_agreement(WORLD - T_WORLD_REF[:3, 3], z, T_WORLD_REF, OBJECTS, "car_body", k_sigma=3.0)
    assert (a.points, a.within) == (3, 2)                   # the floor's point is not the body's; 5 mm at 1 m is out
    assert a.fraction == pytest.approx(2 / 3)
    assert a.median_mm == pytest.approx(5.0, abs=MM)
    assert a.p95_mm == pytest.approx(9.5, abs=MM)           # 5 + 0.9 · (10 − 5), linear between the ranks
    assert surface_agreement(WORLD - T_WORLD_REF[:3, 3], z, T_WORLD_REF, OBJECTS, "car_body", k_sigma=4.0).within == 3


def test_an_object_no_point_lies_on_has_no_fraction():
    a = surface_agreement(np.array([[2.0, 3.0, -0.499]]), np.array([1.0]), T_WORLD_REF, OBJECTS, "car")
    assert (a.points, a.within) == (0, 0) and np.isnan(a.fraction) and np.isnan(a.median_mm)


def test_an_unknown_object_is_refused_naming_the_objects():
    with pytest.raises(ArgumentError, match=r"no true object named 'van'…; objects are \['car_body', 'floor'\]"):
        surface_agreement(WORLD, np.ones(4), np.eye(4), OBJECTS, "van")


def test_the_nearest_object_is_that_of_every_point_against_every_object():
    """Each object is queried only for the points its bounding box could hold nearest: the indices
    and distances are those of querying every point against every object (the built-in car's 18
    objects, points within a few cm of its surfaces, where neighbouring parts compete)."""
    from fusion.open3d_backend import open3d
    from scenes.triangles import object_triangles
    from scenes.vehicles import CAR, scan_scene
    o3d = open3d()
    objects = scan_scene(CAR).objects
    rng = np.random.default_rng(3)
    v = np.concatenate([object_triangles(o)[0] for o in objects if not o.name.startswith("floor")])
    pts = (v[rng.integers(0, len(v), 20000)] + rng.normal(0.0, 0.02, (20000, 3))).astype(np.float32)
    every = []
    for o in objects:
        s = o3d.t.geometry.RaycastingScene()
        ov, of = object_triangles(o)
        s.add_triangles(o3d.core.Tensor(ov.astype(np.float32)), o3d.core.Tensor(of.astype(np.uint32)))
        every.append(s.compute_distance(o3d.core.Tensor(pts)).numpy())
    every = np.stack(every, 1)
    idx, d = distances_to_objects(pts, objects)
    np.testing.assert_array_equal(idx, np.argmin(every, 1))
    np.testing.assert_array_equal(d, every.min(1).astype(np.float64))
    assert len(set(idx.tolist())) >= 8        # many parts compete


def test_a_second_query_asks_only_for_the_points_that_moved(monkeypatch):
    """``earlier``: the cloud after ICP moved some sensors' points. The points that are the same
    numbers take the earlier answers, only the moved ones are queried, and the agreement is that
    of querying every point (the built-in car's objects, a third of 3000 points moved 3 cm and
    one by a single float32 step). Made to fail with the earlier answers ignored (every point
    queried) and with them taken for every row (the moved points' old distances)."""
    import kinectnet.scan_accuracy as sa
    from scenes.triangles import object_triangles
    from scenes.vehicles import CAR, scan_scene
    objects = scan_scene(CAR).objects
    rng = np.random.default_rng(5)
    v = np.concatenate([object_triangles(o)[0] for o in objects if o.name.startswith("car_body")])
    pts = v[rng.integers(0, len(v), 3000)] + rng.normal(0.0, 0.005, (3000, 3))
    z = rng.uniform(1.5, 3.0, 3000)
    before = surface_agreement(pts, z, np.eye(4), objects, "car_body")
    moved = pts.copy()
    moved[:1000] += [0.0, 0.0, 0.03]
    moved[1500, 0] = np.nextafter(np.float32(moved[1500, 0]), np.float32(np.inf))
    queried = []
    query = sa._distances_to_objects
    monkeypatch.setattr(sa, "_distances_to_objects", lambda p, o: queried.append(len(p)) or query(p, o))
    again = surface_agreement(moved, z, np.eye(4), objects, "car_body", earlier=before)
    assert queried == [1001]
    every = surface_agreement(moved, z, np.eye(4), objects, "car_body")
    assert again == every            # the figures; the distances kept with them are not compared
    np.testing.assert_array_equal(again.distances.distance, every.distances.distance)
    np.testing.assert_array_equal(again.distances.index, every.distances.index)
    assert again.median_mm != before.median_mm
    # other objects (not the same ones): every point queried
    queried.clear()
    surface_agreement(moved, z, np.eye(4), scan_scene(CAR).objects, "car_body", earlier=before)
    assert queried == [3000]
