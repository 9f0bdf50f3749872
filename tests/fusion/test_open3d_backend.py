"""fusion.open3d_backend: Open3D imports through the backend (libusb loaded first) and casts rays."""
import numpy as np

from fusion.open3d_backend import load_libusb, open3d
from tests.open3d_rays import cast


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
