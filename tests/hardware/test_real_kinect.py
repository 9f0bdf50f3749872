"""A real Kinect for Xbox 360 on USB, if one is attached (marker ``hardware``; skipped otherwise).

What can only be checked on the device: that it enumerates with a serial, answers the control
protocol with sane depth parameters, streams whole frames of each stream, and that its
accelerometer reads about 1 g. Run with a Kinect plugged in (and its power adapter):
``.venv/bin/python -m pytest -m hardware``.
"""
import numpy as np
import pytest

from hardware.pyusb_driver import KinectUSB, default_backend, list_kinects


def _attached():
    try:
        return list_kinects(default_backend())
    except Exception:       # no libusb, no permission to enumerate: no device for these tests
        return []


ATTACHED = _attached()
pytestmark = [pytest.mark.hardware,
              pytest.mark.skipif(not ATTACHED, reason="no Kinect attached on USB (045E:02AE)")]


@pytest.fixture(scope="module")
def kinect():
    with KinectUSB(ATTACHED[0].serial) as k:
        yield k


def test_it_has_a_serial_and_sane_depth_parameters(kinect):
    assert kinect.serial not in ("", "?") and kinect.model in ("1414", "1473", "K4W")
    p = kinect.depth_parameters
    assert 7.0 < p.dcmos_emitter_dist_cm < 8.0 and 100 < p.reference_distance_mm < 140
    assert 0.09 < p.reference_pixel_size_mm < 0.12 and 100 < p.const_shift < 400


@pytest.mark.parametrize("stream, shape, top", [("depth", (480, 640), 2047), ("ir", (488, 640), 1023),
                                                ("rgb_bayer", (480, 640), 255)])
def test_each_stream_delivers_whole_frames(kinect, stream, shape, top):
    kinect.start(stream)
    try:
        frames = [kinect.read_frame(stream, timeout_s=3.0) for _ in range(30)]
    finally:
        kinect.stop(stream)
    assert all(f.data.shape == shape and f.data.max() <= top for f in frames)
    assert len({f.timestamp for f in frames}) == 30


def test_the_accelerometer_reads_one_g(kinect):
    g = np.linalg.norm(kinect.accelerometer().g)
    assert 0.9 < g < 1.1
