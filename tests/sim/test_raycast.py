"""Mitsuba ray queries: distances, object identity, normals, IR-transparent glass, camera rays."""
import numpy as np
import pytest

from calib.transforms import make_T
from scenes.geometry import Box, Rectangle, SceneObject, TriangleMesh, wall
from scenes.materials import MATTE_WHITE, Material
from scenes.scene import Scene
from sim.raycast import MitsubaScene, camera_rays, subpixel_offsets, subpixel_rays_device

GLASS = Material("glass", 0.05, (0.1, 0.1, 0.1), nir_transmission=0.9)


def scene():
    tri = TriangleMesh(np.array([[-0.5, -0.5, 0], [0.5, -0.5, 0], [0, 0.5, 0]]), np.array([[0, 1, 2]]))
    return Scene((
        wall([0, 0, 3.0], [0, 0, -1], 4, 4, name="back"),
        SceneObject("box", Box((0.2, 0.2, 0.2)), MATTE_WHITE, make_T(np.eye(3), [0.5, 0, 1.5])),
        SceneObject("tri", tri, MATTE_WHITE, make_T(np.eye(3), [-0.5, 0, 2.0])),
        SceneObject("pane", Rectangle(0.3, 0.3), GLASS, make_T(np.eye(3), [0, 0.5, 1.0])),
    ))


def test_distances_objects_and_normals():
    sc = scene()
    ms = MitsubaScene(sc, "rgb")
    dirs = np.array([[0, 0, 1.0], [0.47, 0.03, 1.4], [-0.5, 0, 2.0], [0, 0.5, 1.0], [0, 0, -1.0]])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    h = ms.cast(np.zeros(3), dirs)
    names = [sc.objects[i].name if i >= 0 else None for i in h.obj]
    assert names == ["back", "box", "tri", "pane", None]
    assert h.t[0] == pytest.approx(3.0, abs=1e-5)
    assert h.p[1, 2] == pytest.approx(1.4, abs=1e-5)       # the box's front face
    np.testing.assert_allclose(h.n[0], [0, 0, -1], atol=1e-6)  # turned toward the viewer
    assert np.isinf(h.t[4]) and np.isnan(h.p[4]).all()


def test_glass_is_transparent_in_the_ir_only():
    sc = scene()
    d = np.array([[0, 0.5, 1.0]]) / np.sqrt(1.25)
    assert sc.objects[MitsubaScene(sc, "rgb").cast(np.zeros(3), d).obj[0]].name == "pane"
    assert sc.objects[MitsubaScene(sc, "nir").cast(np.zeros(3), d).obj[0]].name == "back"


def test_camera_rays(k1):
    rays, ok = camera_rays(k1.ir, 2)
    assert rays.shape == (4, 640 * 480, 3) and ok.all()
    np.testing.assert_allclose(np.linalg.norm(rays, axis=-1), 1, atol=1e-6)
    # the ray through pixel (cx, cy) is the optical axis
    c = k1.ir.rays(np.array([k1.ir.cx, k1.ir.cy]))
    np.testing.assert_allclose(c, [0, 0, 1], atol=1e-12)
    assert subpixel_offsets(2).tolist() == [[-0.25, -0.25], [0.25, -0.25], [-0.25, 0.25], [0.25, 0.25]]
    # interpolated sub-pixel rays agree with the exact lens model to far below a pixel
    grid = k1.ir.pixel_grid().reshape(-1, 2)
    for s, o in enumerate(subpixel_offsets(2)):
        exact = k1.ir.rays(grid + o)
        err_px = np.linalg.norm(exact - rays[s], axis=1) * k1.ir.fx  # angle (rad) × focal
        assert err_px.max() < 5e-3, f"sub-pixel rays {err_px.max():.2e} px off the lens model"


def test_subpixel_rays_on_the_device(k1):
    pixels = np.array([0, 1234, 640 * 480 - 1])
    d, ok = subpixel_rays_device(k1.rgb, pixels, 3)
    got = np.stack([d.x.numpy(), d.y.numpy(), d.z.numpy()], 1)
    grid = k1.rgb.pixel_grid().reshape(-1, 2)[pixels]
    exact = np.concatenate([k1.rgb.rays(grid + o) for o in subpixel_offsets(3)])
    np.testing.assert_allclose(got, exact, atol=2e-6)
    assert ok.shape == (9 * 3,) and ok.all()


@pytest.mark.parametrize("samples", [2, 3, 4])
def test_a_subpixel_ray_is_defined_where_the_centre_rays_around_it_are(samples):
    """A lens whose model folds inside the image (a third of the pixel centres have no ray): a
    sub-pixel ray's mask is whether the four centre rays of the cell it falls in are defined,
    cells clipped to the image."""
    from calib.camera import CameraModel
    cam = CameraModel(64, 48, 30.0, 30.0, 31.5, 23.5, [-0.6, 0.0, 0.0, 0.0, 0.0])
    defined = np.isfinite(cam.normalized_from_pixels(cam.pixel_grid())).all(-1)
    assert 0.5 < defined.mean() < 0.8
    pixels = np.arange(cam.width * cam.height)
    _, ok = subpixel_rays_device(cam, pixels, samples)
    expected = []
    for ox, oy in subpixel_offsets(samples):
        x0 = np.clip(np.floor(pixels % cam.width + ox).astype(int), 0, cam.width - 2)
        y0 = np.clip(np.floor(pixels // cam.width + oy).astype(int), 0, cam.height - 2)
        expected.append(defined[y0, x0] & defined[y0, x0 + 1] & defined[y0 + 1, x0] & defined[y0 + 1, x0 + 1])
    np.testing.assert_array_equal(ok, np.concatenate(expected))


def test_empty_scene():
    h = MitsubaScene(Scene(), "nir").cast(np.zeros(3), np.array([[0, 0, 1.0]]))
    assert h.obj[0] == -1


def test_no_rays_give_no_hits_and_the_scene_still_casts():
    # Dr.Jit aborts the process on a cast of no rays ("jit_var(r0): unknown variable!"): the
    # planner's prediction casts the projector's shadow rays of a sensor that sees nothing
    ms = MitsubaScene(scene(), "nir")
    for origin in (np.zeros(3), np.zeros((0, 3))):
        h = ms.cast(origin, np.zeros((0, 3)))
        assert h.t.shape == (0,) and h.p.shape == (0, 3) and h.n.shape == (0, 3) and h.obj.shape == (0,)
    assert ms.cast(np.zeros(3), np.array([[0.0, 0.0, 1.0]])).t[0] == pytest.approx(3.0, abs=1e-5)
