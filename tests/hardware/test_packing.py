"""hardware.packing: the Kinect's MSB-first 11-bit depth and 10-bit IR formats, both ways."""
import numpy as np
import pytest

from hardware.errors import PackingError
from hardware.packing import (DEPTH_FRAME_BYTES, DEPTH_SHAPE, IR_FRAME_BYTES, IR_SHAPE, pack_10bit, pack_11bit,
                              packed_size, unpack_10bit, unpack_11bit)


def _formulas_11bit(data: bytes) -> np.ndarray:
    """The bit formulas of notes/kinect-v1-usb.md §4, written out byte by byte: an independent
    reference for the word-based unpacker."""
    b = np.frombuffer(data, np.uint8).reshape(-1, 11).astype(np.uint16)
    p = np.empty((b.shape[0], 8), np.uint16)
    p[:, 0] = b[:, 0] << 3 | b[:, 1] >> 5
    p[:, 1] = (b[:, 1] & 0x1F) << 6 | b[:, 2] >> 2
    p[:, 2] = (b[:, 2] & 3) << 9 | b[:, 3] << 1 | b[:, 4] >> 7
    p[:, 3] = (b[:, 4] & 0x7F) << 4 | b[:, 5] >> 4
    p[:, 4] = (b[:, 5] & 0xF) << 7 | b[:, 6] >> 1
    p[:, 5] = (b[:, 6] & 1) << 10 | b[:, 7] << 2 | b[:, 8] >> 6
    p[:, 6] = (b[:, 8] & 0x3F) << 5 | b[:, 9] >> 3
    p[:, 7] = (b[:, 9] & 7) << 8 | b[:, 10]
    return p.reshape(-1)


def _formulas_10bit(data: bytes) -> np.ndarray:
    b = np.frombuffer(data, np.uint8).reshape(-1, 5).astype(np.uint16)
    p = np.empty((b.shape[0], 4), np.uint16)
    p[:, 0] = b[:, 0] << 2 | b[:, 1] >> 6
    p[:, 1] = (b[:, 1] & 0x3F) << 4 | b[:, 2] >> 4
    p[:, 2] = (b[:, 2] & 0xF) << 6 | b[:, 3] >> 2
    p[:, 3] = (b[:, 3] & 3) << 8 | b[:, 4]
    return p.reshape(-1)


# --- hand-computed examples ---------------------------------------------------------------------
# 11-bit, pixels 2047, 0, 1, 0, 0, 1024, 0, 0x123 as one MSB-first bit stream:
#   bits  0–10  p0 = 11111111111       → b0 = FF, top 3 bits of b1 = 111
#   bits 11–21  p1 = 0                 → b1 = 111 00000 = E0, b2 bits 0–5 = 0
#   bits 22–32  p2 = 00000000001       → b2 = 00, b3 = 00, b4's top bit = 1 → b4 = 80
#   bits 33–54  p3, p4 = 0             → b5 = 00, b6 bits 0–6 = 0
#   bits 55–65  p5 = 10000000000       → b6's low bit = 1 → b6 = 01, b7 = 00, b8's top 2 bits = 0
#   bits 66–76  p6 = 0                 → b8 = 00, b9's top 5 bits = 0
#   bits 77–87  p7 = 001 0010 0011     → b9 = 00000 001 = 01, b10 = 23
HAND_11_PIXELS = [2047, 0, 1, 0, 0, 1024, 0, 0x123]
HAND_11_BYTES = bytes([0xFF, 0xE0, 0x00, 0x00, 0x80, 0x00, 0x01, 0x00, 0x00, 0x01, 0x23])
# 10-bit, pixels 1023, 0, 0x201, 0x155: 1111111111 0000000000 1000000001 0101010101
#   → 11111111 11000000 00001000 00000101 01010101 = FF C0 08 05 55
HAND_10_PIXELS = [1023, 0, 0x201, 0x155]
HAND_10_BYTES = bytes([0xFF, 0xC0, 0x08, 0x05, 0x55])


def test_hand_computed_11bit_both_ways():
    assert unpack_11bit(HAND_11_BYTES, shape=(1, 8)).tolist() == [HAND_11_PIXELS]
    assert pack_11bit(np.array([HAND_11_PIXELS], np.uint16)) == HAND_11_BYTES
    # The same group in the middle of a frame's row: its neighbours do not leak into it.
    row = np.zeros((2, 16), np.uint16)
    row[1, 8:] = HAND_11_PIXELS
    packed = pack_11bit(row)
    assert packed[33:44] == HAND_11_BYTES and packed[:33] == bytes(33)


def test_hand_computed_10bit_both_ways():
    assert unpack_10bit(HAND_10_BYTES, shape=(1, 4)).tolist() == [HAND_10_PIXELS]
    assert pack_10bit(np.array([HAND_10_PIXELS], np.uint16)) == HAND_10_BYTES


def test_unpack_agrees_with_the_byte_formulas_on_random_bytes():
    rng = np.random.default_rng(11)
    d = rng.integers(0, 256, DEPTH_FRAME_BYTES, dtype=np.uint8).tobytes()
    np.testing.assert_array_equal(unpack_11bit(d).reshape(-1), _formulas_11bit(d))
    i = rng.integers(0, 256, IR_FRAME_BYTES, dtype=np.uint8).tobytes()
    np.testing.assert_array_equal(unpack_10bit(i).reshape(-1), _formulas_10bit(i))


# --- round trips --------------------------------------------------------------------------------
def test_round_trip_random_full_frames_bit_exact():
    rng = np.random.default_rng(5)
    depth = rng.integers(0, 2048, DEPTH_SHAPE, dtype=np.uint16)
    depth[rng.random(DEPTH_SHAPE) < 0.1] = 2047                   # no-data pixels, as real frames have
    packed = pack_11bit(depth)
    assert len(packed) == DEPTH_FRAME_BYTES == 422_400
    out = unpack_11bit(packed)
    assert out.dtype == np.uint16 and out.shape == (480, 640)
    np.testing.assert_array_equal(out, depth)
    assert pack_11bit(out) == packed

    ir = rng.integers(0, 1024, IR_SHAPE, dtype=np.uint16)
    packed = pack_10bit(ir)
    assert len(packed) == IR_FRAME_BYTES == 390_400
    out = unpack_10bit(packed)
    assert out.dtype == np.uint16 and out.shape == (488, 640)
    np.testing.assert_array_equal(out, ir)


@pytest.mark.parametrize("value", [0, 1, 1023, 1024, 2046, 2047])
def test_round_trip_edge_values_11bit(value):
    a = np.full((8, 16), value, np.uint16)
    np.testing.assert_array_equal(unpack_11bit(pack_11bit(a), shape=a.shape), a)


@pytest.mark.parametrize("value", [0, 1, 512, 1022, 1023])
def test_round_trip_edge_values_10bit(value):
    a = np.full((4, 8), value, np.uint16)
    np.testing.assert_array_equal(unpack_10bit(pack_10bit(a), shape=a.shape), a)


def test_all_ones_and_alternating_bits():
    assert pack_11bit(np.full((1, 8), 2047, np.uint16)) == b"\xff" * 11
    assert pack_10bit(np.full((1, 4), 1023, np.uint16)) == b"\xff" * 5
    a = np.tile(np.array([0b10101010101, 0b01010101010], np.uint16), 4).reshape(1, 8)
    np.testing.assert_array_equal(unpack_11bit(pack_11bit(a), shape=(1, 8)), a)
    # 0x555 / 0x2AA alternating makes the stream 1010…: every byte AA
    assert pack_11bit(a) == b"\xaa" * 11


def test_other_integer_dtypes_and_10bit_depth_mode():
    rng = np.random.default_rng(3)
    a = rng.integers(0, 2048, (4, 8), dtype=np.int64)
    np.testing.assert_array_equal(unpack_11bit(pack_11bit(a), shape=(4, 8)), a)
    # 10-bit depth (register 0x12 = 2) is 640 × 480 at 10 bits: 384,000 bytes.
    d = rng.integers(0, 1024, DEPTH_SHAPE, dtype=np.uint16)
    packed = pack_10bit(d)
    assert len(packed) == packed_size(DEPTH_SHAPE, 10) == 384_000
    np.testing.assert_array_equal(unpack_10bit(packed, shape=DEPTH_SHAPE), d)


def test_accepts_bytes_bytearray_memoryview_and_uint8_arrays():
    rng = np.random.default_rng(8)
    raw = rng.integers(0, 256, 22, dtype=np.uint8)
    want = _formulas_11bit(raw.tobytes()).reshape(2, 8)
    for data in (raw.tobytes(), bytearray(raw.tobytes()), memoryview(raw.tobytes()), raw, raw.reshape(2, 11),
                 np.repeat(raw, 2)[::2]):   # the last one is not contiguous
        np.testing.assert_array_equal(unpack_11bit(data, shape=(2, 8)), want)
    raw10 = raw[:20]
    for data in (raw10.tobytes(), bytearray(raw10.tobytes()), memoryview(raw10.tobytes()), raw10):
        np.testing.assert_array_equal(unpack_10bit(data, shape=(4, 4)), _formulas_10bit(raw10.tobytes()).reshape(4, 4))


def test_unpacked_array_is_writable_and_owns_its_data():
    out = unpack_11bit(bytes(DEPTH_FRAME_BYTES))
    out[0, 0] = 7   # a view of the input buffer would be read-only
    assert out[0, 0] == 7


# --- bad input ------------------------------------------------------------------------------------
def test_wrong_byte_count_names_expected_and_found():
    with pytest.raises(PackingError, match=r"expected 422400 bytes .*480×640.*found 422399"):
        unpack_11bit(bytes(DEPTH_FRAME_BYTES - 1))
    with pytest.raises(PackingError, match=r"expected 390400 bytes .*found 384000"):
        unpack_10bit(bytes(384_000))
    with pytest.raises(ValueError):   # a ValueError, for callers that catch those
        unpack_11bit(b"")


def test_unpack_rejects_non_byte_data_and_bad_shapes():
    with pytest.raises(PackingError, match="found an array of uint16"):
        unpack_11bit(np.zeros(DEPTH_FRAME_BYTES // 2, np.uint16))
    with pytest.raises(PackingError, match="found list"):
        unpack_10bit([0] * 5, shape=(1, 4))
    with pytest.raises(PackingError, match=r"multiple of 8"):
        unpack_11bit(bytes(11), shape=(1, 7))
    with pytest.raises(PackingError, match=r"multiple of 4"):
        unpack_10bit(bytes(5), shape=(1, 3))
    with pytest.raises(PackingError, match=r"\(rows, columns\)"):
        unpack_11bit(bytes(11), shape=(8,))
    with pytest.raises(PackingError, match=r"positive"):
        unpack_11bit(b"", shape=(0, 8))


def test_pack_rejects_out_of_range_values_naming_where():
    a = np.zeros((2, 8), np.uint16)
    a[1, 3] = 2048
    with pytest.raises(PackingError, match=r"0\.\.2047 \(11 bits\), found 2048 at row 1, column 3"):
        pack_11bit(a)
    b = np.zeros((1, 4), np.int32)
    b[0, 2] = -1
    with pytest.raises(PackingError, match=r"0\.\.1023 \(10 bits\), found -1 at row 0, column 2"):
        pack_10bit(b)
    with pytest.raises(PackingError, match="found 1024"):
        pack_10bit(np.full((1, 4), 1024, np.uint16))


def test_pack_rejects_wrong_dtype_and_shape():
    with pytest.raises(PackingError, match="dtype float64"):
        pack_11bit(np.zeros((1, 8)))
    with pytest.raises(PackingError, match="dtype bool"):
        pack_10bit(np.zeros((1, 4), bool))
    with pytest.raises(PackingError, match=r"2-D image .*found shape \(8,\)"):
        pack_11bit(np.zeros(8, np.uint16))
    with pytest.raises(PackingError, match="multiple of 8"):
        pack_11bit(np.zeros((3, 3), np.uint16))
    with pytest.raises(PackingError, match="found list"):
        pack_11bit([[0] * 8])
