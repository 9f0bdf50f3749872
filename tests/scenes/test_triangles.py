"""Scene objects as triangles: rays meet them where the analytic shapes are (Open3D casts them),
a box's triangles are its six faces facing out, and a shape without triangles is refused."""
import numpy as np
import pytest

from calib.errors import ModelError
from calib.transforms import R_from_axis_angle, make_T
from fusion.open3d_backend import open3d
from scenes.geometry import Box, Rectangle, SceneObject
from scenes.materials import MATTE_WHITE
from scenes.scene import Scene
from scenes.triangles import scene_triangles
from tests.open3d_rays import cast


def test_scene_triangles_are_the_scene_surfaces():
    """Rectangles and boxes as triangles: rays hit them where the analytic shapes are."""
    o3d = open3d()
    R = R_from_axis_angle([0.0, 1.0, 0.0], np.radians(30))
    wall = SceneObject("wall", Rectangle(2.0, 1.0), MATTE_WHITE, make_T(R, [0.0, 0.0, 4.0]))
    box = SceneObject("box", Box((0.2, 0.4, 0.6)), MATTE_WHITE, make_T(np.eye(3), [-0.5, 0.0, 2.0]))
    v, f, obj = scene_triangles(Scene((wall, box)))
    assert v.shape == (4 + 8, 3) and f.shape == (2 + 12, 3) and obj.tolist() == [0] * 2 + [1] * 12
    near_edge = np.array([0.0, 0.0, 4.0]) + 0.9 * R[:, 0]  # on the wall, 0.1 m inside its edge
    beyond = np.array([0.0, 0.0, 4.0]) + 1.1 * R[:, 0]     # in its plane, 0.1 m outside
    d = np.array([[0.0, 0.0, 1.0],                         # the wall's centre
                  [-0.5 / 2.0, 0.0, 1.0],                  # the box's centre: its near face is z = 1.7
                  near_edge, beyond])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t = cast(o3d, v, f, np.zeros((4, 3)), d)
    assert t[0] == pytest.approx(4.0, abs=1e-5)
    assert t[1] == pytest.approx(1.7 / d[1, 2], abs=1e-5)
    assert t[2] == pytest.approx(np.linalg.norm(near_edge), abs=1e-5)
    assert np.isinf(t[3])


def test_a_boxs_triangles_are_its_six_faces_facing_out():
    """A 0.2 × 0.4 × 0.6 m box at (1, 2, 3): its triangles' areas add up to its surface, 0.88 m²,
    each triangle's normal (right-handed order) points away from the centre, and the vertices are
    its eight corners."""
    obj = SceneObject("box", Box((0.2, 0.4, 0.6)), MATTE_WHITE, make_T(np.eye(3), [1.0, 2.0, 3.0]))
    v, f, idx = scene_triangles(Scene((obj,)))
    assert v.shape == (8, 3) and f.shape == (12, 3) and idx.tolist() == [0] * 12
    assert {tuple(np.round(p - [1.0, 2.0, 3.0], 12)) for p in v} == \
        {(x, y, z) for x in (-0.1, 0.1) for y in (-0.2, 0.2) for z in (-0.3, 0.3)}
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    n = np.cross(b - a, c - a)
    assert 0.5 * np.linalg.norm(n, axis=1).sum() == pytest.approx(2 * (0.08 + 0.24 + 0.12), abs=1e-12)
    assert np.all(np.einsum("ij,ij->i", n, (a + b + c) / 3 - [1.0, 2.0, 3.0]) > 0)


def test_an_empty_scene_has_no_triangles_and_a_shape_without_them_is_refused():
    v, f, idx = scene_triangles(Scene())
    assert v.shape == (0, 3) and f.shape == (0, 3) and idx.shape == (0,)

    class Sphere:
        pass
    with pytest.raises(ModelError, match=r"object 'ball': cannot make triangles of a Sphere; expected Rectangle, "
                                         r"Box or TriangleMesh"):
        scene_triangles(Scene((SceneObject("ball", Sphere(), MATTE_WHITE, np.eye(4)),)))
