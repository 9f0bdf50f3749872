"""hardware.protocol: the camera's control commands and replies, the isochronous packet header and
stream layouts, and the device's depth parameters, against the protocol notes
(/work/shared/notes/kinect-v1-usb.md §2, §3, §6)."""
import struct

import numpy as np
import pytest

from calib.kinect import DepthModel
from hardware.errors import ProtocolError
from hardware.protocol import (LAYOUTS, DepthParameters, Opcode, decode_command, decode_reply, encode_command,
                               encode_reply, pack_packet_header, parse_packet_headers)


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
