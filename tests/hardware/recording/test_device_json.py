"""hardware.recording.device_json: the device's depth parameters in fakenect's device.json, written,
read back exactly, absent, malformed; depth_parameters_of a device."""
import json

import numpy as np
import pytest

from calib.kinect import DepthModel
from hardware.errors import RecordingError, StreamError
from hardware.protocol import DepthParameters
from hardware.recording import DEVICE_NAME, ReplayDevice, depth_parameters_of, read_recording
from tests.hardware.recording.conftest import FAKENECT_DEVICE_JSON, _fakenect_folder, _write


def test_device_json_written_and_read_back(tmp_path, session):
    p = DepthParameters.from_depth_model(584.2, 0.0751, 1091.5, 0.0248, 201)   # no C-float values
    out = _write(tmp_path / "dp", session[:2], depth_parameters=p)
    doc = json.loads((out / DEVICE_NAME).read_text())
    # record.c's structure: zero_plane_info inside reg_info, const_shift at the top; what we do not
    # know (the registration table's terms, pad_info) is left out, not written as zeros.
    assert doc == {"reg_info": {"zero_plane_info": {
        "dcmos_emitter_distance": p.dcmos_emitter_dist_cm, "dcmos_rcmos_distance": p.dcmos_rcmos_dist_cm,
        "reference_distance": p.reference_distance_mm, "reference_pixel_size": p.reference_pixel_size_mm}},
        "const_shift": 201}
    rec = read_recording(out)
    assert rec.depth_parameters == p                                   # exact: the doubles as written
    raw = np.array([400, 700, 1000, 2047])
    with ReplayDevice(rec) as dev:
        assert dev.depth_parameters == p and depth_parameters_of(dev) == p
        mm = dev.depth_mm(raw)
    np.testing.assert_array_equal(mm, p.raw_to_mm(raw))
    assert np.isnan(mm[3]) and np.all(np.diff(mm[:3]) > 0)
    # The equivalent inverse-disparity model, focal length kept (base's), f·b and doff the device's.
    model = rec.depth_model()
    assert model.focal_px == 580.0
    np.testing.assert_allclose(1000.0 * model.z_from_raw(raw[:3]), mm[:3], rtol=1e-12)
    m2 = rec.depth_model(DepthModel(focal_px=590.0))
    assert m2.focal_px == 590.0 and m2.fb == pytest.approx(model.fb, rel=1e-12) and m2.doff == model.doff


def test_no_device_json_means_unknown_depth_parameters(recorded):
    rec = read_recording(recorded)
    assert rec.depth_parameters is None
    with pytest.raises(RecordingError, match=r"has no device\.json"):
        rec.depth_model()
    with ReplayDevice(rec) as dev:
        assert depth_parameters_of(dev) is None
        with pytest.raises(StreamError, match=r"has no device\.json: .*cannot be given in mm"):
            dev.depth_mm(np.zeros(3))


def _zp(**kw):
    d = json.loads(json.dumps(FAKENECT_DEVICE_JSON))
    d["reg_info"]["zero_plane_info"].update(kw)
    return json.dumps(d)


@pytest.mark.parametrize("text, message", [
    ("{", r"device\.json: not valid JSON at line 1, column 2"),
    ('{"const_shift": 200, "const_shift": 201}', r"device\.json: not valid JSON: duplicate key 'const_shift'"),
    (_zp(reference_pixel_size=float("nan")), r"device\.json: not valid JSON: NaN is not a JSON number"),
    ("[1, 2]", r"device\.json: \(top level\): expected a JSON object, found a list of 2 items"),
    ('{"const_shift": 200}', r"device\.json: reg_info: missing; expected libfreenect's record layout"),
    ('{"reg_info": {}, "const_shift": 200}', r"device\.json: reg_info\.zero_plane_info: missing"),
    ('{"reg_info": {"zero_plane_info": 3}, "const_shift": 200}',
     r"reg_info\.zero_plane_info: expected a JSON object, found the integer 3"),
    (json.dumps({"reg_info": FAKENECT_DEVICE_JSON["reg_info"]}), r"device\.json: const_shift: missing"),
    (_zp(reference_pixel_size=None), r"reg_info\.zero_plane_info\.reference_pixel_size: expected a finite "
                                     r"number, found null"),
    (_zp(reference_distance=0), r"reg_info\.zero_plane_info\.reference_distance: expected a number > 0 "
                                r"\(raw → mm divides by it\), found the integer 0"),
    (_zp(dcmos_rcmos_distance="2.4"), r"zero_plane_info\.dcmos_rcmos_distance: expected a finite number, "
                                      r"found the string '2\.4'"),
    (json.dumps({**FAKENECT_DEVICE_JSON, "const_shift": 200.5}),
     r"device\.json: const_shift: expected an integer 0\.\.65535 .*found the number 200\.5"),
])
def test_malformed_device_json_is_refused(tmp_path, text, message):
    out, _, _ = _fakenect_folder(tmp_path / "dj")
    (out / DEVICE_NAME).write_text(text)
    with pytest.raises(RecordingError, match=message):
        read_recording(out)
    # without it, the same folder reads (older recordings have none)
    (out / DEVICE_NAME).unlink()
    assert read_recording(out).depth_parameters is None


def test_depth_parameters_of_a_device_that_reports_none():
    class Plain:
        pass
    class NotOpened:
        depth_parameters = None
    assert depth_parameters_of(Plain()) is None and depth_parameters_of(NotOpened()) is None
