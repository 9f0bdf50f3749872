"""calib.rig_yaml: rig files — exact round trips, every malformed input named, atomic saves."""
import copy
import os
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from calib.camera import CameraModel
from calib.errors import OutputError, RigFileError
from calib.kinect import KinectModel
from calib.rig import Rig
from calib.rig_yaml import (
    camera_from_dict, camera_to_dict, kinect_from_dict, kinect_to_dict, load_rig, rig_from_dict,
    rig_to_dict, save_rig, transform_from_dict, transform_to_dict,
)
from calib.transforms import R_from_rotvec, make_T, pose_error
from tests.calib.conftest import random_covariance

DOCS = Path(__file__).resolve().parents[2] / "docs" / "rig-yaml.md"
QUATERNION_FORM_TOL = 1e-15  # quaternion-form round trip of a transform entry (m, dimensionless)


def _bits(x) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(x, dtype=np.float64)).view(np.uint64)


def assert_bit_exact(a, b, what):
    assert np.array_equal(_bits(a), _bits(b)), f"{what}: not bit-identical float64: {a!r} vs {b!r}"


def assert_rigs_bit_exact(a: Rig, b: Rig):
    assert (a.name, a.reference, a.names) == (b.name, b.reference, b.names)
    assert_bit_exact(a.T_world_ref, b.T_world_ref, "T_world_ref")
    for sa, sb in zip(a.sensors, b.sensors):
        assert sa.serial == sb.serial
        assert_bit_exact(sa.T_ref_sensor, sb.T_ref_sensor, f"{sa.name} T_ref_sensor")
        ka, kb = sa.kinect, sb.kinect
        assert_bit_exact(ka.T_rgb_ir, kb.T_rgb_ir, f"{sa.name} T_rgb_ir")
        for cam in ("ir", "rgb"):
            ca, cb = getattr(ka, cam), getattr(kb, cam)
            assert (ca.width, ca.height) == (cb.width, cb.height)
            assert_bit_exact([ca.fx, ca.fy, ca.cx, ca.cy], [cb.fx, cb.fy, cb.cx, cb.cy], f"{sa.name} {cam} K")
            assert_bit_exact(ca.dist, cb.dist, f"{sa.name} {cam} distortion")
        da, db = ka.depth, kb.depth
        assert_bit_exact([da.focal_px, da.baseline_m, da.doff, da.reference_distance_m, da.min_range_m,
                          da.max_range_m, *da.offset_px],
                         [db.focal_px, db.baseline_m, db.doff, db.reference_distance_m, db.min_range_m,
                          db.max_range_m, *db.offset_px], f"{sa.name} depth")


# --- round trips ----------------------------------------------------------------------------

def test_round_trip_bit_exact(rig, tmp_path):
    path = save_rig(rig, tmp_path / "rig.yaml")
    text = path.read_text()
    assert text.splitlines()[1] == "kinectnet_rig: 1"
    back = load_rig(path)
    assert_rigs_bit_exact(rig, back)
    # and again: saving what was loaded gives the same text
    save_rig(back, tmp_path / "again.yaml")
    assert (tmp_path / "again.yaml").read_text() == text


def test_round_trip_keeps_sensor_order(rig, tmp_path):
    reordered = Rig(tuple(reversed(rig.sensors)), rig.reference, rig.T_world_ref, rig.name)
    back = load_rig(save_rig(reordered, tmp_path / "r.yaml"))
    assert back.names == ["K2", "K1", "K0"], "file order is the rig's order"


def test_round_trip_negative_zero_and_tiny(tmp_path):
    cam = CameraModel(640, 480, 580.0, 580.0, 319.5, 239.5, [-0.0, 5e-324, 1e-300, 0.1 + 0.2, -1e-17])
    kin = KinectModel(cam, cam)
    back = kinect_from_dict(yaml.safe_load(yaml.safe_dump(kinect_to_dict(kin))))
    assert_bit_exact(back.ir.dist, cam.dist, "distortion with -0.0, subnormal, 1e-300")


def test_quaternion_form_round_trip(rig, tmp_path):
    path = save_rig(rig, tmp_path / "q.yaml", transform_form="quaternion")
    assert "quaternion_wxyz" in path.read_text() and "matrix" not in path.read_text()
    back = load_rig(path)
    for s in rig:
        dt, _ = pose_error(back.sensor(s.name).T_ref_sensor, s.T_ref_sensor)
        err = np.abs(back.sensor(s.name).T_ref_sensor - s.T_ref_sensor).max()
        assert err < QUATERNION_FORM_TOL * 4, \
            f"{s.name}: quaternion form round trip {err:.1e} > {4 * QUATERNION_FORM_TOL}"
        assert dt == 0.0, "translation is written verbatim"


def test_transform_dict_forms():
    T = make_T(R_from_rotvec([0.0, 0.0, np.pi / 2]), [1.0, 2.0, 3.0])
    q = transform_to_dict(T, "quaternion")
    c = np.cos(np.pi / 4)
    assert np.allclose(q["quaternion_wxyz"], [c, 0, 0, c], atol=1e-15), "quaternions are written (w, x, y, z)"
    assert q["translation_m"] == [1.0, 2.0, 3.0]
    assert np.allclose(transform_from_dict(q), T, atol=1e-15)
    m = transform_to_dict(T)
    assert_bit_exact(transform_from_dict(m), T, "matrix form")
    # hand-typed four-digit quaternion is accepted and normalised
    T4 = transform_from_dict({"translation_m": [0, 0, 0], "quaternion_wxyz": [0.7071, 0, 0, 0.7071]})
    assert np.allclose(T4[:3, :3], T[:3, :3], atol=1e-12)
    with pytest.raises(ValueError):
        transform_to_dict(T, "euler")


def test_camera_dict_keys():
    cam = CameraModel(640, 480, 584.2, 582.6, 326.7, 233.5, [-0.12, 0.58, 0.0011, 0.0037, -0.87])
    d = camera_to_dict(cam)
    assert list(d) == ["width", "height", "fx_px", "fy_px", "cx_px", "cy_px", "distortion_k1_k2_p1_p2_k3"]
    assert camera_from_dict(d) == cam


def test_depth_defaults_to_ir_focal(rig):
    d = rig_to_dict(rig)
    del d["sensors"]["K2"]["depth"]
    d["sensors"]["K0"]["depth"] = {"offset_px": [4.0, 3.0]}
    back = rig_from_dict(d)
    assert back.kinect("K2").depth.focal_px == rig.kinect("K2").ir.fx, "omitted depth: focal_px = IR fx"
    assert back.kinect("K2").depth.offset_px == (5.0, 4.0)
    assert back.kinect("K0").depth.focal_px == rig.kinect("K0").ir.fx, "partial depth: focal_px = IR fx"
    assert back.kinect("K0").depth.offset_px == (4.0, 3.0)


def test_reference_may_omit_T_ref_sensor(rig):
    d = rig_to_dict(rig)
    del d["sensors"]["K1"]["T_ref_sensor"]
    del d["sensors"]["K1"]["serial"]
    del d["T_world_ref"]
    del d["name"]
    back = rig_from_dict(d)
    assert np.array_equal(back.sensor("K1").T_ref_sensor, np.eye(4))
    assert np.array_equal(back.T_world_ref, np.eye(4))
    assert back.sensor("K1").serial is None and back.name == "rig"


def test_docs_example_loads(tmp_path):
    blocks = re.findall(r"```yaml\n(.*?)```", DOCS.read_text(), re.S)
    assert blocks, "docs/rig-yaml.md has a yaml example"
    path = tmp_path / "example.yaml"
    path.write_text(blocks[0])
    r = load_rig(path)
    assert r.names == ["K0", "K1"] and r.reference == "K0"
    assert r.kinect("K1").depth.focal_px == r.kinect("K1").ir.fx
    # reference 2 m up looking along world +y: its optical axis is world +y
    assert np.allclose(r.T_world_sensor("K0")[:3, 2], [0, 1, 0], atol=1e-12)
    assert np.allclose(r.T_world_sensor("K0")[:3, 3], [0, 0, 2], atol=0)


# --- malformed input ------------------------------------------------------------------------

def _walk(d, key):
    parts = key.split(".")
    for p in parts[:-1]:
        d = d[p]
    return d, parts[-1]


def setk(key, value):
    def f(d):
        parent, last = _walk(d, key)
        parent[last] = value
    return f


def delk(key):
    def f(d):
        parent, last = _walk(d, key)
        del parent[last]
    return f


def renamek(key, new):
    def f(d):
        parent, last = _walk(d, key)
        parent[new] = parent.pop(last)
    return f


SCALED = [[1.1, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
NOT_RIGID_ROWS = [[1.0, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.1, 0.0, 0.0, 1.0]]

MALFORMED = [
    # (case id, mutation of the rig dict, key path the message must name, other fragment)
    ("missing key", delk("sensors.K2.ir.fx_px"), "sensors.K2.ir.fx_px", "missing"),
    ("typo key", renamek("sensors.K2.ir.fx_px", "fx"), "sensors.K2.ir.fx", "did you mean 'fx_px'"),
    ("unknown top key", setk("referense", "K1"), "referense", "allowed keys"),
    ("string for number", setk("sensors.K2.ir.fx_px", "584.2"), "sensors.K2.ir.fx_px", "expected a number"),
    ("bool for number", setk("sensors.K0.depth.baseline_m", True), "sensors.K0.depth.baseline_m", "boolean"),
    ("float for int", setk("sensors.K0.rgb.width", 640.5), "sensors.K0.rgb.width", "integer"),
    ("short distortion", setk("sensors.K2.ir.distortion_k1_k2_p1_p2_k3", [0.1, 0.2, 0.0, 0.0]),
     "sensors.K2.ir.distortion_k1_k2_p1_p2_k3", "list of 4"),
    ("distortion not list", setk("sensors.K2.rgb.distortion_k1_k2_p1_p2_k3", 0.1),
     "sensors.K2.rgb.distortion_k1_k2_p1_p2_k3", "expected a list of 5"),
    ("short offset", setk("sensors.K0.depth.offset_px", [5.0]), "sensors.K0.depth.offset_px", "2 numbers"),
    ("nan", setk("sensors.K2.ir.cy_px", float("nan")), "sensors.K2.ir.cy_px", "finite"),
    ("inf in matrix", setk("sensors.K0.T_ref_sensor", {"matrix": [[1.0, 0.0, 0.0, float("inf")], [0.0, 1.0, 0.0, 0.0],
                                                                   [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]}),
     "sensors.K0.T_ref_sensor.matrix[0][3]", "finite"),
    ("scaled rotation", setk("sensors.K0.T_ref_sensor", {"matrix": SCALED}), "sensors.K0.T_ref_sensor.matrix", "rigid"),
    ("bad last row", setk("T_world_ref", {"matrix": NOT_RIGID_ROWS}), "T_world_ref.matrix", "last row"),
    ("3 matrix rows", setk("sensors.K2.T_rgb_ir", {"matrix": SCALED[:3]}), "sensors.K2.T_rgb_ir.matrix", "4 rows"),
    ("non-unit quaternion", setk("sensors.K2.T_rgb_ir", {"translation_m": [0, 0, 0], "quaternion_wxyz": [0.5, 0, 0,
                                                                                                         0]}),
     "sensors.K2.T_rgb_ir.quaternion_wxyz", "unit quaternion"),
    ("both transform forms", setk("sensors.K2.T_rgb_ir", {"matrix": SCALED, "translation_m": [0, 0, 0]}),
     "sensors.K2.T_rgb_ir", "either"),
    ("transform not mapping", setk("sensors.K2.T_ref_sensor", [1, 2, 3]), "sensors.K2.T_ref_sensor", "a list of 3"),
    ("reference not a sensor", setk("reference", "K9"), "reference", "'K9'"),
    ("reference not a string", setk("reference", 1), "reference", "integer"),
    ("missing T_ref_sensor", delk("sensors.K2.T_ref_sensor"), "sensors.K2.T_ref_sensor", "only the reference"),
    ("reference not identity", setk("sensors.K1.T_ref_sensor", {"translation_m": [0.1, 0, 0], "quaternion_wxyz": [1,
                                                                                                                  0,
                                                                                                                  0,
                                                                                                                  0]}),
     "sensors.K1.T_ref_sensor", "identity"),
    ("negative focal (ModelError)", setk("sensors.K2.ir.fx_px", -584.2), "sensors.K2.ir", "focal"),
    ("zero width (ModelError)", setk("sensors.K0.rgb.width", 0), "sensors.K0.rgb", "width"),
    ("depth range (ModelError)", setk("sensors.K0.depth.min_range_m", 5.0), "sensors.K0.depth", "range"),
    ("serial not string", setk("sensors.K0.serial", 12345), "sensors.K0.serial", "quote"),
    ("name not string", setk("name", ["a"]), "name", "expected a string"),
    ("sensor not mapping", setk("sensors.K2", "kinect"), "sensors.K2", "expected a mapping"),
    ("camera not mapping", setk("sensors.K2.ir", None), "sensors.K2.ir", "null"),
    ("sensors empty", setk("sensors", {}), "sensors", "at least one"),
    ("sensors a list", setk("sensors", ["K0", "K1"]), "sensors", "expected a mapping"),
    ("missing sensors", delk("sensors"), "sensors", "missing"),
    ("missing reference", delk("reference"), "reference", "missing"),
    ("missing version", delk("kinectnet_rig"), "kinectnet_rig", "missing"),
    ("version 2", setk("kinectnet_rig", 2), "kinectnet_rig", "found 2"),
    ("version string", setk("kinectnet_rig", "1"), "kinectnet_rig", "string"),
    ("version bool", setk("kinectnet_rig", True), "kinectnet_rig", "boolean"),
]


def _assert_refused_by_file_and_key(doc: dict, mutate, tmp_path, key: str, fragment: str) -> None:
    """``doc`` changed by ``mutate`` and written as a rig file is refused, naming the file, the key
    path and what is wrong."""
    d = copy.deepcopy(doc)
    mutate(d)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(d, sort_keys=False))
    with pytest.raises(RigFileError) as e:
        load_rig(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}: "), f"message names the file: {msg}"
    assert f": {key}:" in msg, f"message names the key path {key!r}: {msg}"
    assert fragment in msg, f"message says {fragment!r}: {msg}"


@pytest.mark.parametrize("mutate, key, fragment", [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED])
def test_malformed_dict_in_file(rig, tmp_path, mutate, key, fragment):
    _assert_refused_by_file_and_key(rig_to_dict(rig, transform_form="quaternion"), mutate, tmp_path, key, fragment)


@pytest.mark.parametrize("text, fragments", [
    ("", ["(top level)", "empty"]),
    ("- K0\n- K1\n", ["(top level)", "expected a mapping", "a list of 2"]),
    ("just a string\n", ["(top level)", "the string"]),
    ("kinectnet_rig: 1\nname: x\nsensors: [a, b\nreference: K0\n", ["not valid YAML", "line 4"]),
    ("kinectnet_rig: 1\nname: x\n  bad: indent\n", ["not valid YAML", "line 3"]),
    ("kinectnet_rig: 1\nreference: K0\nsensors:\n  K0: {}\n  K0: {}\n", ["sensors.K0", "duplicate", "line 4",
                                                                         "line 5"]),
    ("kinectnet_rig: 1\nreference: K0\nsensors: {K0: {}}\n"
     "T_world_ref: {translation_m: [0.0, 0.0, 1e3], quaternion_wxyz: [1.0, 0.0, 0.0, 0.0]}\n",
     ["T_world_ref.translation_m[2]", "the string '1e3'", "write 1.0e-5"]),
    ("kinectnet_rig: 1\nreference: K0\nsensors:\n  1: {}\n", ["sensors", "the integer 1", "quote"]),
    ("kinectnet_rig: 1\nreference: K0\nsensors:\n  K0: {}\n", ["sensors.K0.ir", "missing"]),
])
def test_malformed_text(tmp_path, text, fragments):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(RigFileError) as e:
        load_rig(path)
    msg = str(e.value)
    assert msg.startswith(str(path)), msg
    for f in fragments:
        assert f in msg, f"message says {f!r}: {msg}"


def test_missing_file_and_folder_and_binary(tmp_path):
    with pytest.raises(RigFileError, match="no such rig file") as e:
        load_rig(tmp_path / "absent.yaml")
    assert str(tmp_path / "absent.yaml") in str(e.value)
    with pytest.raises(RigFileError, match="is a folder"):
        load_rig(tmp_path)
    (tmp_path / "bin.yaml").write_bytes(b"kinectnet_rig: 1\n\xff\xfe")
    with pytest.raises(RigFileError, match="UTF-8"):
        load_rig(tmp_path / "bin.yaml")


def test_sub_dict_errors_use_given_source_and_key():
    with pytest.raises(RigFileError) as e:
        camera_from_dict({"width": 640}, source="calib.yaml", key="cameras.ir")
    assert str(e.value).startswith("calib.yaml: cameras.ir.height: required key is missing"), str(e.value)
    with pytest.raises(RigFileError, match=r"^x.yaml: T.matrix: expected a rigid transform"):
        transform_from_dict({"matrix": SCALED}, source="x.yaml", key="T")
    with pytest.raises(RigFileError, match=r"<dict>: kinect.T_rgb_ir: required key"):
        kinect_from_dict({"ir": camera_to_dict(CameraModel(640, 480, 580, 580, 320, 240)),
                          "rgb": camera_to_dict(CameraModel(640, 480, 520, 520, 320, 240))})


# --- saving ---------------------------------------------------------------------------------

def test_save_creates_missing_folders(rig, tmp_path):
    path = save_rig(rig, tmp_path / "a" / "b" / "rig.yaml")
    assert path.is_file()
    assert_rigs_bit_exact(rig, load_rig(path))


def test_save_where_parent_cannot_be_created(rig, tmp_path):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("x")
    target = blocker / "sub" / "rig.yaml"
    with pytest.raises(OutputError) as e:
        save_rig(rig, target)
    assert str(blocker / "sub") in str(e.value)
    assert blocker.read_text() == "x"


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux /proc (not writable even for root)")
def test_save_into_unwritable_folder_root_proof(rig):
    with pytest.raises(OutputError, match="/proc"):
        save_rig(rig, "/proc/rig.yaml")


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root ignores folder permissions")
def test_save_into_read_only_folder_leaves_file(rig, tmp_path):
    d = tmp_path / "ro"
    d.mkdir()
    (d / "rig.yaml").write_text("old")
    os.chmod(d, 0o555)
    try:
        with pytest.raises(OutputError, match="not writable"):
            save_rig(rig, d / "rig.yaml")
        assert (d / "rig.yaml").read_text() == "old"
    finally:
        os.chmod(d, 0o755)


def test_interrupted_save_leaves_old_file(rig, tmp_path, monkeypatch):
    path = save_rig(rig, tmp_path / "rig.yaml")
    old = path.read_bytes()
    moved = Rig(rig.sensors, rig.reference, make_T(np.eye(3), [9.0, 9.0, 9.0]), rig.name)

    def interrupted(src, dst):
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(os, "replace", interrupted)
    with pytest.raises(OutputError, match="Input/output error") as e:
        save_rig(moved, path)
    monkeypatch.undo()
    assert str(path) in str(e.value)
    assert path.read_bytes() == old, "the old file is intact"
    assert sorted(os.listdir(tmp_path)) == ["rig.yaml"], "no temporary file left behind"
    assert_rigs_bit_exact(rig, load_rig(path))


# --- pose uncertainty (T_ref_sensor_covariance, T_ref_sensor_sigma) ---------------------------

from dataclasses import replace as _replace  # noqa: E402

SIGMA_FILE_RTOL = 1e-6  # T_ref_sensor_sigma vs sqrt(diag(covariance)), relative (+ 1e-9 absolute)
COV = "sensors.K2.T_ref_sensor_covariance"
SIG = "sensors.K2.T_ref_sensor_sigma"


@pytest.fixture
def rig_cov(rig):
    """The test rig with covariances on K0 and K2, and a zero one on the reference K1."""
    rng = np.random.default_rng(77)
    r = rig.with_sensor(_replace(rig.sensor("K0"), pose_covariance=random_covariance(rng)))
    r = r.with_sensor(_replace(r.sensor("K2"), pose_covariance=random_covariance(rng, rank=4)))
    return r.with_sensor(_replace(r.sensor("K1"), pose_covariance=np.zeros((6, 6))))


def test_covariance_round_trip_bit_exact(rig_cov, tmp_path):
    path = save_rig(rig_cov, tmp_path / "cov.yaml")
    back = load_rig(path)
    assert_rigs_bit_exact(rig_cov, back)
    for s in rig_cov:
        assert_bit_exact(back.sensor(s.name).pose_covariance, s.pose_covariance, f"{s.name} pose_covariance")
    save_rig(back, tmp_path / "again.yaml")
    assert (tmp_path / "again.yaml").read_text() == path.read_text()
    # the quaternion form changes transforms only: covariances stay exact
    q = load_rig(save_rig(rig_cov, tmp_path / "q.yaml", transform_form="quaternion"))
    assert_bit_exact(q.sensor("K2").pose_covariance, rig_cov.sensor("K2").pose_covariance, "quaternion form")


def test_covariance_written_with_order_units_and_sigma(rig_cov, tmp_path):
    d = yaml.safe_load(save_rig(rig_cov, tmp_path / "cov.yaml").read_text())
    k2 = d["sensors"]["K2"]
    assert list(k2)[:4] == ["serial", "T_ref_sensor", "T_ref_sensor_sigma", "T_ref_sensor_covariance"]
    cov = k2["T_ref_sensor_covariance"]
    assert cov["order"] == ["rx", "ry", "rz", "tx", "ty", "tz"]
    assert cov["units"] == ["rad", "rad", "rad", "m", "m", "m"]
    C = rig_cov.sensor("K2").pose_covariance
    diag = np.diag(C)
    assert np.allclose(k2["T_ref_sensor_sigma"]["rotation_deg"], np.sqrt(diag[:3]) * 180 / np.pi, rtol=1e-15, atol=0)
    assert np.allclose(k2["T_ref_sensor_sigma"]["translation_mm"], np.sqrt(diag[3:]) * 1e3, rtol=1e-15, atol=0)


def test_rig_without_covariance_writes_neither_key(rig, tmp_path):
    text = save_rig(rig, tmp_path / "plain.yaml").read_text()
    assert "T_ref_sensor_sigma" not in text and "T_ref_sensor_covariance" not in text
    assert all(s.pose_covariance is None for s in load_rig(tmp_path / "plain.yaml"))
    # and a rig where only one sensor has one: only that sensor gets the keys
    one = rig.with_sensor(_replace(rig.sensor("K2"), pose_covariance=np.eye(6) * 1e-6))
    d = rig_to_dict(one)
    assert [n for n, s in d["sensors"].items() if "T_ref_sensor_covariance" in s] == ["K2"]
    assert [n for n, s in d["sensors"].items() if "T_ref_sensor_sigma" in s] == ["K2"]


def test_hand_rounded_sigma_is_accepted(rig):
    d = rig_to_dict(rig)
    C = np.diag([1e-6, 4e-6, 2.25e-6, 1e-6, 2.25e-6, 4e-6])
    d["sensors"]["K2"]["T_ref_sensor_covariance"] = {"order": ["rx", "ry", "rz", "tx", "ty", "tz"],
                                                     "units": ["rad", "rad", "rad", "m", "m", "m"],
                                                     "matrix": C.tolist()}
    d["sensors"]["K2"]["T_ref_sensor_sigma"] = {"rotation_deg": [0.0572958, 0.1145916, 0.0859437],
                                                "translation_mm": [1.0, 1.5, 2.0]}
    back = rig_from_dict(d)
    assert np.array_equal(back.sensor("K2").pose_covariance, C)
    # the sigma alone (no covariance) is optional on the way in: the covariance is what counts
    del d["sensors"]["K2"]["T_ref_sensor_sigma"]
    assert np.array_equal(rig_from_dict(d).sensor("K2").pose_covariance, C)


def test_docs_pose_uncertainty_snippet_loads(rig):
    blocks = [b for b in re.findall(r"```yaml\n(.*?)```", DOCS.read_text(), re.S) if "T_ref_sensor_covariance" in b]
    assert blocks, "docs/rig-yaml.md shows T_ref_sensor_covariance in a yaml snippet"
    snippet = yaml.safe_load("\n".join(line[4:] for line in blocks[0].splitlines()))
    d = rig_to_dict(rig)
    d["sensors"]["K2"].update(snippet)
    s = rig_from_dict(d, source="docs").sensor("K2")
    rot_deg, t_mm = s.pose_sigma()
    assert np.allclose(rot_deg, snippet["T_ref_sensor_sigma"]["rotation_deg"], rtol=SIGMA_FILE_RTOL, atol=0)
    assert np.allclose(t_mm, snippet["T_ref_sensor_sigma"]["translation_mm"], rtol=SIGMA_FILE_RTOL, atol=0)
    assert s.pose_covariance[1, 3] == 5.0e-07, "the snippet's pitch–x correlation is read"


def setm(key, i, j, f):
    """Change one matrix entry of the covariance at ``key`` by ``f(old)``."""
    def g(d):
        parent, last = _walk(d, key)
        parent[last]["matrix"][i][j] = f(parent[last]["matrix"][i][j])
    return g


def negate(key):
    def g(d):
        parent, last = _walk(d, key)
        parent[last]["matrix"] = [[-x for x in row] for row in parent[last]["matrix"]]
    return g


def scale_sigma(key, i, factor):
    def g(d):
        parent, last = _walk(d, key)
        parent[last][i] = parent[last][i] * factor
    return g


def then(*fs):
    def g(d):
        for f in fs:
            f(d)
    return g


MALFORMED_COVARIANCE = [
    ("wrong order list", setk(f"{COV}.order", ["tx", "ty", "tz", "rx", "ry", "rz"]), f"{COV}.order",
     "expected exactly [rx, ry, rz, tx, ty, tz]"),
    ("order a string", setk(f"{COV}.order", "rx ry rz tx ty tz"), f"{COV}.order", "the string"),
    ("wrong units", setk(f"{COV}.units", ["rad", "rad", "rad", "mm", "mm", "mm"]), f"{COV}.units",
     "expected exactly [rad, rad, rad, m, m, m]"),
    ("degrees", setk(f"{COV}.units", ["deg", "deg", "deg", "m", "m", "m"]), f"{COV}.units", "found ['deg'"),
    ("missing order", delk(f"{COV}.order"), f"{COV}.order", "missing"),
    ("typo key", renamek(f"{COV}.matrix", "matrx"), f"{COV}.matrx", "did you mean 'matrix'"),
    ("not a mapping", setk(COV, [[0.0] * 6] * 6), COV, "expected a mapping"),
    ("5 rows", lambda d: _walk(d, f"{COV}.matrix")[0]["matrix"].pop(), f"{COV}.matrix", "6 rows of 6"),
    ("short row", lambda d: _walk(d, f"{COV}.matrix")[0]["matrix"][3].pop(), f"{COV}.matrix[3]", "list of 5"),
    ("4x4 matrix", setk(f"{COV}.matrix", np.eye(4).tolist()), f"{COV}.matrix", "a list of 4"),
    ("nan", setm(COV, 2, 2, lambda x: float("nan")), f"{COV}.matrix[2][2]", "finite"),
    ("string entry", setm(COV, 0, 0, lambda x: "1e-6"), f"{COV}.matrix[0][0]", "write 1.0e-5"),
    ("non-symmetric", setm(COV, 0, 4, lambda x: x * (1 + 1e-9) + 1e-15), f"{COV}.matrix", "symmetric"),
    ("negative definite", negate(COV), f"{COV}.matrix", "positive semi-definite"),
    ("negative variance", setm(COV, 5, 5, lambda x: -1e-6), f"{COV}.matrix", "positive semi-definite"),
    ("sigma disagrees (rotation)", scale_sigma(f"{SIG}.rotation_deg", 1, 1 + 1e-5), f"{SIG}.rotation_deg",
     "disagrees with sensors.K2.T_ref_sensor_covariance"),
    ("sigma disagrees (translation)", scale_sigma(f"{SIG}.translation_mm", 2, 1000.0), f"{SIG}.translation_mm",
     "disagrees"),
    ("covariance edited, sigma not", setm(COV, 3, 3, lambda x: x * 4), f"{SIG}.translation_mm", "disagrees"),
    ("sigma without covariance", delk(COV), SIG, "without sensors.K2.T_ref_sensor_covariance"),
    ("sigma short", setk(f"{SIG}.rotation_deg", [0.1, 0.1]), f"{SIG}.rotation_deg", "list of 2"),
    ("sigma missing key", delk(f"{SIG}.translation_mm"), f"{SIG}.translation_mm", "missing"),
    ("sigma in radians", renamek(f"{SIG}.rotation_deg", "rotation_rad"), f"{SIG}.rotation_rad", "unknown key"),
    ("reference non-zero", then(setk("sensors.K1.T_ref_sensor_covariance",
                                     {"order": ["rx", "ry", "rz", "tx", "ty", "tz"],
                                      "units": ["rad", "rad", "rad", "m", "m", "m"],
                                      "matrix": (np.eye(6) * 1e-8).tolist()}),
                                delk("sensors.K1.T_ref_sensor_sigma")),
     "sensors.K1.T_ref_sensor_covariance", "reference sensor 'K1'"),
    ("unknown sensor key", setk("sensors.K2.T_ref_sensor_cov", {}), "sensors.K2.T_ref_sensor_cov", "did you mean"),
]


@pytest.mark.parametrize("mutate, key, fragment", [m[1:] for m in MALFORMED_COVARIANCE],
                         ids=[m[0] for m in MALFORMED_COVARIANCE])
def test_malformed_covariance_in_file(rig_cov, tmp_path, mutate, key, fragment):
    _assert_refused_by_file_and_key(rig_to_dict(rig_cov), mutate, tmp_path, key, fragment)


def test_docs_depth_distortion_snippet_loads():
    """The depth block with a calibrated disparity distortion, as docs/rig-yaml.md shows it."""
    from calib.rig_yaml import depth_from_dict
    blocks = [b for b in re.findall(r"```yaml\n(.*?)```", DOCS.read_text(), re.S) if "alpha1_per_kdu" in b]
    assert blocks, "docs/rig-yaml.md shows a depth distortion in a yaml snippet"
    snippet = yaml.safe_load("\n".join(line[4:] for line in blocks[0].splitlines()))
    depth = depth_from_dict(snippet["depth"], "docs", "depth")
    assert depth.distortion.degree == 3 and len(depth.distortion.beta) == 9
    assert depth.distortion.alpha1 == 0.0029 and depth.doff == 1093.4
