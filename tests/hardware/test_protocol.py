"""hardware.protocol: the camera's control commands and replies, the isochronous packet header and
stream layouts, and the device's depth parameters, against the protocol notes
(../shared/notes/kinect-v1-usb.md §2, §3, §6)."""
import struct

import numpy as np
import pytest

from calib.kinect import DepthModel
from hardware.errors import ProtocolError
from hardware.protocol import (LAYOUTS, DepthParameters, Opcode, decode_command, decode_reply, encode_command,
                               encode_reply, header_template, model_of, pack_packet_header, packet_sizes,
                               parse_packet_headers)


# --- control commands --------------------------------------------------------------------------------
def test_commands_and_replies_round_trip_and_are_checked():
    cmd = encode_command(Opcode.WRITE_REGISTER, 7, struct.pack("<2H", 0x06, 2))
    assert cmd[:2] == b"GM" and struct.unpack_from("<HHH", cmd, 2) == (2, Opcode.WRITE_REGISTER, 7)
    hdr, payload = decode_command(cmd)
    assert (hdr.cmd, hdr.tag, payload) == (Opcode.WRITE_REGISTER, 7, struct.pack("<2H", 0x06, 2))
    reply = encode_reply(Opcode.WRITE_REGISTER, 7, b"\x00\x00")
    assert decode_reply(reply, Opcode.WRITE_REGISTER, 7) == b"\x00\x00"
    with pytest.raises(ProtocolError, match="tag 8: it answers command 0x03 tag 7"):
        decode_reply(reply, Opcode.WRITE_REGISTER, 8)
    with pytest.raises(ProtocolError, match="magic b'XB'"):
        decode_reply(b"XB" + reply[2:], Opcode.WRITE_REGISTER, 7)
    with pytest.raises(ProtocolError, match="even number of bytes"):
        encode_command(Opcode.READ_REGISTER, 0, b"\x01")


def test_malformed_commands_and_replies_are_refused_saying_what_is_wrong():
    # the largest payload a command may carry is 0x3F8 bytes (notes §2): that much goes, 2 more do not
    assert len(encode_command(Opcode.WRITE_REGISTER, 1, bytes(0x3F8))) == 8 + 0x3F8
    with pytest.raises(ProtocolError, match=r"command 0x03: payload must be an even number of bytes ≤ 1016, "
                                            r"found 1018"):
        encode_command(Opcode.WRITE_REGISTER, 1, bytes(0x3F8 + 2))
    cmd = encode_command(Opcode.READ_REGISTER, 3, struct.pack("<H", 0x06))
    with pytest.raises(ProtocolError, match="command of 7 bytes: expected at least the 8-byte header"):
        decode_command(cmd[:7])
    with pytest.raises(ProtocolError, match=r"command magic b'RB': expected b'GM'"):
        decode_command(b"RB" + cmd[2:])
    with pytest.raises(ProtocolError, match="command 0x02: header says 2 payload bytes, found 4"):
        decode_command(cmd + b"\x00\x00")
    reply = encode_reply(Opcode.READ_REGISTER, 3, struct.pack("<2H", 0, 2))
    with pytest.raises(ProtocolError, match="reply to command 0x02: 5 bytes, shorter than its 8-byte header"):
        decode_reply(reply[:5], Opcode.READ_REGISTER, 3)
    with pytest.raises(ProtocolError, match="reply to command 0x02: header says 4 payload bytes, found 2"):
        decode_reply(reply[:-2], Opcode.READ_REGISTER, 3)
    with pytest.raises(ProtocolError, match="tag 3: it answers command 0x16 tag 3"):
        decode_reply(encode_reply(Opcode.ALGORITHM_PARAMS, 3, b""), Opcode.READ_REGISTER, 3)


def test_the_model_is_told_by_product_id_and_bcd_device():
    """Notes §1: 045E:02AE with bcdDevice 0x010B is a 1414, any other bcdDevice a newer model
    (1473); 045E:02BF is a Kinect for Windows."""
    assert model_of(0x02AE, 0x010B) == "1414"
    assert model_of(0x02AE, 0x010C) == "1473" and model_of(0x02AE, 0x0100) == "1473"
    assert model_of(0x02BF, 0x010B) == "K4W"


# --- isochronous packets -------------------------------------------------------------------------------
def test_packet_headers_parse_as_the_notes_say():
    h = pack_packet_header(0x75, 300, 1144, 0xDEADBEEF)
    assert h[:2] == b"RB" and h[3] == 0x75 and h[5] == 300 % 256
    assert h[6:8] == (1144).to_bytes(2, "big") and h[8:12] == (0xDEADBEEF).to_bytes(4, "little")
    p = parse_packet_headers(np.frombuffer(h, np.uint8)[None])
    assert p["magic_ok"][0] and p["flag"][0] == 0x75 and p["seq"][0] == 44 and p["size"][0] == 1144
    assert p["timestamp"][0] == 0xDEADBEEF
    assert [LAYOUTS[s].packets for s in ("depth", "ir", "rgb_bayer")] == [242, 205, 162]
    assert [LAYOUTS[s].last_payload_bytes for s in ("depth", "ir", "rgb_bayer")] == [1132, 1168, 12]


def test_each_streams_frame_travels_in_packets_of_the_notes_sizes():
    """Notes §3: frame bytes, 1760-byte depth packets and 1920-byte video packets (header
    included), the last one short; flags base | 1 start, | 2 middle, | 5 end; size big-endian."""
    want = {"depth": (422_400, 0x70, 1760, 1132), "ir": (390_400, 0x80, 1920, 1168),
            "rgb_bayer": (307_200, 0x80, 1920, 12)}
    for name, (frame_bytes, base, packet, last) in want.items():
        L = LAYOUTS[name]
        assert (L.frame_bytes, L.flag_base) == (frame_bytes, base), name
        sizes = packet_sizes(L)
        assert sizes == (packet,) * (L.packets - 1) + (12 + last,), name
        assert sum(sizes) - 12 * L.packets == frame_bytes, name
        h = header_template(L)
        assert h.shape == (L.packets, 8) and bytes(h[0, :2]) == b"RB", name
        assert h[:, 3].tolist() == [base | 1] + [base | 2] * (L.packets - 2) + [base | 5], name
        assert [int.from_bytes(bytes(r[6:8]), "big") for r in h] == list(sizes), name
        assert not h.flags.writeable
    assert (LAYOUTS["depth"].endpoint, LAYOUTS["ir"].endpoint, LAYOUTS["rgb_bayer"].endpoint) == (0x82, 0x81, 0x81)


def test_packet_headers_of_the_wrong_shape_are_refused():
    with pytest.raises(ValueError, match=r"expected packet slots \(N, ≥12\) uint8, found shape \(2, 11\)"):
        parse_packet_headers(np.zeros((2, 11), np.uint8))
    with pytest.raises(ValueError, match=r"found shape \(12,\)"):
        parse_packet_headers(np.zeros(12, np.uint8))
    bad = parse_packet_headers(np.frombuffer(pack_packet_header(0x81, 0, 1920, 0, magic=b"RC"), np.uint8)[None])
    assert not bad["magic_ok"][0]


# --- depth parameters ----------------------------------------------------------------------------------
def test_the_firmware_depth_formula_reproduces_the_depth_model():
    """libfreenect's raw → mm with the parameters the emulator reports equals the sensor's own
    inverse-disparity model (to float32 rounding of the parameters: < 0.01 mm within 4 m)."""
    m = DepthModel(focal_px=585.3, baseline_m=0.0748, doff=1092.5)
    p = DepthParameters.from_depth_model(m.focal_px, m.baseline_m, m.doff)
    b = bytearray(8)
    struct.pack_into("<H", b, 2, p.const_shift)
    p32 = DepthParameters.from_replies(p.fixed_params_payload(), bytes(b))   # through float32, as on the wire
    lo, hi = m.raw_range()
    raw = np.arange(lo, hi + 1)
    np.testing.assert_allclose(p32.raw_to_mm(raw), 1000 * m.z_from_raw(raw), atol=0.01)
    assert np.isnan(p32.raw_to_mm(2047))
    fb, doff = p32.depth_model_terms()
    assert fb == pytest.approx(m.fb, rel=1e-6) and doff == pytest.approx(m.doff, abs=1e-3)


def test_fixed_params_carry_four_little_endian_floats_at_offset_94():
    """Notes §6: the FIXED_PARAMS reply holds dcmos_emitter_dist, dcmos_rcmos_dist,
    reference_distance, reference_pixel_size as LE floats at offset 94 (322 bytes on a 1414);
    the const shift is the u16 after the status word of the ALGORITHM_PARAMS reply."""
    p = DepthParameters(7.5, 2.5, 120.0, 0.125, 201)       # exact in float32
    fixed = p.fixed_params_payload()
    assert len(fixed) == 322 and len(p.fixed_params_payload(334)) == 334
    assert struct.unpack_from("<4f", fixed, 94) == (7.5, 2.5, 120.0, 0.125)
    assert not fixed[:94].strip(b"\x00") and not fixed[110:].strip(b"\x00")
    assert DepthParameters.from_replies(fixed, struct.pack("<2H", 0, 201)) == p


def test_fixed_params_too_short_or_not_positive_are_refused():
    shift = struct.pack("<2H", 0, 200)
    with pytest.raises(ProtocolError, match="fixed parameters: expected at least 110 bytes, found 109"):
        DepthParameters.from_replies(bytes(109), shift)
    with pytest.raises(ProtocolError, match="const shift: expected a 4-byte reply, found 2 bytes"):
        DepthParameters.from_replies(bytes(322), shift[:2])
    zero_size = DepthParameters(7.5, 2.5, 120.0, 0.0, 200).fixed_params_payload()
    with pytest.raises(ProtocolError, match="expected positive emitter distance, reference distance and pixel size"):
        DepthParameters.from_replies(zero_size, shift)
