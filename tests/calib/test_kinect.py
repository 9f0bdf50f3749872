"""calib.kinect: the PS1080 depth model, the (5, 4) px depth offset, KinectModel checks."""
import numpy as np
import pytest

from calib.camera import CameraModel
from calib.errors import ModelError
from calib.kinect import RAW_INVALID, DepthModel, KinectModel, shift_image
from calib.transforms import make_T

QUANT_REL_TOL = 0.01  # quantisation step vs z²/(8·f·b), relative


@pytest.fixture
def depth():
    return DepthModel(focal_px=584.2, baseline_m=0.075, doff=1090.0, min_range_m=0.5, max_range_m=4.0)


@pytest.fixture
def kinect(depth):
    ir = CameraModel(640, 480, 584.2, 582.6, 326.7, 233.5, [-0.12, 0.58, 0.0011, 0.0037, -0.87])
    rgb = CameraModel(640, 480, 522.1, 521.4, 318.2, 261.9, [0.21, -0.52, 0.0008, -0.0012, 0.41])
    return KinectModel(ir, rgb, make_T(np.eye(3), [-0.025, 0.0, 0.0]), depth)


def test_raw_z_raw_exact_over_valid_range(depth):
    lo, hi = depth.raw_range()
    assert 0 <= lo < hi <= 2046
    raw = np.arange(lo, hi + 1, dtype=np.uint16)
    z = depth.z_from_raw(raw)
    assert np.all((z >= depth.min_range_m) & (z <= depth.max_range_m)), "valid raw values lie in the working range"
    assert np.all(np.diff(z) > 0), "depth grows with raw"
    back = depth.raw_from_z(z)
    assert back.dtype == np.uint16
    assert np.array_equal(back, raw), "raw → z → raw gives back every valid raw value exactly"


def test_z_raw_z_within_half_step(depth):
    z = np.linspace(0.55, 3.95, 2001)
    z_back = depth.z_from_raw(depth.raw_from_z(z))
    half = 0.5 * depth.quantization_step_m(z) * 1.01
    err = np.abs(z_back - z)
    assert np.all(err <= half), f"z → raw → z within half a quantisation step (worst {err.max() * 1e3:.2f} mm)"


def test_known_raw_value(depth):
    # z = f·b / d with d = (doff − raw) / 8: raw 800 → d = 36.25 px → z = 43.815 / 36.25 m
    assert abs(float(depth.z_from_raw(800)) - 584.2 * 0.075 / 36.25) < 1e-12
    assert abs(float(depth.disparity_from_raw(800)) - 36.25) < 1e-12
    assert int(depth.raw_from_disparity(36.25)) == 800


@pytest.mark.parametrize("z", [1.0, 2.0, 3.0, 3.9])
def test_quantization_step(depth, z):
    approx = z * z / (8 * depth.focal_px * depth.baseline_m)
    step = float(depth.quantization_step_m(z))
    assert abs(step / approx - 1) < QUANT_REL_TOL, \
        f"quantization_step_m({z}) = {step:.5f} m vs z²/(8fb) = {approx:.5f} m, beyond {QUANT_REL_TOL:.0%}"
    # the real spacing of raw levels around z (central difference)
    r = int(depth.raw_from_z(z))
    spacing = float(depth.z_from_raw(r + 1) - depth.z_from_raw(r - 1)) / 2
    assert abs(spacing / approx - 1) < QUANT_REL_TOL, \
        f"raw level spacing at {z} m = {spacing:.5f} m vs z²/(8fb) = {approx:.5f} m, beyond {QUANT_REL_TOL:.0%}"


def test_invalid_depth_is_2047(depth):
    z = np.array([0.3, 0.49, 4.2, 20.0, 0.0, -1.0, np.nan, np.inf, 2.0])
    raw = depth.raw_from_z(z)
    assert raw.tolist()[:-1] == [RAW_INVALID] * 8, "out of range, zero, negative, NaN and inf give 2047"
    assert raw[-1] < RAW_INVALID
    assert int(depth.raw_from_disparity(np.nan)) == RAW_INVALID


def test_z_from_raw_nan_for_no_data(depth):
    raw = np.array([[RAW_INVALID, 700], [900, RAW_INVALID]], dtype=np.uint16)
    z = depth.z_from_raw(raw)
    assert z.dtype == np.float64 and z.shape == (2, 2)
    assert np.isnan(z[0, 0]) and np.isnan(z[1, 1]), "2047 reads as NaN, never as a depth"
    assert np.all(np.isfinite([z[0, 1], z[1, 0]]))
    assert np.isnan(depth.disparity_from_raw(RAW_INVALID))


def test_depth_offset_direction_pins_eq2(kinect):
    """Paper Eq. 2: depth(x, y) = depth_o(x − 5, y − 4). A surface point seen at IR pixel (x, y)
    appears in the sensor's raw output at (x − 5, y − 4)."""
    x, y, value = 100, 50, 800
    ir_aligned = np.full((480, 640), RAW_INVALID, dtype=np.uint16)
    ir_aligned[y, x] = value
    out = kinect.apply_depth_offset(ir_aligned)
    assert out.dtype == np.uint16
    ys, xs = np.nonzero(out != RAW_INVALID)
    assert (xs.tolist(), ys.tolist()) == ([x - 5], [y - 4]), \
        f"bright pixel at IR ({x}, {y}) must appear in the sensor output at ({x - 5}, {y - 4})"
    assert out[y - 4, x - 5] == value
    back = kinect.undo_depth_offset(out)
    assert np.array_equal(back, ir_aligned), "undo_depth_offset brings it back to IR (x, y)"


def test_depth_offset_round_trip_and_border(kinect):
    rng = np.random.default_rng(5)
    img = rng.integers(400, 1000, (480, 640)).astype(np.uint16)
    back = kinect.undo_depth_offset(kinect.apply_depth_offset(img))
    assert np.array_equal(back[4:, 5:], img[4:, 5:]), "interior survives apply → undo"
    assert np.all(back[:4, :] == RAW_INVALID) and np.all(back[:, :5] == RAW_INVALID), \
        "pixels with no source are 2047 (no data), not zero"


def test_shift_image_definition():
    img = np.arange(12).reshape(3, 4)
    out = shift_image(img, 1, -1, -1)  # out(x, y) = img(x − 1, y + 1)
    assert out.tolist() == [[-1, 4, 5, 6], [-1, 8, 9, 10], [-1, -1, -1, -1]]


def test_kinect_extrinsics(kinect):
    assert np.allclose(kinect.T_ir_rgb @ kinect.T_rgb_ir, np.eye(4), atol=1e-15), "T_ir_rgb inverts T_rgb_ir"
    assert np.allclose(kinect.T_ir_rgb[:3, 3], [0.025, 0, 0], atol=1e-15), "RGB camera 2.5 cm along IR +x"
    assert np.allclose(kinect.T_ir_projector[:3, 3], [0.075, 0, 0], atol=1e-15), "projector at +baseline along x"


@pytest.mark.parametrize("T", [
    make_T(np.eye(3) * 1.05, [-0.025, 0, 0]),               # scaled
    make_T(np.diag([1.0, -1.0, 1.0]), [-0.025, 0, 0]),      # reflection
    np.eye(3),                                              # wrong shape
    np.vstack([make_T(np.eye(3), [0, 0, 0])[:3], [0.1, 0, 0, 1]]),  # bad last row
])
def test_kinect_rejects_non_rigid_T_rgb_ir(kinect, T):
    with pytest.raises(ModelError, match="T_rgb_ir"):
        KinectModel(kinect.ir, kinect.rgb, T, kinect.depth)


@pytest.mark.parametrize("kwargs", [
    dict(focal_px=0.0), dict(baseline_m=-0.075), dict(min_range_m=0.0), dict(min_range_m=4.0, max_range_m=3.0),
    dict(min_range_m=0.01),  # would need raw < 0 with doff 1090
])
def test_depth_model_rejects_bad_values(kwargs):
    with pytest.raises(ModelError):
        DepthModel(**kwargs)
