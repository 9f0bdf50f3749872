"""calib.camera.CameraModel: projection, distortion and its inverse, rays, conventions."""
import cv2
import numpy as np
import pytest

from calib.camera import CameraModel
from calib.errors import ModelError

KINECT_DIST = [-0.12, 0.58, 0.0011, 0.0037, -0.87]
PROJECT_TOL_PX = 1e-9       # our projection vs cv2.projectPoints
INVERT_TOL = 1e-10          # distort(undistort(x)) − x, normalised units
CV2_UNDISTORT_TOL = 1e-6    # ours vs cv2.undistortPoints (iterated to convergence), normalised units


@pytest.fixture
def cam():
    return CameraModel(640, 480, 584.2, 582.6, 326.7, 233.5, KINECT_DIST)


def points_in_view(cam, rng, n=500):
    """Random camera-frame points (n, 3) whose pinhole projection lies inside the image."""
    uv = rng.uniform([-0.5, -0.5], [cam.width - 0.5, cam.height - 0.5], (n, 2))
    z = rng.uniform(0.5, 4.0, n)
    return cam.without_distortion().backproject(uv, z)


def test_project_matches_cv2(cam):
    rng = np.random.default_rng(7)
    p = points_in_view(cam, rng)
    ours = cam.project(p)
    ref, _ = cv2.projectPoints(p.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cam.K, cam.dist)
    err = np.abs(ours - ref.reshape(-1, 2)).max()
    assert err < PROJECT_TOL_PX, f"projection differs from cv2.projectPoints by {err:.2e} px > {PROJECT_TOL_PX} px"
    assert cam.has_distortion
    # distortion is not a no-op here: the test would catch a model that ignores it
    assert np.abs(ours - cam.project(p, distort=False)).max() > 1.0


def test_project_behind_camera_is_nan(cam):
    uv = cam.project(np.array([[0.1, 0.2, -1.0], [0.0, 0.0, 0.0], [0.1, 0.1, 1.0]]))
    assert np.all(np.isnan(uv[:2])) and np.all(np.isfinite(uv[2]))


def test_pixel_centre_convention(cam):
    for z in (0.5, 2.0):
        uv = cam.project(np.array([0.0, 0.0, z]))
        assert np.allclose(uv, [cam.cx, cam.cy], atol=1e-12), "a point on the optical axis projects to (cx, cy)"
    grid = cam.pixel_grid()
    assert grid.shape == (480, 640, 2)
    assert np.array_equal(grid[0, 0], [0.0, 0.0]) and np.array_equal(grid[479, 639], [639.0, 479.0]), \
        "pixel (column i, row j) has its centre at (u, v) = (i, j)"


def test_undistort_inverts_distort_over_image(cam):
    # every pixel of the image, distorted normalised coordinates
    xy_d = cam.normalized_from_pixels(cam.pixel_grid().reshape(-1, 2), undistort=False)
    xy = cam.undistort_normalized(xy_d)
    assert np.all(np.isfinite(xy)), "undistortion converges everywhere inside the image"
    err = np.abs(cam.distort_normalized(xy) - xy_d).max()
    assert err < INVERT_TOL, f"distort(undistort(x)) − x = {err:.2e} > {INVERT_TOL} over the image"
    # and the other way, starting from undistorted points
    rng = np.random.default_rng(3)
    xy0 = cam.normalized_from_pixels(rng.uniform([0, 0], [639, 479], (1000, 2)), undistort=False) * 0.9
    err2 = np.abs(cam.undistort_normalized(cam.distort_normalized(xy0)) - xy0).max()
    assert err2 < INVERT_TOL, f"undistort(distort(x)) − x = {err2:.2e} > {INVERT_TOL}"


def test_undistort_matches_cv2(cam):
    uv = cam.pixel_grid()[::8, ::8].reshape(-1, 2)
    ours = cam.normalized_from_pixels(uv)
    # cv2's default is 5 fixed iterations, far from converged in the corners: iterate to the end
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 1000, 1e-15)
    src = uv.reshape(-1, 1, 2)
    if hasattr(cv2, "undistortPointsIter"):  # OpenCV 4.x
        ref = cv2.undistortPointsIter(src, cam.K, cam.dist, np.eye(3), np.eye(3), crit)
    else:  # OpenCV 5: undistortPoints takes the criteria
        ref = cv2.undistortPoints(src, cam.K, cam.dist, R=np.eye(3), P=np.eye(3), criteria=crit)
    ref = ref.reshape(-1, 2)
    err = np.abs(ours - ref).max()
    assert err < CV2_UNDISTORT_TOL, f"ours vs cv2.undistortPoints: {err:.2e} > {CV2_UNDISTORT_TOL}"


def test_no_distortion_is_identity():
    cam = CameraModel(640, 480, 580.0, 580.0, 319.5, 239.5)
    xy = np.array([[0.1, -0.2], [0.3, 0.25]])
    assert not cam.has_distortion
    assert np.array_equal(cam.undistort_normalized(xy), xy)
    assert np.array_equal(cam.distort_normalized(xy), xy)


def test_rays_and_backproject_round_trip(cam):
    rng = np.random.default_rng(11)
    p = points_in_view(cam, rng)
    uv = cam.project(p)
    back = cam.backproject(uv, p[:, 2])
    err = np.abs(back - p).max()
    assert err < 1e-9, f"project → backproject returns the point within 1e-9 m (got {err:.2e} m)"
    d = cam.rays(uv)
    assert np.allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-12), "unit rays"
    cos = np.sum(d * p / np.linalg.norm(p, axis=-1, keepdims=True), axis=-1)
    assert np.all(cos > 1 - 1e-15), "each ray points at its 3-D point"
    d1 = cam.rays(uv, normalize=False)
    assert np.allclose(d1[:, 2], 1.0, atol=0), "unnormalised rays have z = 1"


def test_contains(cam):
    uv = np.array([[-0.5, -0.5], [639.5, 479.5], [-0.51, 10], [10, 479.51], [np.nan, 3.0], [320, 240]])
    assert cam.contains(uv).tolist() == [True, True, False, False, False, True], \
        "image spans [−0.5, W − 0.5] × [−0.5, H − 0.5]; NaN is outside"
    assert cam.contains(np.array([[5.0, 240.0]]), margin_px=10).tolist() == [False]
    assert cam.contains(np.array([[10.0, 240.0]]), margin_px=10).tolist() == [True]


def test_K_from_K_and_scaled(cam):
    assert np.array_equal(cam.K, [[584.2, 0, 326.7], [0, 582.6, 233.5], [0, 0, 1]])
    assert CameraModel.from_K(cam.K, 640, 480, cam.dist) == cam
    half = cam.scaled(0.5)
    assert half.size == (320, 240)
    # the same 3-D point lands at half the pixel coordinates (pixel-centre corrected)
    p = np.array([0.3, -0.2, 2.0])
    uv, uv_h = cam.project(p), half.project(p)
    assert np.allclose((uv + 0.5) * 0.5 - 0.5, uv_h, atol=1e-9)


@pytest.mark.parametrize("kwargs", [
    dict(fx=-584.2), dict(fy=0.0), dict(width=0), dict(height=480.5), dict(cx=np.nan),
    dict(dist=[0.1, 0.2, 0.0, 0.0]), dict(dist=[0.1, np.inf, 0, 0, 0]),
])
def test_bad_input_raises_model_error(kwargs):
    args = dict(width=640, height=480, fx=584.2, fy=582.6, cx=326.7, cy=233.5, dist=KINECT_DIST)
    args.update(kwargs)
    with pytest.raises(ModelError):
        CameraModel(**args)
