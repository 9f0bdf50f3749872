"""calib.calibration_files: Kinect calibration YAML, ROS camera_info, OpenCV FileStorage — exact
round trips, the real ROS layout, every malformed input named, atomic saves."""
import re

import cv2
import numpy as np
import pytest
import yaml

import calib.atomic
from calib.calibration_files import (
    load_kinect_calibration, load_opencv_camera, load_ros_camera_info, save_kinect_calibration,
    save_kinect_calibration_set, save_opencv_camera, save_ros_camera_info,
)
from calib.camera import CameraModel
from calib.errors import CalibrationFileError, OutputError, RigFileError
from calib.kinect import DepthModel
from calib.rig_yaml import kinect_to_dict
from calib.transforms import R_from_rotvec, make_T
from scenes.paper_rig import paper_kinect

# The top-level keys camera_calibration_parsers' parse_yml.cpp writes, in its order.
ROS_LAYOUT = ["image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
              "distortion_coefficients", "rectification_matrix", "projection_matrix"]


def _bits(x) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(x, dtype=np.float64)).view(np.uint64)


def assert_bit_exact(a, b, what):
    assert np.array_equal(_bits(a), _bits(b)), f"{what}: not bit-identical float64: {a!r} vs {b!r}"


def camera_values(c: CameraModel) -> np.ndarray:
    return np.r_[c.width, c.height, c.fx, c.fy, c.cx, c.cy, c.dist]


def assert_camera_exact(a: CameraModel, b: CameraModel, what):
    assert (a.width, a.height) == (b.width, b.height), what
    assert_bit_exact(camera_values(a), camera_values(b), what)


def assert_kinect_exact(a, b):
    assert_camera_exact(a.ir, b.ir, "ir")
    assert_camera_exact(a.rgb, b.rgb, "rgb")
    assert_bit_exact(a.T_rgb_ir, b.T_rgb_ir, "T_rgb_ir")
    for f in ("focal_px", "baseline_m", "doff", "reference_distance_m", "min_range_m", "max_range_m"):
        assert_bit_exact(getattr(a.depth, f), getattr(b.depth, f), f"depth.{f}")
    assert_bit_exact(a.depth.offset_px, b.depth.offset_px, "depth.offset_px")


@pytest.fixture(scope="module")
def k2():
    return paper_kinect("K2")


@pytest.fixture(scope="module")
def k_random():
    """Full-mantissa values everywhere, so that any loss of precision shows."""
    rng = np.random.default_rng(7)

    def cam(fx):
        return CameraModel(640, 480, fx + rng.uniform(-3, 3), fx + rng.uniform(-3, 3),
                           319.5 + rng.uniform(-8, 8), 239.5 + rng.uniform(-8, 8),
                           [rng.uniform(-0.2, 0.2), rng.uniform(-0.6, 0.6), rng.uniform(-2e-3, 2e-3),
                            rng.uniform(-2e-3, 2e-3), rng.uniform(-1, 1) * 1e-5])

    ir = cam(584.0)
    T = make_T(R_from_rotvec(rng.normal(size=3) * 1e-3), [-0.025 + rng.normal() * 1e-3, 1e-4, -3e-4])
    depth = DepthModel(focal_px=ir.fx, baseline_m=0.075 + rng.uniform(-1e-3, 1e-3),
                       doff=1090.0 + rng.uniform(-5, 5), offset_px=(5.0 + rng.uniform(-1, 1), 3.7))
    return paper_kinect("K2").with_(ir=ir, rgb=cam(525.0), T_rgb_ir=T, depth=depth)


# --- Kinect calibration YAML ------------------------------------------------------------------

@pytest.mark.parametrize("which", ["k2", "k_random"])
def test_kinect_calibration_round_trip_is_bit_exact(tmp_path, request, which):
    kinect = request.getfixturevalue(which)
    extra = {"rms_px": {"ir": np.float64(0.1234567891234), "rgb": 0.2},
             "std_ir": np.array([0.11, 0.12, 1 / 3]), "views_used": ("v003", "v017"),
             "n_rejected": np.int64(3), "mode": "all-views", "converged": True, "note": None}
    path = save_kinect_calibration(tmp_path / "sub" / "K2.yaml", kinect, name="K2",
                                   serial="A00362A08880047A", extra=extra)
    loaded, meta = load_kinect_calibration(path)
    assert_kinect_exact(loaded, kinect)
    assert kinect_to_dict(loaded) == kinect_to_dict(kinect)
    assert meta["name"] == "K2" and meta["serial"] == "A00362A08880047A"
    assert meta["extra"] == {"rms_px": {"ir": 0.1234567891234, "rgb": 0.2},
                             "std_ir": [0.11, 0.12, 1 / 3], "views_used": ["v003", "v017"],
                             "n_rejected": 3, "mode": "all-views", "converged": True, "note": None}
    # the (5, 4) offset is in the file, not a default
    assert yaml.safe_load(path.read_text())["kinect"]["depth"]["offset_px"] == list(kinect.depth.offset_px)


def test_kinect_calibration_without_meta(tmp_path, k2):
    path = save_kinect_calibration(tmp_path / "k.yaml", k2)
    data = yaml.safe_load(path.read_text())
    assert data["kinectnet_kinect_calibration"] == 1 and "extra" not in data
    loaded, meta = load_kinect_calibration(path)
    assert_kinect_exact(loaded, k2)
    assert meta == {"name": None, "serial": None, "extra": {}}


def test_kinect_calibration_save_rejects_bad_arguments(tmp_path, k2):
    with pytest.raises(TypeError, match="KinectModel"):
        save_kinect_calibration(tmp_path / "a.yaml", k2.ir)
    with pytest.raises(TypeError, match="name"):
        save_kinect_calibration(tmp_path / "a.yaml", k2, name=2)
    with pytest.raises(TypeError, match="keys must be strings"):
        save_kinect_calibration(tmp_path / "a.yaml", k2, extra={1: 2.0})
    with pytest.raises(TypeError, match=r"extra\.a\.b: .*found a object"):
        save_kinect_calibration(tmp_path / "a.yaml", k2, extra={"a": {"b": object()}})
    assert list(tmp_path.iterdir()) == []


# --- ROS camera_info --------------------------------------------------------------------------

@pytest.mark.parametrize("which", ["k2", "k_random"])
@pytest.mark.parametrize("cam", ["ir", "rgb"])
def test_ros_camera_info_round_trip_is_bit_exact(tmp_path, request, which, cam):
    camera = getattr(request.getfixturevalue(which), cam)
    path = save_ros_camera_info(tmp_path / f"{cam}.yaml", camera, f"K2_{cam}")
    loaded, name = load_ros_camera_info(path)
    assert_camera_exact(loaded, camera, cam)
    assert name == f"K2_{cam}"


def test_ros_camera_info_has_the_ros_layout(tmp_path, k2):
    path = save_ros_camera_info(tmp_path / "ir.yaml", k2.ir, "K2_ir")
    text = path.read_text()
    data = yaml.safe_load(text)
    assert list(data) == ROS_LAYOUT
    # a comment first (kinectnet's mark, calib.output_policy), then ROS's own layout
    assert text.startswith("# kinectnet camera_info (ROS camera_calibration_parsers format)\n"
                           "image_width: 640\nimage_height: 480\ncamera_name: K2_ir\n"
                           "camera_matrix:\n  rows: 3\n  cols: 3\n  data: [")
    assert data["distortion_model"] == "plumb_bob"
    shapes = {"camera_matrix": (3, 3), "distortion_coefficients": (1, 5),
              "rectification_matrix": (3, 3), "projection_matrix": (3, 4)}
    for key, (r, c) in shapes.items():
        assert list(data[key]) == ["rows", "cols", "data"], key
        assert (data[key]["rows"], data[key]["cols"]) == (r, c), key
        assert len(data[key]["data"]) == r * c, key
        assert re.search(rf"^{key}:\n  rows: {r}\n  cols: {c}\n  data: \[[^\n]*\]$", text, re.M), key
    K = np.array(data["camera_matrix"]["data"]).reshape(3, 3)
    assert_bit_exact(K, k2.ir.K, "K")
    assert_bit_exact(data["distortion_coefficients"]["data"], k2.ir.dist, "D")
    assert np.array_equal(np.array(data["rectification_matrix"]["data"]).reshape(3, 3), np.eye(3))
    P = np.array(data["projection_matrix"]["data"]).reshape(3, 4)
    assert np.array_equal(P[:, :3], k2.ir.K) and np.array_equal(P[:, 3], np.zeros(3))


# As ROS 1's camera_calibration tool writes it (format_mat: multi-line flow lists, "0." floats).
ROS1_CALIBRATOR_TEXT = """\
image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [ 580.46715,    0.     ,  315.27153,
            0.     ,  576.62721,  247.47257,
            0.     ,    0.     ,    1.     ]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.134462, -0.311908, 0.002304, 0.003083, 0.000000]
rectification_matrix:
  rows: 3
  cols: 3
  data: [ 1.,  0.,  0.,
          0.,  1.,  0.,
          0.,  0.,  1.]
projection_matrix:
  rows: 3
  cols: 4
  data: [ 587.73773,    0.     ,  316.77307,    0.     ,
            0.     ,  585.66626,  248.29638,    0.     ,
            0.     ,    0.     ,    1.     ,    0.     ]
"""

# As camera_calibration_parsers (yaml-cpp) writes it: integers for whole numbers.
ROS_YAMLCPP_TEXT = """\
image_width: 800
image_height: 600
camera_name: 00b09d0100990bb6
camera_matrix:
  rows: 3
  cols: 3
  data: [538.63, 0, 457.698, 0, 539.723, 297.003, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.30678, 0.0825017, 0.0028784, -0.00015829, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [538.63, 0, 457.698, 0, 0, 539.723, 297.003, 0, 0, 0, 1, 0]
"""


def test_loads_camera_info_written_by_ros_tools(tmp_path):
    p = tmp_path / "ros1.yaml"
    p.write_text(ROS1_CALIBRATOR_TEXT)
    cam, name = load_ros_camera_info(p)
    assert name == "narrow_stereo" and cam.size == (640, 480)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (580.46715, 576.62721, 315.27153, 247.47257)
    assert cam.dist.tolist() == [0.134462, -0.311908, 0.002304, 0.003083, 0.0]
    p = tmp_path / "ros2.yaml"
    p.write_text(ROS_YAMLCPP_TEXT)
    cam, name = load_ros_camera_info(p)
    assert name == "00b09d0100990bb6" and cam.size == (800, 600)
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (538.63, 539.723, 457.698, 297.003)
    assert cam.dist.tolist() == [-0.30678, 0.0825017, 0.0028784, -0.00015829, 0.0]


def test_ros_reader_follows_ros_defaults(tmp_path):
    p = tmp_path / "c.yaml"
    # camera_name is text to ROS even where YAML sees a number
    p.write_text(ROS_YAMLCPP_TEXT.replace("00b09d0100990bb6", "0123"))
    assert load_ros_camera_info(p)[1] == "0123"
    # no camera_name: "unknown"; no distortion_model: plumb_bob
    p.write_text(ROS_YAMLCPP_TEXT.replace("camera_name: 00b09d0100990bb6\n", "")
                 .replace("distortion_model: plumb_bob\n", ""))
    cam, name = load_ros_camera_info(p)
    assert name == "unknown" and cam.dist[0] == -0.30678
    # rational_polynomial with k4 = k5 = k6 = 0 is the same model
    p.write_text(ROS_YAMLCPP_TEXT.replace("plumb_bob", "rational_polynomial").replace(
        "cols: 5\n  data: [-0.30678, 0.0825017, 0.0028784, -0.00015829, 0]",
        "cols: 8\n  data: [-0.30678, 0.0825017, 0.0028784, -0.00015829, 0, 0, 0, 0]"))
    assert load_ros_camera_info(p)[0].dist.tolist() == [-0.30678, 0.0825017, 0.0028784, -0.00015829, 0.0]


def test_ros_camera_info_save_rejects_bad_arguments(tmp_path, k2):
    with pytest.raises(TypeError, match="CameraModel"):
        save_ros_camera_info(tmp_path / "a.yaml", k2, "K2")
    with pytest.raises(TypeError, match="camera_name"):
        save_ros_camera_info(tmp_path / "a.yaml", k2.ir, "")
    assert list(tmp_path.iterdir()) == []


# --- OpenCV FileStorage -----------------------------------------------------------------------

@pytest.mark.parametrize("which", ["k2", "k_random"])
@pytest.mark.parametrize("cam", ["ir", "rgb"])
def test_opencv_round_trip_is_bit_exact_and_cv2_reads_it(tmp_path, request, which, cam):
    camera = getattr(request.getfixturevalue(which), cam)
    path = save_opencv_camera(tmp_path / f"{cam}.yml", camera)
    assert_camera_exact(load_opencv_camera(path), camera, cam)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        assert fs.root().keys() == ("image_width", "image_height", "camera_matrix", "distortion_coefficients")
        assert fs.getNode("image_width").isInt() and int(fs.getNode("image_width").real()) == camera.width
        assert int(fs.getNode("image_height").real()) == camera.height
        assert_bit_exact(fs.getNode("camera_matrix").mat(), camera.K, "K via cv2")
        D = fs.getNode("distortion_coefficients").mat()
        assert D.shape == (1, 5)
        assert_bit_exact(D.ravel(), camera.dist, "D via cv2")
    finally:
        fs.release()


def test_loads_opencv_file_written_by_opencv_calibration_sample(tmp_path):
    """Old header, 5×1 distortion, extra keys (as OpenCV's calibration sample writes)."""
    p = tmp_path / "out_camera_data.yml"
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
    fs.write("calibration_time", "Mon Jan  1 00:00:00 2024")
    fs.write("nr_of_frames", 25)
    fs.write("image_width", 1280)
    fs.write("image_height", 720)
    fs.write("board_width", 9)
    K = np.array([[1000.5, 0.0, 640.25], [0.0, 1001.0, 360.75], [0.0, 0.0, 1.0]])
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", np.array([[0.1], [-0.2], [0.001], [0.002], [0.05]]))
    fs.write("avg_reprojection_error", 0.21)
    fs.release()
    cam = load_opencv_camera(p)
    assert cam.size == (1280, 720)
    assert_bit_exact(cam.K, K, "K")
    assert cam.dist.tolist() == [0.1, -0.2, 0.001, 0.002, 0.05]


# --- malformed inputs -------------------------------------------------------------------------

@pytest.fixture(scope="module")
def good_kinect_text(tmp_path_factory, k2):
    p = save_kinect_calibration(tmp_path_factory.mktemp("good") / "k.yaml", k2, name="K2")
    return p.read_text()


KINECT_BAD = [
    # (what, edit of the good text, expected key, expected words)
    ("not yaml", lambda t: t + "  : [\n", None, "not valid YAML at line"),
    ("empty", lambda t: "", None, "empty document"),
    ("no version", lambda t: t.replace("kinectnet_kinect_calibration: 1\n", ""),
     "kinectnet_kinect_calibration", "required key is missing"),
    ("version 2", lambda t: t.replace("kinectnet_kinect_calibration: 1", "kinectnet_kinect_calibration: 2"),
     "kinectnet_kinect_calibration", "expected schema version 1"),
    ("rig file", lambda t: "kinectnet_rig: 1\nreference: K0\nsensors: {}\n", "kinectnet_kinect_calibration",
     "this is a rig file"),
    ("fx string", lambda t: t.replace("fx_px: 597.7", "fx_px: '597.7'", 1), "kinect.ir.fx_px",
     "expected a number, found the string '597.7'"),
    ("negative fx", lambda t: t.replace("fx_px: 535.7", "fx_px: -535.7", 1), "kinect.rgb",
     "focal lengths must be positive"),
    ("4 distortion", lambda t: t.replace("[-0.1279, 0.7134, 0.0003, 0.0014, -1.2258]",
                                         "[-0.1279, 0.7134, 0.0003, 0.0014]"),
     "kinect.ir.distortion_k1_k2_p1_p2_k3", "expected a list of 5 numbers, found a list of 4"),
    ("offset", lambda t: t.replace("offset_px: [5.0, 4.0]", "offset_px: 5.0"), "kinect.depth.offset_px",
     "expected a list of 2 numbers, found the number 5.0"),
    ("no kinect", lambda t: t.split("kinect:\n")[0], "kinect", "required key is missing"),
    ("typo", lambda t: t.replace("serial:", "serail:"), "serail", "did you mean 'serial'?"),
    ("extra list", lambda t: t + "extra: [1, 2]\n", "extra",
     "expected a mapping (free-form report), found a list of 2"),
    ("name number", lambda t: t.replace("name: K2", "name: 2"), "name",
     "expected a string or null, found the integer 2"),
    ("duplicate", lambda t: t.replace("name: K2\n", "name: K2\nname: K3\n"), "name", "duplicate key"),
    ("bad rotation", lambda t: t.replace("- [0.0, 0.0, 0.0, 1.0]", "- [0.0, 0.0, 0.5, 1.0]"),
     "kinect.T_rgb_ir.matrix", "expected a rigid transform"),
]


@pytest.mark.parametrize("what, edit, key, words", KINECT_BAD, ids=[c[0] for c in KINECT_BAD])
def test_malformed_kinect_calibration_is_named(tmp_path, good_kinect_text, what, edit, key, words):
    p = tmp_path / "bad.yaml"
    p.write_text(edit(good_kinect_text))
    with pytest.raises(CalibrationFileError) as e:
        load_kinect_calibration(p)
    msg = str(e.value)
    assert isinstance(e.value, RigFileError)
    assert msg.startswith(str(p)), msg
    if key:
        assert f": {key}: " in msg, msg
    assert words in msg, msg


ROS_BAD = [
    ("missing K", lambda t: t.replace("camera_matrix:\n  rows: 3\n  cols: 3\n  data: [538.63, 0, 457.698, 0, 539.723, "
                                      "297.003, 0, 0, 1]\n", ""),
     "camera_matrix", "required key is missing"),
    ("K rows", lambda t: t.replace("camera_matrix:\n  rows: 3", "camera_matrix:\n  rows: 2"), "camera_matrix",
     "expected rows: 3, cols: 3, found rows: 2, cols: 3"),
    ("K short", lambda t: t.replace("297.003, 0, 0, 1]", "297.003, 0, 0]", 1), "camera_matrix.data",
     "expected a list of 9 numbers, found a list of 8"),
    ("skew", lambda t: t.replace("[538.63, 0, 457.698", "[538.63, 0.5, 457.698", 1), "camera_matrix", "zero skew"),
    ("fisheye", lambda t: t.replace("plumb_bob", "equidistant"), "distortion_model",
     "expected one of plumb_bob, rational_polynomial"),
    ("D 3", lambda t: t.replace("cols: 5\n  data: [-0.30678, 0.0825017, 0.0028784, -0.00015829, 0]",
                                "cols: 3\n  data: [-0.30678, 0.0825017, 0.0028784]"),
     "distortion_coefficients.data", "expected 4 or 5 or 8 or 12 or 14 distortion coefficients"),
    ("D k4", lambda t: t.replace("cols: 5\n  data: [-0.30678, 0.0825017, 0.0028784, -0.00015829, 0]",
                                 "cols: 8\n  data: [-0.30678, 0.0825017, 0.0028784, -0.00015829, 0, 0.1, 0, 0]"),
     "distortion_coefficients.data", "to be zero"),
    ("D count", lambda t: t.replace("cols: 5\n  data: [-0.30678", "cols: 4\n  data: [-0.30678"),
     "distortion_coefficients.data", "expected a list of 4 numbers, found a list of 5"),
    ("width text", lambda t: t.replace("image_width: 800", "image_width: wide"), "image_width",
     "expected an integer, found the string 'wide'"),
    ("typo", lambda t: t.replace("distortion_coefficients:", "distortion_coefficents:"), "distortion_coefficents",
     "did you mean 'distortion_coefficients'?"),
    ("P shape", lambda t: t.replace("projection_matrix:\n  rows: 3\n  cols: 4",
                                    "projection_matrix:\n  rows: 3\n  cols: 3"),
     "projection_matrix", "expected rows: 3, cols: 4"),
    ("zero width", lambda t: t.replace("image_width: 800", "image_width: 0"), "camera_matrix",
     "camera width must be a positive integer, found 0"),
    ("list", lambda t: "- 1\n- 2\n", None, "expected a mapping"),
]


@pytest.mark.parametrize("what, edit, key, words", ROS_BAD, ids=[c[0] for c in ROS_BAD])
def test_malformed_ros_camera_info_is_named(tmp_path, what, edit, key, words):
    p = tmp_path / "bad.yaml"
    p.write_text(edit(ROS_YAMLCPP_TEXT))
    with pytest.raises(CalibrationFileError) as e:
        load_ros_camera_info(p)
    msg = str(e.value)
    assert msg.startswith(str(p)), msg
    if key:
        assert f": {key}: " in msg, msg
    assert words in msg, msg


def test_kinect_file_given_to_ros_reader_and_back(tmp_path, k2):
    k = save_kinect_calibration(tmp_path / "k.yaml", k2)
    with pytest.raises(CalibrationFileError, match="found a Kinect calibration file"):
        load_ros_camera_info(k)
    r = save_ros_camera_info(tmp_path / "r.yaml", k2.ir, "ir")
    with pytest.raises(CalibrationFileError, match="looks like a ROS camera_info file"):
        load_kinect_calibration(r)
    with pytest.raises(CalibrationFileError, match=r"camera_matrix: expected an !!opencv-matrix .*ROS camera_info"):
        load_opencv_camera(r)


def _write_cv(p, width=640, K=np.eye(3) * [500.0, 500.0, 1.0] + [[0, 0, 320], [0, 0, 240], [0, 0, 0]],
              D=np.zeros((1, 5)), skip=()):
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
    if "image_width" not in skip:
        fs.write("image_width", width)
    fs.write("image_height", 480)
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", D)
    fs.release()


OPENCV_BAD = [
    ("no width", dict(skip=("image_width",)), "image_width", "required key is missing"),
    ("real width", dict(width=640.5), "image_width", "expected an integer, found the real number 640.5"),
    ("text width", dict(width="wide"), "image_width", "expected an integer, found the string 'wide'"),
    ("K 2x2", dict(K=np.eye(2)), "camera_matrix", "expected a 3×3 matrix, found shape (2, 2)"),
    ("K skew", dict(K=np.array([[500.0, 1.0, 320.0], [0, 500.0, 240.0], [0, 0, 1.0]])), "camera_matrix", "zero skew"),
    ("K nan", dict(K=np.array([[np.nan, 0, 320.0], [0, 500.0, 240.0], [0, 0, 1.0]])), "camera_matrix",
     "expected finite numbers"),
    ("D 7", dict(D=np.zeros((1, 7))), "distortion_coefficients", "found 7"),
    ("D 2x5", dict(D=np.zeros((2, 5))), "distortion_coefficients", "found shape (2, 5)"),
    ("D k4", dict(D=np.array([[0.1, 0, 0, 0, 0, 0.2, 0, 0]])), "distortion_coefficients", "to be zero"),
]


@pytest.mark.parametrize("what, kwargs, key, words", OPENCV_BAD, ids=[c[0] for c in OPENCV_BAD])
def test_malformed_opencv_camera_is_named(tmp_path, what, kwargs, key, words):
    p = tmp_path / "bad.yml"
    _write_cv(p, **kwargs)
    with pytest.raises(CalibrationFileError) as e:
        load_opencv_camera(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}: {key}: "), msg
    assert words in msg, msg


def test_opencv_matrix_with_wrong_data_count_is_named(tmp_path):
    p = tmp_path / "bad.yml"
    p.write_text("%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\n"
                 "camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1., 0., 2. ]\n")
    with pytest.raises(CalibrationFileError,
                       match=re.escape(f"{p}: camera_matrix.data: expected rows × cols = 9 numbers, found 3")):
        load_opencv_camera(p)


@pytest.mark.parametrize("text, words", [
    ("", "the file is empty"),
    ("just some words: [1, 2\n", "line 1: "),
    ("%YAML:1.0\n---\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   data: [ 1., 0.,", "line "),
])
def test_opencv_reader_rejects_text_that_is_not_filestorage(tmp_path, text, words):
    p = tmp_path / "bad.yml"
    p.write_text(text)
    with pytest.raises(CalibrationFileError,
                       match=re.escape(f"{p}: not a valid OpenCV FileStorage file: {words}")):
        load_opencv_camera(p)


@pytest.mark.parametrize("loader, what", [(load_kinect_calibration, "Kinect calibration"),
                                          (load_ros_camera_info, "ROS camera_info"),
                                          (load_opencv_camera, "OpenCV FileStorage")])
def test_missing_file_or_folder_says_so(tmp_path, loader, what):
    with pytest.raises(CalibrationFileError, match=re.escape(f"{tmp_path / 'nope.yaml'}: no such {what} file")):
        loader(tmp_path / "nope.yaml")
    with pytest.raises(CalibrationFileError, match=f"is a folder, expected a {what} file"):
        loader(tmp_path)


def test_non_utf8_yaml_is_named(tmp_path):
    p = tmp_path / "latin1.yaml"
    p.write_bytes(b"camera_name: caf\xe9\n")
    with pytest.raises(CalibrationFileError, match="expected UTF-8 YAML text, found undecodable bytes at byte 16"):
        load_ros_camera_info(p)


# --- atomic saves -----------------------------------------------------------------------------

SAVERS = {
    "kinect": lambda p, k: save_kinect_calibration(p, k, name="K2"),
    "ros": lambda p, k: save_ros_camera_info(p, k.ir, "K2_ir"),
    "opencv": lambda p, k: save_opencv_camera(p, k.ir),
}


@pytest.mark.parametrize("saver", list(SAVERS))
def test_interrupted_save_leaves_existing_file_intact(tmp_path, monkeypatch, k2, k_random, saver):
    path = tmp_path / "calib.yaml"
    SAVERS[saver](path, k2)
    before = path.read_bytes()

    def failing_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(calib.atomic.os, "replace", failing_replace)
    with pytest.raises(OutputError, match="the existing file, if any, is unchanged"):
        SAVERS[saver](path, k_random)
    monkeypatch.undo()

    def interrupted_fsync(fd):
        raise KeyboardInterrupt

    monkeypatch.setattr(calib.atomic.os, "fsync", interrupted_fsync)
    with pytest.raises(KeyboardInterrupt):
        SAVERS[saver](path, k_random)
    monkeypatch.undo()

    assert path.read_bytes() == before
    assert [f.name for f in tmp_path.iterdir()] == ["calib.yaml"]  # no temporary file left


# --- a whole set ------------------------------------------------------------------------------

def test_calibration_set_writes_every_file_and_each_loads(tmp_path, k_random):
    paths = save_kinect_calibration_set(tmp_path / "out", k_random, "K2", serial="S1", extra={"rms_px": 0.1})
    names = {k: p.name for k, p in paths.items()}
    assert names == {"kinect": "K2.yaml", "ir_ros": "K2_ir.yaml", "rgb_ros": "K2_rgb.yaml",
                     "ir_opencv": "K2_ir_opencv.yml", "rgb_opencv": "K2_rgb_opencv.yml"}
    assert sorted(f.name for f in (tmp_path / "out").iterdir()) == sorted(names.values())
    kinect, meta = load_kinect_calibration(paths["kinect"])
    assert_kinect_exact(kinect, k_random)
    assert meta == {"name": "K2", "serial": "S1", "extra": {"rms_px": 0.1}}
    for cam in ("ir", "rgb"):
        loaded, name = load_ros_camera_info(paths[f"{cam}_ros"])
        assert name == f"K2_{cam}"
        assert_camera_exact(loaded, getattr(k_random, cam), f"{cam} ROS")
        assert_camera_exact(load_opencv_camera(paths[f"{cam}_opencv"]), getattr(k_random, cam), f"{cam} OpenCV")


@pytest.mark.parametrize("name, kind", [("", ValueError), ("a/b", ValueError), ("..", ValueError),
                                        (" K2", ValueError), (3, TypeError)])
def test_calibration_set_bad_name_writes_nothing(tmp_path, k2, name, kind):
    with pytest.raises(kind, match="name"):
        save_kinect_calibration_set(tmp_path / "out", k2, name)
    assert not (tmp_path / "out").exists()


def test_calibration_set_bad_input_writes_nothing(tmp_path, k2):
    with pytest.raises(TypeError, match="KinectModel"):
        save_kinect_calibration_set(tmp_path / "out", k2.ir, "K2")
    with pytest.raises(TypeError, match="extra"):
        save_kinect_calibration_set(tmp_path / "out", k2, "K2", extra={"a": object()})
    assert not (tmp_path / "out").exists()
