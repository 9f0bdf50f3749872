"""The Kinect for Xbox 360's USB protocol: identifiers, the camera's control commands, the
isochronous packets' header, and the device's depth parameters.

Facts from ``shared/notes/kinect-v1-usb.md`` (libfreenect at 09a1f09: ``src/flags.c`` send_cmd,
``src/cameras.c`` stream_process and the parameter fetches, ``src/registration.c``
freenect_raw_to_mm). Both sides use this module: the driver (:mod:`hardware.pyusb_driver`)
and the emulated device (:mod:`hardware.usb_emulator`), so what one writes the other reads by
the same definitions, and a test of either against the notes pins both.
"""
from __future__ import annotations

import functools
import struct
from dataclasses import dataclass

import numpy as np

from hardware.errors import PackingError, ProtocolError

__all__ = ["VID_MICROSOFT", "PID_CAMERA", "PID_CAMERA_K4W", "PID_MOTOR", "PID_AUDIO", "PID_AUDIO_K4W", "AUDIO_PIDS",
           "BCD_1414", "ZERO_SERIAL", "K4W_ALT_SETTING", "FIXED_PARAMS_BYTES_NEWER", "EP_VIDEO", "EP_DEPTH",
           "ISO_SLOT_BYTES", "WMAXPACKETSIZE", "StreamLayout", "LAYOUTS", "HEADER_BYTES",
           "pack_packet_header", "parse_packet_headers", "CommandHeader", "encode_command",
           "decode_reply", "encode_reply", "decode_command", "Opcode", "Reg", "DepthParameters",
           "FIXED_PARAMS_BYTES_1414", "FIXED_PARAMS_OFFSET", "MotorRequest", "LED_CODES", "model_of"]

VID_MICROSOFT = 0x045E
PID_CAMERA = 0x02AE          # Kinect for Xbox 360 (models 1414, 1473)
PID_CAMERA_K4W = 0x02BF      # Kinect for Windows
PID_MOTOR = 0x02B0           # the 1414's motor, LED and accelerometer (control transfers only)
PID_AUDIO = 0x02AD           # the audio device of a 1414 / 1473 (its serial names a 1473)
PID_AUDIO_K4W = 0x02BE       # a Kinect for Windows' audio device (0x02C3, 0x02BB with other firmware)
AUDIO_PIDS = (PID_AUDIO, PID_AUDIO_K4W, 0x02C3, 0x02BB)   # libfreenect's fnusb_is_audio
BCD_1414 = 0x010B            # bcdDevice of a model 1414 camera; any other is a newer model
# What the camera of a model 1473 or a Kinect for Windows reports as its serial: the unit is
# known by its audio device's serial instead (libfreenect usb_libusb10.c, fnusb_list_device_attributes)
ZERO_SERIAL = "0000000000000000"
# A Kinect for Windows camera streams only in this alternate setting of interface 0, selected
# after claiming it (libfreenect usb_libusb10.c, fnusb_claim_camera)
K4W_ALT_SETTING = 1

EP_VIDEO = 0x81              # iso IN: Bayer or IR
EP_DEPTH = 0x82              # iso IN: depth
# wMaxPacketSize 0x0BC0: bits 12–11 = 1 (two transactions per microframe), bits 10–0 = 960 bytes
WMAXPACKETSIZE = 0x0BC0
ISO_SLOT_BYTES = 2 * 960     # what libusb_get_max_iso_packet_size gives: one packet's room (1920)

HEADER_BYTES = 12            # an iso packet's header


def model_of(id_product: int, bcd_device: int) -> str:
    """The camera's model from its product id and bcdDevice (1414, 1473 or K4W)."""
    if id_product == PID_CAMERA_K4W:
        return "K4W"
    return "1414" if bcd_device == BCD_1414 else "1473"


# --- isochronous packets -------------------------------------------------------------------------
@dataclass(frozen=True)
class StreamLayout:
    """How a stream's frame travels: its packets' flag base, payload sizes and count.

    Attributes
    ----------
    flag_base : int
        0x70 depth, 0x80 video; a packet's flag is base | 1 (start of frame), | 2 (middle), | 5 (end).
    frame_bytes : int
        Packed frame size (bytes).
    payload_bytes : int
        Payload of every packet but the last (bytes).
    endpoint : int
    """

    name: str
    flag_base: int
    frame_bytes: int
    payload_bytes: int
    endpoint: int

    @property
    def packets(self) -> int:
        """Isochronous packets per frame (the last one short)."""
        return -(-self.frame_bytes // self.payload_bytes)

    @property
    def last_payload_bytes(self) -> int:
        """Payload bytes of a frame's last packet."""
        return self.frame_bytes - (self.packets - 1) * self.payload_bytes

    @property
    def sof(self) -> int:
        """The packet-header flag of a frame's first packet."""
        return self.flag_base | 1

    @property
    def mof(self) -> int:
        """The packet-header flag of a frame's middle packets."""
        return self.flag_base | 2

    @property
    def eof(self) -> int:
        """The packet-header flag of a frame's last packet."""
        return self.flag_base | 5


DEPTH_PAYLOAD, VIDEO_PAYLOAD = 1748, 1908     # packet sizes 1760 and 1920 less the header
LAYOUTS = {
    "depth": StreamLayout("depth", 0x70, 640 * 480 * 11 // 8, DEPTH_PAYLOAD, EP_DEPTH),       # 242 packets
    "ir": StreamLayout("ir", 0x80, 640 * 488 * 10 // 8, VIDEO_PAYLOAD, EP_VIDEO),             # 205 packets
    "rgb_bayer": StreamLayout("rgb_bayer", 0x80, 640 * 480, VIDEO_PAYLOAD, EP_VIDEO),        # 162 packets
}


# An iso packet's 12-byte header: magic 'RB', pad, flag, unknown, seq (u8), size (u16 big-endian,
# header included), timestamp (u32 little-endian).
_HDR = struct.Struct(">2sBBBBH")     # magic, pad, flag, unk, seq, size (big-endian)


@functools.lru_cache(maxsize=None)
def packet_sizes(layout: "StreamLayout") -> tuple[int, ...]:
    """Each packet's size field (bytes, header included) for the places of one frame."""
    return (HEADER_BYTES + layout.payload_bytes,) * (layout.packets - 1) + (HEADER_BYTES + layout.last_payload_bytes,)


@functools.lru_cache(maxsize=None)
def header_template(layout: "StreamLayout") -> np.ndarray:
    """The first 8 header bytes of each place of one frame, sequence number 0: magic, flag
    (start, middle, end) and size — what the device sends and the host expects (read-only).

    Returns
    -------
    ndarray (packets, 8) uint8
    """
    h = np.zeros((layout.packets, 8), np.uint8)
    h[:, 0], h[:, 1], h[:, 3] = ord("R"), ord("B"), layout.mof
    h[0, 3], h[-1, 3] = layout.sof, layout.eof
    h[:, 6:8] = np.asarray(packet_sizes(layout), ">u2").view(np.uint8).reshape(-1, 2)
    h.flags.writeable = False
    return h


def pack_packet_header(flag: int, seq: int, size: int, timestamp: int, magic: bytes = b"RB") -> bytes:
    """The 12 bytes of a packet header (``magic`` other than b'RB' only to test a driver)."""
    return _HDR.pack(magic, 0, flag, 0, seq & 0xFF, size) + struct.pack("<I", timestamp & 0xFFFFFFFF)


def parse_packet_headers(slots: np.ndarray) -> dict[str, np.ndarray]:
    """The headers of many packets at once.

    Parameters
    ----------
    slots : ndarray (N, S) uint8
        N packet slots (S ≥ 12 bytes each, e.g. PyUSB's 1920-byte stride).

    Returns
    -------
    dict of ndarray (N,)
        ``magic_ok`` (bool), ``flag``, ``seq``, ``size`` (big-endian u16, header included),
        ``timestamp`` (little-endian u32), all int64.
    """
    s = np.asarray(slots, dtype=np.uint8)
    if s.ndim != 2 or s.shape[1] < HEADER_BYTES:
        raise PackingError(f"expected packet slots (N, ≥{HEADER_BYTES}) uint8, found shape {s.shape}")
    h = s[:, :HEADER_BYTES].astype(np.int64)
    return {"magic_ok": (h[:, 0] == 0x52) & (h[:, 1] == 0x42), "flag": h[:, 3], "seq": h[:, 5],
            "size": (h[:, 6] << 8) | h[:, 7],
            "timestamp": h[:, 8] | (h[:, 9] << 8) | (h[:, 10] << 16) | (h[:, 11] << 24)}


# --- control commands ----------------------------------------------------------------------------
class Opcode:
    READ_REGISTER = 0x02
    WRITE_REGISTER = 0x03
    FIXED_PARAMS = 0x04          # "zero plane" information
    ALGORITHM_PARAMS = 0x16      # const shift and registration tables
    CMOS_REGISTER = 0x95


class Reg:
    """Camera registers the driver writes (notes §2)."""
    VIDEO_STREAM = 0x05          # 0 stop, 1 Bayer, 3 IR
    DEPTH_STREAM = 0x06          # 0 stop, 2 start
    VIDEO_FORMAT, VIDEO_RES, VIDEO_FPS = 0x0C, 0x0D, 0x0E
    DEPTH_FORMAT, DEPTH_RES, DEPTH_FPS = 0x12, 0x13, 0x14     # format 3 = 11-bit, 2 = 10-bit
    IR_BRIGHTNESS = 0x15
    DEPTH_MIRROR = 0x17
    IR_FORMAT, IR_RES, IR_FPS = 0x19, 0x1A, 0x1B
    VIDEO_MIRROR, IR_MIRROR = 0x47, 0x48
    PROJECTOR_CYCLE = 0x105      # 0: the projector does not cycle on its own


CMD_MAGIC, REPLY_MAGIC = b"GM", b"RB"
_CMD = struct.Struct("<2sHHH")     # magic, len (payload words), cmd, tag
MAX_PAYLOAD = 0x3F8                # bytes of payload a command may carry (0x400 less the header)


@dataclass(frozen=True)
class CommandHeader:
    magic: bytes
    words: int
    cmd: int
    tag: int


def encode_command(cmd: int, tag: int, payload: bytes) -> bytes:
    """A control OUT command: 'GM' header + payload (an even number of bytes ≤ 0x3F8)."""
    if len(payload) % 2 or len(payload) > MAX_PAYLOAD:
        raise ProtocolError(f"command 0x{cmd:02x}: payload must be an even number of bytes ≤ {MAX_PAYLOAD}, "
                            f"found {len(payload)}")
    return _CMD.pack(CMD_MAGIC, len(payload) // 2, cmd, tag & 0xFFFF) + payload


def decode_command(data: bytes) -> tuple[CommandHeader, bytes]:
    """The device's side: header and payload of a command (ProtocolError when malformed)."""
    if len(data) < 8:
        raise ProtocolError(f"command of {len(data)} bytes: expected at least the 8-byte header")
    magic, words, cmd, tag = _CMD.unpack_from(data)
    if magic != CMD_MAGIC:
        raise ProtocolError(f"command magic {magic!r}: expected {CMD_MAGIC!r}")
    payload = bytes(data[8:])
    if words * 2 != len(payload):
        raise ProtocolError(f"command 0x{cmd:02x}: header says {words * 2} payload bytes, found {len(payload)}")
    return CommandHeader(magic, words, cmd, tag), payload


def encode_reply(cmd: int, tag: int, payload: bytes) -> bytes:
    """The device's side: an 'RB' reply to command ``cmd`` with tag ``tag``."""
    return _CMD.pack(REPLY_MAGIC, len(payload) // 2, cmd, tag & 0xFFFF) + payload


def decode_reply(data: bytes, cmd: int, tag: int) -> bytes:
    """The payload of a reply to (``cmd``, ``tag``), checked as libfreenect's send_cmd checks it.

    Raises
    ------
    ProtocolError
        Shorter than a header, bad magic, another command or tag, a length that disagrees.
    """
    if len(data) < 8:
        raise ProtocolError(f"reply to command 0x{cmd:02x}: {len(data)} bytes, shorter than its 8-byte header")
    magic, words, rcmd, rtag = _CMD.unpack_from(data)
    if magic != REPLY_MAGIC:
        raise ProtocolError(f"reply to command 0x{cmd:02x}: magic {magic!r}, expected {REPLY_MAGIC!r}")
    if rcmd != cmd or rtag != (tag & 0xFFFF):
        raise ProtocolError(f"reply to command 0x{cmd:02x} tag {tag}: it answers command 0x{rcmd:02x} tag {rtag}")
    payload = bytes(data[8:])
    if words * 2 != len(payload):
        raise ProtocolError(f"reply to command 0x{cmd:02x}: header says {words * 2} payload bytes, "
                            f"found {len(payload)}")
    return payload


# --- the device's depth parameters ---------------------------------------------------------------
FIXED_PARAMS_BYTES_1414 = 322    # reply payload of FIXED_PARAMS on a 1414
FIXED_PARAMS_BYTES_NEWER = 334   # … and on a 1473 / K4W (libfreenect's zero_plane_res)
FIXED_PARAMS_OFFSET = 94         # where its four little-endian floats start in the payload
PARAMETER_COEFFICIENT = 4.0      # libfreenect registration.c's constants
SHIFT_SCALE = 10.0
S2D_CONST_OFFSET = 0.375


@dataclass(frozen=True)
class DepthParameters:
    """The device's own depth parameters, as its firmware reports them.

    Attributes
    ----------
    dcmos_emitter_dist_cm : float
        Projector (emitter) to IR camera (≈ 7.5 cm).
    dcmos_rcmos_dist_cm : float
        IR camera to RGB camera (≈ 2.4 cm).
    reference_distance_mm : float
        The zero plane's distance (≈ 120 mm).
    reference_pixel_size_mm : float
        A pixel's size on the zero plane (≈ 0.104 mm).
    const_shift : int
        The raw shift's constant offset (≈ 200).
    """

    dcmos_emitter_dist_cm: float
    dcmos_rcmos_dist_cm: float
    reference_distance_mm: float
    reference_pixel_size_mm: float
    const_shift: int

    def raw_to_mm(self, raw) -> np.ndarray:
        """Depth z (mm, float64) of raw 11-bit values by the firmware's parameters
        (libfreenect's freenect_raw_to_mm); NaN for 2047 (no data)."""
        r = np.asarray(raw, dtype=np.float64)
        x = (r - PARAMETER_COEFFICIENT * self.const_shift) / PARAMETER_COEFFICIENT - S2D_CONST_OFFSET
        m = x * self.reference_pixel_size_mm
        with np.errstate(divide="ignore", invalid="ignore"):
            z = SHIFT_SCALE * (m * self.reference_distance_mm / (self.dcmos_emitter_dist_cm - m)
                               + self.reference_distance_mm)
        return np.where((r < 2047) & (z > 0), z, np.nan)

    def depth_model_terms(self) -> tuple[float, float]:
        """(f·b in px·m, doff) of the equivalent inverse-disparity model z = 8·f·b/(doff − raw)
        (:class:`calib.kinect.DepthModel`): the firmware's formula is exactly that form, with
        doff = 4E/ps + 4c + 1.5 and 8·f·b = 40·Z0·E/ps mm (E emitter distance, ps pixel size,
        Z0 reference distance, c const shift)."""
        E, ps, Z0 = self.dcmos_emitter_dist_cm, self.reference_pixel_size_mm, self.reference_distance_mm
        doff = 4.0 * E / ps + PARAMETER_COEFFICIENT * self.const_shift + PARAMETER_COEFFICIENT * S2D_CONST_OFFSET
        fb_m = SHIFT_SCALE * PARAMETER_COEFFICIENT * Z0 * E / ps / 8.0 / 1000.0
        return fb_m, doff

    @classmethod
    def from_depth_model(cls, focal_px: float, baseline_m: float, doff: float, rgb_distance_m: float = 0.025,
                         const_shift: int = 200) -> "DepthParameters":
        """The firmware parameters that reproduce an inverse-disparity depth model exactly (the
        emulated device reports these for the simulated sensor it streams)."""
        E = 100.0 * baseline_m
        ps = 4.0 * E / (doff - PARAMETER_COEFFICIENT * const_shift - PARAMETER_COEFFICIENT * S2D_CONST_OFFSET)
        Z0 = 8.0 * focal_px * baseline_m * 1000.0 * ps / (SHIFT_SCALE * PARAMETER_COEFFICIENT * E)
        return cls(E, 100.0 * rgb_distance_m, Z0, ps, int(const_shift))

    def fixed_params_payload(self, size: int = FIXED_PARAMS_BYTES_1414) -> bytes:
        """The FIXED_PARAMS reply payload: status 0, the four floats at their offset, zeros elsewhere
        (the rest of the block is not used by the driver)."""
        b = bytearray(size)
        struct.pack_into("<4f", b, FIXED_PARAMS_OFFSET, self.dcmos_emitter_dist_cm, self.dcmos_rcmos_dist_cm,
                         self.reference_distance_mm, self.reference_pixel_size_mm)
        return bytes(b)

    @classmethod
    def from_replies(cls, fixed_params: bytes, const_shift_reply: bytes) -> "DepthParameters":
        """Parse the FIXED_PARAMS payload and the const-shift ALGORITHM_PARAMS payload.

        Raises
        ------
        ProtocolError
            A payload too short, or parameters that are not finite and positive.
        """
        if len(fixed_params) < FIXED_PARAMS_OFFSET + 16:
            raise ProtocolError(f"fixed parameters: expected at least {FIXED_PARAMS_OFFSET + 16} bytes, "
                                f"found {len(fixed_params)}")
        if len(const_shift_reply) < 4:
            raise ProtocolError(f"const shift: expected a 4-byte reply, found {len(const_shift_reply)} bytes")
        e, r, z0, ps = struct.unpack_from("<4f", fixed_params, FIXED_PARAMS_OFFSET)
        (shift,) = struct.unpack_from("<H", const_shift_reply, 2)
        p = cls(float(e), float(r), float(z0), float(ps), int(shift))
        if not all(np.isfinite(v) and v > 0 for v in (e, z0, ps)):
            raise ProtocolError(f"fixed parameters: expected positive emitter distance, reference distance and "
                                f"pixel size, found {p}")
        return p


# --- motor (device 02B0) ---------------------------------------------------------------------------
class MotorRequest:
    SET_LED = 0x06
    SET_TILT = 0x31
    GET_STATE = 0x32
    STATE_BYTES = 10


LED_CODES = {"off": 0, "green": 1, "red": 2, "yellow": 3, "blink_green": 4, "blink_red_yellow": 6}
