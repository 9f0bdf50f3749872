"""hardware.recording.entries: a recording's frames and readings, loaded (colour, per-file byte
order, value ranges, accelerometer dumps) and listed."""
import numpy as np
import pytest

from hardware.device import Frame
from hardware.errors import RecordingError, StreamError
from hardware.recording import META_NAME, RecordingWriter, read_recording
from tests.hardware.recording.conftest import SERIAL, _fakenect_folder, _write


def test_colour_files_hold_rgb_whose_samples_are_the_mosaic(recorded, session):
    rec = read_recording(recorded)
    rf = rec.frames_of("rgb_bayer")[0]
    rgb = rf.load_rgb()
    bayer = [p for k, p in session if k == "frame" and p.stream == "rgb_bayer"][0].data
    assert rgb.shape == (480, 640, 3)
    np.testing.assert_array_equal(rgb[0::2, 0::2, 1], bayer[0::2, 0::2])   # G on even rows
    np.testing.assert_array_equal(rgb[0::2, 1::2, 0], bayer[0::2, 1::2])   # R
    np.testing.assert_array_equal(rgb[1::2, 0::2, 2], bayer[1::2, 0::2])   # B
    assert rgb[0::2, 0::2, 0].any()   # the other channels are interpolated, not left empty
    with pytest.raises(StreamError):
        rf.byte_order()
    with pytest.raises(StreamError):
        rec.frames_of("depth")[0].load_rgb()


def test_iter_frames_gives_frames_in_order(recorded, session):
    rec = read_recording(recorded)
    frames = list(rec.iter_frames())
    want = [p for k, p in session if k == "frame"]
    assert [(f.stream, f.timestamp) for f in frames] == [(f.stream, f.timestamp) for f in want]
    assert all(f.serial == SERIAL and f.sensor == "K1" for f in frames)
    assert [f.sequence for f in rec.iter_frames("depth")] == [0, 1, 2]


# --- byte order of each file ------------------------------------------------------------------------
def test_hand_byte_swapped_file_read_right(tmp_path, session):
    out = _write(tmp_path / "swapped", session, pgm_byte_order="big")
    rec = read_recording(out)
    d0, d1 = rec.frames_of("depth")[:2]
    p = out / d0.file
    raw = p.read_bytes()
    header = raw[:17]
    p.write_bytes(header + np.frombuffer(raw[17:], ">u2").astype("<u2").tobytes())   # as fakenect's record would
    rec = read_recording(out)
    d0, d1 = rec.frames_of("depth")[:2]
    assert d0.byte_order().order == "little" and d1.byte_order().order == "big"
    np.testing.assert_array_equal(d0.load(), session[0][1].data)
    np.testing.assert_array_equal(d1.load(), session[2][1].data)


def test_ambiguous_image_takes_the_recordings_order(tmp_path):
    frame = Frame("depth", np.full((480, 640), 0x0102, np.uint16), 1, 1.0, 0, SERIAL)
    out = tmp_path / "amb"
    with RecordingWriter(out, serial=SERIAL, pgm_byte_order="big") as w:
        w.add(frame)
    rf = read_recording(out).frames[0]
    assert rf.byte_order().ambiguous and rf.byte_order().order == "big"     # the writer's, from kinectnet.yaml
    np.testing.assert_array_equal(rf.load(), frame.data)
    # Without kinectnet.yaml (a fakenect folder) the same bytes are taken as fakenect's little-endian.
    (out / META_NAME).unlink()
    rf = read_recording(out).frames[0]
    assert rf.byte_order().order == "little"
    assert int(rf.load()[0, 0]) == 0x0201


def test_out_of_range_in_both_orders_is_refused(tmp_path):
    out, _, _ = _fakenect_folder(tmp_path / "bad", depth=np.full((480, 640), 0xFFFF, "<u2").tobytes())
    rf = read_recording(out).frames_of("depth")[0]
    with pytest.raises(RecordingError, match=r"d-100\.500000-77\.pgm: expected depth values 0\.\.2047"):
        rf.load()


# --- accelerometer dumps -------------------------------------------------------------------------
def test_bad_dump(tmp_path):
    out, _, _ = _fakenect_folder(tmp_path / "dump")
    (out / "a-100.400000-0.dump").write_bytes(bytes(10))
    with pytest.raises(RecordingError, match=r"line 1: a-100\.400000-0\.dump: wrong size: expected 12 bytes"):
        read_recording(out)
