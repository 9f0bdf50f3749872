"""hardware.recording.names: fakenect's file names, PNM headers, and the 16-bit byte order rule."""
import numpy as np
import pytest

from calib.errors import ArgumentError
from hardware.errors import RecordingError
from hardware.recording import detect_pgm_byte_order, file_name, read_recording
from hardware.recording.names import _parse_name
from tests.hardware.recording.conftest import _fakenect_folder


# --- file names -----------------------------------------------------------------------------------
def test_file_names_are_fakenects_and_parse_back():
    """Notes §7: d-<time>-<n>.pgm, r-….ppm, a-….dump (and our i-….pgm): host time %f, the device's
    timestamp in full."""
    names = [file_name(k, 1700000000.5, 4294967295) for k in "drai"]
    assert names == ["d-1700000000.500000-4294967295.pgm", "r-1700000000.500000-4294967295.ppm",
                     "a-1700000000.500000-4294967295.dump", "i-1700000000.500000-4294967295.pgm"]
    for name, stream in zip(names, ("depth", "rgb_bayer", None, "ir")):
        kind, host_time, ts = _parse_name(name, "INDEX.txt line 1")
        assert (kind.stream, host_time, ts) == (stream, 1700000000.5, 4294967295)


def test_a_timestamp_beyond_32_bits_is_refused_naming_the_line():
    with pytest.raises(RecordingError, match=r"INDEX\.txt line 3: 'd-1\.000000-4294967296\.pgm': the device "
                                             r"timestamp must fit 32 bits \(≤ 4294967295\), found 4294967296"):
        _parse_name("d-1.000000-4294967296.pgm", "INDEX.txt line 3")


# --- byte order ---------------------------------------------------------------------------------
def test_byte_order_rule():
    # All no-data (2047 = 07 FF) is not ambiguous: swapped it reads 65287.
    be = np.full(100, 2047, ">u2").tobytes()
    assert detect_pgm_byte_order(be, 2047).order == "big"
    assert detect_pgm_byte_order(np.full(100, 2047, "<u2").tobytes(), 2047, default="big").order == "little"
    # Bytes 01 02 read 258 one way and 513 the other: both 11-bit, so the default decides, and says so.
    amb = detect_pgm_byte_order(bytes([1, 2]) * 50, 2047, default="little")
    assert amb.ambiguous and amb.order == "little" and "default" in amb.reason
    # The likelier order wins even when it has a few bad samples.
    v = np.arange(1000, dtype=np.uint16) % 2048
    v[:3] = 4000
    bo = detect_pgm_byte_order(v.astype(">u2").tobytes(), 2047, default="little")
    assert (bo.order, bo.over_big, bo.ambiguous) == ("big", 3, False)


def test_odd_sample_bytes_and_an_unknown_default_are_refused():
    with pytest.raises(RecordingError, match="16-bit samples: expected an even number of bytes, found 3"):
        detect_pgm_byte_order(b"\x00\x01\x02", 2047)
    with pytest.raises(ArgumentError, match="default: expected 'big' or 'little', found 'native'"):
        detect_pgm_byte_order(b"\x00\x01", 2047, default="native")


# --- PNM headers ----------------------------------------------------------------------------------
def test_pnm_header_with_newlines_and_comment(tmp_path):
    out, d, _ = _fakenect_folder(tmp_path / "hdr", header=b"P5\n# a comment\n640 480\n65535\n")
    np.testing.assert_array_equal(read_recording(out).frames[0].load(), d)


def test_truncated_pgm(tmp_path):
    out, _, _ = _fakenect_folder(tmp_path / "trunc")
    p = out / "d-100.500000-77.pgm"
    p.write_bytes(p.read_bytes()[:-1000])
    with pytest.raises(RecordingError, match=r"line 2: d-100\.500000-77\.pgm: wrong size: expected 614400 bytes "
                                             r".*found 613400 \(truncated\)"):
        read_recording(out)


@pytest.mark.parametrize("header, message", [
    (b"P6 640 480 65535\n", r"bad header: expected a P5 PGM header like 'P5 640 480 65535'"),
    (b"P5 640 488 65535\n", r"expected a 640 × 480 image \(depth\), found 640 × 488"),
    (b"P5 640 480 255\n", r"expected a largest value of 256\.\.65535 \(16-bit samples\), found 255"),
    (b"P5 640 x480 65535\n", r"bad header: expected 'P5 640 480 65535' \(width, height, largest value\)"),
])
def test_bad_header(tmp_path, header, message):
    out, _, _ = _fakenect_folder(tmp_path / "hdr", header=header)
    with pytest.raises(RecordingError, match=r"d-100\.500000-77\.pgm: " + message):
        read_recording(out)
