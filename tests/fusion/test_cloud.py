"""fusion.cloud: the paper's fusion (§4.4) of rendered scans with the true rig, against truth.

Tolerances, where a reader sees them:
- on the body: ≥ 95 % of the fused points whose nearest true object is the body lie within
  3σ(z) of its surface, σ(z) = DepthModel.sigma_z_m at the point's own depth (measured:
  96.9 % car, 97.6 % van);
- frames: every sensor's registered points are in the cloud, moved by its T_ref_sensor
  (to 1e-9 m: the same arithmetic);
- PLY: coordinates as float32 (1e-6 m relative), colours and sensor indices exact.
"""
import dataclasses

import numpy as np
import pytest

from calib.errors import ImageInputError, KinectnetError, OutputError
from calib.kinect import RAW_INVALID, DepthModel
from calib.registration import registered_cloud
from calib.transforms import transform_points
from fusion.cloud import fuse_frames, write_fused_ply
from fusion.errors import EmptyCloudError, FusionInputError
from tests.fusion_scans import nearest_object, scan

BODY_WITHIN_3SIGMA = 0.95     # fraction of body points within 3σ(z) of the true body
SAMPLE_STEP = 3               # every 3rd point is checked against the truth (speed)


@pytest.fixture(scope="module")
def car():
    return scan("car")


def pairs(frames):
    return {s: (f.raw_depth, f.rgb) for s, f in frames.items()}


def test_every_depth_pixel_of_every_sensor_is_in_the_cloud_in_the_reference_frame(car):
    cloud, rig = car.cloud, car.rig
    assert cloud.sensor_names == tuple(rig.names) and cloud.reference == "K1"
    n = len(cloud)
    assert cloud.points.shape == (n, 3) and cloud.colours.shape == (n, 3) and cloud.colours.dtype == np.uint8
    assert cloud.has_colour.shape == cloud.sensor_index.shape == cloud.z_sensor_m.shape == (n,)
    for i, s in enumerate(rig.names):
        f = car.frames[s]
        own = registered_cloud(f.raw_depth, f.rgb, rig.kinect(s))
        valid = int((rig.kinect(s).undo_depth_offset(f.raw_depth) < RAW_INVALID).sum())
        m = cloud.sensor_index == i
        assert m.sum() == len(own) == valid, f"{s}: one point per depth pixel with data"
        np.testing.assert_allclose(cloud.points[m], transform_points(rig.sensor(s).T_ref_sensor, own.points_ir),
                                   rtol=0, atol=1e-9)
        np.testing.assert_array_equal(cloud.colours[m], own.colours)
        np.testing.assert_allclose(cloud.z_sensor_m[m], own.points_ir[:, 2], rtol=0, atol=0)
        np.testing.assert_allclose(cloud.sensor_points(s), own.points_ir, rtol=0, atol=1e-9)
    assert cloud.counts() == {s: int((cloud.sensor_index == i).sum()) for i, s in enumerate(rig.names)}


@pytest.mark.parametrize("vehicle", ["car", "van"])
def test_body_points_lie_within_3_sigma_of_the_true_body(vehicle):
    sc = scan(vehicle)
    pts = sc.cloud.points[::SAMPLE_STEP]
    z = sc.cloud.z_sensor_m[::SAMPLE_STEP]
    world = transform_points(sc.rig.T_world_ref, pts)
    label, dist, names = nearest_object(world, sc.scene)
    body = label == names.index(f"{vehicle}_body")
    # the body 67 % (car) / 76 % (van) of the points with issue 16's sensor (it sees more of the
    # floor and the tyres than the old one, which gave > 80 %): a scene that lost its body fails
    assert body.sum() > 0.6 * len(pts), f"most of what the sensors see is the body: {body.mean():.1%}"
    within = np.mean(dist[body] <= 3.0 * DepthModel.sigma_z_m(z[body]))
    assert within >= BODY_WITHIN_3SIGMA, f"{vehicle}: {100 * within:.1f} % of body points within 3σ(z)"


def test_a_subset_of_sensors_fuses_in_the_rigs_order(car):
    frames = pairs(car.frames)
    sub = fuse_frames({"K2": frames["K2"], "K0": frames["K0"]}, car.rig)
    assert sub.sensor_names == ("K0", "K2")
    full = car.cloud
    np.testing.assert_array_equal(sub.points[sub.sensor_mask("K2")], full.points[full.sensor_mask("K2")])


def test_frames_may_be_rendered_frame_objects(car):
    again = fuse_frames({"K1": car.frames["K1"]}, car.rig)
    np.testing.assert_array_equal(again.points, car.cloud.points[car.cloud.sensor_mask("K1")])


def test_with_poses_moves_one_sensor_and_back(car):
    cloud = car.cloud
    T = cloud.T_ref_sensor["K2"].copy()
    T[0, 3] += 0.1
    moved = cloud.with_poses({"K2": T})
    m = cloud.sensor_mask("K2")
    np.testing.assert_allclose(moved.points[m] - cloud.points[m], np.tile([0.1, 0, 0], (m.sum(), 1)), atol=1e-9)
    np.testing.assert_array_equal(moved.points[~m], cloud.points[~m])
    back = moved.with_poses({"K2": cloud.T_ref_sensor["K2"]})
    np.testing.assert_allclose(back.points, cloud.points, atol=1e-9)


# --- PLY ------------------------------------------------------------------------------------
def read_binary_ply(path):
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    n = next(int(h.split()[2]) for h in header if h.startswith("element vertex"))
    types = {"float": "<f4", "uchar": "u1", "ushort": "<u2"}
    props = [(h.split()[2], types[h.split()[1]]) for h in header if h.startswith("property")]
    return header, np.frombuffer(data[end:], dtype=props, count=n)


def test_write_fused_ply_round_trip(car, tmp_path):
    cloud = car.cloud.select(np.arange(0, len(car.cloud), 50))
    path = write_fused_ply(tmp_path / "fused.ply", cloud)
    header, rec = read_binary_ply(path)
    assert "format binary_little_endian 1.0" in header
    assert any("0=K0 1=K1 2=K2 3=K3 4=K4" in h for h in header if h.startswith("comment"))
    assert len(rec) == len(cloud)
    np.testing.assert_allclose(np.stack([rec["x"], rec["y"], rec["z"]], 1), cloud.points, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(np.stack([rec["red"], rec["green"], rec["blue"]], 1), cloud.colours)
    np.testing.assert_array_equal(rec["sensor"], cloud.sensor_index)
    np.testing.assert_array_equal(rec["has_colour"].astype(bool), cloud.has_colour)
    coloured = read_binary_ply(write_fused_ply(tmp_path / "coloured.ply", cloud, include_uncoloured=False))[1]
    assert len(coloured) == int(cloud.has_colour.sum())
    text = write_fused_ply(tmp_path / "fused_ascii.ply", cloud, binary=False).read_text().splitlines()
    body = np.loadtxt(text[text.index("end_header") + 1:], ndmin=2)
    assert "property uchar sensor" in text and body.shape == (len(cloud), 8)
    np.testing.assert_array_equal(body[:, 7], cloud.sensor_index)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["coloured.ply", "fused.ply", "fused_ascii.ply"]
    with pytest.raises(OutputError, match="does not exist"):
        write_fused_ply(tmp_path / "nowhere" / "f.ply", cloud)


# --- bad input -------------------------------------------------------------------------------
def test_a_frame_for_a_sensor_the_rig_lacks_is_named(car):
    frames = pairs(car.frames)
    frames["K9"] = frames["K1"]
    frames["K7"] = frames["K1"]
    with pytest.raises(FusionInputError, match=r"\['K9', 'K7'\].*does not have.*\['K0', 'K1', 'K2', 'K3', 'K4'\]"):
        fuse_frames(frames, car.rig)


def test_a_sensor_without_a_pose_is_named(car):
    sensor = dataclasses.replace(car.rig.sensor("K3"))
    object.__setattr__(sensor, "T_ref_sensor", None)         # what a half-built rig could hold
    rig = car.rig.with_sensor(sensor)
    with pytest.raises(FusionInputError, match=r"sensor 'K3' has no pose.*T_ref_sensor"):
        fuse_frames(pairs(car.frames), rig)
    object.__setattr__(sensor, "T_ref_sensor", np.full((4, 4), np.nan))
    with pytest.raises(FusionInputError, match=r"sensor 'K3' has no usable pose.*NaN"):
        fuse_frames(pairs(car.frames), rig)


def test_no_depth_anywhere_is_an_error(car):
    f = car.frames["K1"]
    empty = np.full_like(f.raw_depth, RAW_INVALID)
    with pytest.raises(EmptyCloudError, match=r"no depth in any frame.*\['K0', 'K1'\]"):
        fuse_frames({"K1": (empty, f.rgb), "K0": (empty, f.rgb)}, car.rig)


@pytest.mark.parametrize("frames,error,match", [
    ({}, FusionInputError, "non-empty mapping"),
    ({"K1": "not a frame"}, FusionInputError, r"sensor 'K1': expected a frame"),
    ({"K1": (None, np.zeros((480, 640, 3), np.uint8))}, FusionInputError, "no raw_depth"),
    ({"K1": (np.zeros((240, 320), np.uint16), np.zeros((480, 640, 3), np.uint8))}, ImageInputError,
     r"sensor 'K1'.*found shape \(240, 320\)"),
])
def test_malformed_frames_are_refused(car, frames, error, match):
    with pytest.raises(error, match=match):
        fuse_frames(frames, car.rig)


def test_of_two_malformed_frames_the_first_sensors_is_named(car):
    """The sensors' clouds are made on threads; the error is the one going through them in the
    rig's order gives."""
    f = car.frames["K1"]
    small = (np.zeros((240, 320), np.uint16), f.rgb)
    with pytest.raises(ImageInputError, match=r"sensor 'K1'") as e:
        fuse_frames({"K0": (f.raw_depth, f.rgb), "K1": small, "K2": small, "K3": small}, car.rig)
    assert "'K2'" not in str(e.value) and "'K3'" not in str(e.value)


def test_errors_are_kinectnet_errors():
    assert issubclass(FusionInputError, KinectnetError) and issubclass(EmptyCloudError, KinectnetError)
    with pytest.raises(FusionInputError, match="expected a calib.rig.Rig"):
        fuse_frames({"K1": None}, rig="paper")
    with pytest.raises(FusionInputError, match="expects a FusedCloud"):
        write_fused_ply("x.ply", cloud=[1, 2, 3])
