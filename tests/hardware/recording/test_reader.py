"""hardware.recording.reader: read_recording on a plain fakenect folder, and the bad ones it refuses
(INDEX.txt lines, missing files, kinectnet.yaml that disagrees or breaks its schema)."""
import numpy as np
import pytest

from hardware.errors import RecordingError
from hardware.recording import INDEX_NAME, META_NAME, read_recording
from tests.hardware.recording.conftest import FAKENECT_PARAMETERS, _fakenect_folder, _write


# --- a plain fakenect recording -----------------------------------------------------------------
def test_fakenect_folder_without_metadata_reads(tmp_path):
    out, d, rgb = _fakenect_folder(tmp_path / "fake")
    rec = read_recording(out)
    assert (rec.serial, rec.model, rec.sensor, rec.has_metadata, rec.calibration_file) == \
        ("unknown", "unknown", None, False, None)
    assert [type(e).__name__ for e in rec.entries] == ["RecordedAccel", "RecordedFrame", "RecordedFrame",
                                                      "RecordedAccel"]
    a0, df, rf, a1 = rec.entries
    np.testing.assert_array_equal(df.load(), d)
    assert (df.timestamp, df.host_time_s, df.sequence, df.projector, df.lamps) == (77, 100.5, 0, True, None)
    assert df.where.endswith("INDEX.txt line 2")
    np.testing.assert_array_equal(rf.load_rgb(), rgb)
    bayer = rf.load()
    assert bayer.shape == (480, 640) and bayer.dtype == np.uint8
    assert bayer[0, 0] == rgb[0, 0, 1] and bayer[0, 1] == rgb[0, 1, 0] and bayer[1, 0] == rgb[1, 0, 2]
    assert rf.projector is None
    assert a0.reading.counts.tolist() == [-20, 830, 40]
    assert (a0.reading.tilt_deg, a0.reading.motor_status, a0.timestamp) == (-2.0, "moving", 0)
    assert (a1.reading.tilt_deg, a1.reading.motor_status) == (-3.0, "stopped")
    assert rec.depth_parameters == FAKENECT_PARAMETERS


# --- bad recordings -----------------------------------------------------------------------------
def test_missing_listed_file(tmp_path):
    out, _, _ = _fakenect_folder(tmp_path / "missing")
    (out / "d-100.500000-77.pgm").unlink()
    with pytest.raises(RecordingError, match=r"INDEX\.txt line 2: d-100\.500000-77\.pgm is listed but missing"):
        read_recording(out)


def test_bad_index_lines(tmp_path):
    out, _, _ = _fakenect_folder(tmp_path / "idx")
    lines = (out / INDEX_NAME).read_text().splitlines()
    (out / "x-1.000000-2.bin").write_bytes(b"")
    (out / INDEX_NAME).write_text("\n".join(lines[:1] + ["x-1.000000-2.bin"] + lines[1:]) + "\n")
    with pytest.raises(RecordingError, match=r"INDEX\.txt line 2: 'x-1\.000000-2\.bin': unknown file type 'x'"):
        read_recording(out)
    (out / INDEX_NAME).write_text("\n".join(lines + ["d-100.500000-77.ppm"]))
    with pytest.raises(RecordingError, match=r"line 5: .*must be \.pgm, found \.ppm"):
        read_recording(out)
    (out / INDEX_NAME).write_text("\n".join(lines + [lines[1]]))
    with pytest.raises(RecordingError, match=r"line 5: .*listed twice \(first at line 2\)"):
        read_recording(out)
    (out / INDEX_NAME).write_text("notes.txt\n")
    with pytest.raises(RecordingError, match=r"line 1: file name 'notes\.txt': expected <type>-<host time>"):
        read_recording(out)
    (out / INDEX_NAME).unlink()
    with pytest.raises(RecordingError, match=r"not a recording: expected INDEX\.txt"):
        read_recording(out)
    with pytest.raises(RecordingError, match="expected a recording folder, found nothing"):
        read_recording(tmp_path / "nowhere")


def test_metadata_must_agree_and_follow_its_schema(tmp_path, session):
    out = _write(tmp_path / "meta", session[:4])
    index = (out / INDEX_NAME).read_text().splitlines()
    (out / INDEX_NAME).write_text("\n".join([index[1], index[0]] + index[2:]) + "\n")
    with pytest.raises(RecordingError, match=r"INDEX\.txt line 1: lists 'a-.*' where kinectnet\.yaml's files give 'd-"):
        read_recording(out)
    (out / INDEX_NAME).write_text("\n".join(index) + "\n")
    meta_text = (out / META_NAME).read_text()
    (out / META_NAME).write_text(meta_text.replace("sequence: 1", "sequence: -1"))
    with pytest.raises(RecordingError, match=r"kinectnet\.yaml: files\[2\]\.sequence: expected an integer ≥ 0"):
        read_recording(out)
    (out / META_NAME).write_text(meta_text.replace("lamps: null", "lamp: null", 1))
    with pytest.raises(RecordingError, match=r"files\[0\]: missing key|files\[0\]: unknown key"):
        read_recording(out)
    (out / META_NAME).write_text(meta_text.replace("kinectnet_recording: 1", "kinectnet_recording: 2"))
    with pytest.raises(RecordingError, match="written by a newer kinectnet"):
        read_recording(out)
    (out / META_NAME).write_text(meta_text + "serial: other\n")
    with pytest.raises(RecordingError,
                       match=r"kinectnet\.yaml: serial: duplicate key: first at line 2, again at line \d+"):
        read_recording(out)
    (out / META_NAME).write_text(meta_text.replace("counts: [3, 819, -12]", "counts: [9, 819, -12]", 1))
    with pytest.raises(RecordingError,
                       match=r"line 2: a-.*dump holds counts \[3, 819, -12\], kinectnet\.yaml says \[9"):
        read_recording(out)
