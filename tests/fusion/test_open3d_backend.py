"""fusion.open3d_backend: Open3D imports through the backend (libusb loaded first) and casts rays."""
import numpy as np
import pytest

from calib.transforms import R_from_axis_angle, make_T
from fusion.open3d_backend import load_libusb, open3d
from scenes.geometry import Box, Rectangle, SceneObject
from scenes.materials import MATTE_WHITE
from scenes.scene import Scene
from scenes.triangles import scene_triangles


def cast(o3d, vertices, faces, origins, dirs) -> np.ndarray:
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(vertices, np.float32)), o3d.core.Tensor(np.asarray(faces,
                                                                                                      np.uint32)))
    rays = np.hstack([np.asarray(origins, np.float32), np.asarray(dirs, np.float32)])
    return scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()


def test_imports_through_the_backend():
    o3d = open3d()
    assert open3d() is o3d, "imported once"
    assert hasattr(o3d.t.geometry, "RaycastingScene")
    path = load_libusb()
    assert path is None or "libusb" in path


def test_ray_against_a_tilted_triangle_gives_the_right_distance():
    o3d = open3d()
    # The plane x + z = 3 (normal (1, 0, 1)/√2); a ray from the origin along d meets it at
    # t = 3 / (d·(1, 0, 1)).
    tri = np.array([[3.0, -5.0, 0.0], [3.0, 5.0, 0.0], [-3.0, 0.0, 6.0]])
    d = np.array([[0.1, 0.2, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t = cast(o3d, tri, [[0, 1, 2]], np.zeros((3, 3)), d)
    expect = 3.0 / (d[:2] @ [1.0, 0.0, 1.0])
    np.testing.assert_allclose(t[:2], expect, rtol=0, atol=1e-5)
    assert np.isinf(t[2]), "a ray pointing away misses"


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
