"""An emulated Kinect for Xbox 360 at the USB level: a PyUSB backend that plays the device's side.

The driver (:mod:`hardware.pyusb_driver`) is the same code that runs a real Kinect; given this
backend (``usb.core.find(backend=EmulatorBackend(...))``) it enumerates emulated devices, reads
their descriptors and serial strings, sends 'GM' commands and polls for 'RB' replies, writes
registers, and reads isochronous packets with real headers, sequence numbers and sizes, laid out
as PyUSB's libusb1 backend lays them (one packet per 1920-byte slot; the read returns the sum of
the packets' lengths, not their lengths: the notes' "PyUSB caveat"). What it streams is what a
frame source gives — a :class:`hardware.device.Device`, typically the simulated one, so the
frames are the simulator's, packed into the Kinect's wire formats.

Faults can be injected (:class:`Faults`): packets lost at random, bad magic, a sequence jump, a
stall (no packets: the read times out), unplugging after some packets, permission denied and
device busy on opening, register writes answered with a non-zero status.

Each emulated Kinect is the USB devices its model has, all behind the Kinect's own hub (their
``port_numbers`` share the hub's path, which is how the driver pairs them):

- model 1414: the camera (045E:02AE, bcdDevice 0x010B, with its serial string), the motor
  (045E:02B0) and the audio device (045E:02AD, with a serial of its own);
- model 1473: the camera (045E:02AE, another bcdDevice) reporting the all-zero serial, and the
  audio device, whose serial is the unit's (no motor device: a 1473 drives its motor through
  the audio device, after a firmware upload this emulator does not play);
- Kinect for Windows: the camera 045E:02BF, zero serial, and its audio device 045E:02BE. Its
  camera's interface 0 has two alternate settings, and only setting 1 has the iso endpoints:
  a transfer on them in setting 0 fails as libusb fails it on Linux (LIBUSB_ERROR_IO: the
  kernel finds no such endpoint in the current setting).

The audio device has only its descriptors and serial string here (no endpoints: the driver
reads nothing else of it).
"""
from __future__ import annotations

import array
import errno
import functools
from collections import deque
import struct
import threading
import time
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import usb.backend
import usb.core

from calib.errors import ArgumentError
from hardware.device import AccelReading, Device, DeviceInfo, Frame, STREAMS
from hardware.errors import ProtocolError, StreamError
from hardware.protocol import (BCD_1414, EP_DEPTH, EP_VIDEO, FIXED_PARAMS_BYTES_1414, FIXED_PARAMS_BYTES_NEWER,
                               HEADER_BYTES, ISO_SLOT_BYTES, K4W_ALT_SETTING, LAYOUTS, LED_CODES, PID_AUDIO,
                               PID_AUDIO_K4W, PID_CAMERA, PID_CAMERA_K4W, PID_MOTOR, VID_MICROSOFT, WMAXPACKETSIZE,
                               ZERO_SERIAL, DepthParameters, MotorRequest, Opcode, Reg, decode_command, encode_reply,
                               header_template, packet_sizes)

__all__ = ["Faults", "EmulatedKinect", "EmulatorBackend", "EmulatedIsoTransport", "ArrayDevice", "TICKS_PER_S"]

TICKS_PER_S = 60_000_000          # the device timestamp's clock (a convention of this emulator)
MODELS = ("1414", "1473", "K4W")
BCD_NEWER = 0x010C                # a 1473's / K4W's camera bcdDevice: any but 0x010B says "newer" (this one is ours)
LIBUSB_ERROR_IO = -1
MICROFRAME_S = 125e-6
BUS_BATCH_MICROFRAMES = 8         # the wall-clock bus sends its microframes a millisecond at a time
FRAME_PERIOD_S = 1 / 30
# A device paced by its host (EmulatedKinect paced_by) looks for demand every 2 ms, and reads
# another frame when the last has not arrived whole within half a second (lost on the wire).
PACED_POLL_S = 0.002
PACED_RESEND_S = 0.5
LANGID_EN_US = 0x0409


def _usb_error(code: int, text: str) -> usb.core.USBError:
    return usb.core.USBError(text, error_code=-code, errno=code)


@dataclass
class Faults:
    """What to get wrong, and when (counts are of packets the device sends on that endpoint).

    Attributes
    ----------
    loss_rate : float
        Probability that a packet is lost on the way (the device sent it: its sequence number
        is used up).
    bad_magic_rate : float
        Probability that a packet arrives with its magic corrupted.
    seq_jump_after : int or None
        After this many packets the sequence number jumps by ``seq_jump`` (a device glitch).
    seq_jump : int
    stall_after : int or None
        After this many packets the endpoint sends nothing (its transfers come back empty).
    unplug_after : int or None
        After this many packets (on any endpoint) the device is gone: every call fails with
        ENODEV, as libusb reports an unplugged device.
    open_error : str or None
        ``"permission"``: opening fails with EACCES; ``"busy"``: claiming the interface fails
        with EBUSY.
    write_status_reply : tuple of int, or None
        The payload words (u16) every register write is answered with in place of the ACK
        ``[0000]``; the register is written all the same. ``(0x0005, 0x0001)`` is what real
        1414 units have been seen answering while streaming normally (a non-zero first, status,
        word; libfreenect only warns).
    seed : int
        Seeds the random faults.
    """

    loss_rate: float = 0.0
    bad_magic_rate: float = 0.0
    seq_jump_after: int | None = None
    seq_jump: int = 3
    stall_after: int | None = None
    unplug_after: int | None = None
    open_error: str | None = None
    write_status_reply: tuple | None = None
    seed: int = 0


class ArrayDevice(Device):
    """A frame source of given arrays, each stream's played in turn and round again: what the
    emulator streams in tests and benchmarks where rendering each frame would cost too long.

    Parameters
    ----------
    frames : dict str → sequence of ndarray
        Per stream, its frames (shapes and dtypes as :data:`hardware.device.STREAMS`).
    serial : str
    accel_counts : (3,) int
        What the accelerometer reads.
    """

    def __init__(self, frames: dict, serial: str = "A00000E0000000EM", accel_counts=(0, 819, 0)):
        super().__init__(DeviceInfo(serial, "array", backend="array"))
        self.frames = {k: list(v) for k, v in frames.items()}
        self.index = {k: 0 for k in STREAMS}
        self.accel_counts = np.asarray(accel_counts)
        self.tilt_deg, self.led = 0.0, "green"

    def _open_device(self): pass

    def _close_device(self): pass

    def _start(self, stream):
        if not self.frames.get(stream):
            raise StreamError(f"array device {self.serial}: no {stream} frames were given")

    def _stop(self, stream): pass

    def _read_frame(self, stream, timeout_s):
        k = self.index[stream]
        self.index[stream] += 1
        data = self.frames[stream][k % len(self.frames[stream])]
        return Frame(stream, data, k, time.monotonic(), k, self.serial, projector=stream != "rgb_bayer" or None)

    def _accelerometer(self):
        return AccelReading(self.accel_counts.copy(), self.tilt_deg, "stopped")

    def _set_tilt(self, degrees):
        self.tilt_deg = degrees

    def _set_led(self, state):
        self.led = state


class _Stream:
    """One stream's packets as the device sends them: frames from the source, cut into packets."""

    def __init__(self, name: str, kinect: "EmulatedKinect"):
        self.name = name
        self.layout = LAYOUTS[name]
        self.kinect = kinect
        self.seq = 0
        self.frame_index = 0
        # the current frame's packets, laid out as they land in a transfer: packet k in row k
        # (header and payload, the rest of its 1920-byte slot zero), its length in lengths[k]
        # (0: lost on the wire); pos: the next to send
        self.slots = np.zeros((0, ISO_SLOT_BYTES), np.uint8)
        self.lengths: list[int] = []
        self.pos = 0
        self.idle = 0                      # empty microframes before the next frame
        self.sent = 0
        self._numbered = True                  # the slots carry their sequence numbers
        self._payload_cache: dict = {}

    # -- the wall clock: frames made ahead, the bus keeps time ------------------------------------------
    def start_producer(self) -> None:
        """Wall clock: read the source on a thread of its own, at most at the frame rate; the
        bus sends the newest frame read each frame period (the same one again while the next is
        not ready: a renderer is slower than 30 frames a second, the bus is not). With the
        device's ``repeat_frames`` off, a frame is sent once and the frame periods until the
        next one is read are empty: every frame the host gets was read after the stream
        started, as a capture that moves a board between frames needs."""
        # (the newest frame read from the source, how many were read since the start): one
        # tuple, replaced whole, so the bus never pairs a frame with another's count
        self.latest: tuple[np.ndarray | None, int] = (None, 0)
        self._sent_made = 0                 # the count of the frame the bus sent last
        self._producing = threading.Event()
        self._producing.set()
        self._producer = threading.Thread(target=self._produce, name=f"emulated-{self.name}-frames", daemon=True)
        self._producer.start()

    def stop_producer(self) -> None:
        """Stop the frame-producing thread, if one runs; waits at most 5 s."""
        p = getattr(self, "_producer", None)
        if p is not None:
            self._producing.clear()
            p.join(timeout=5.0)
            self._producer = None

    def _produce(self) -> None:
        next_t = time.monotonic()
        paced = self.kinect.paced_by
        made_at = 0.0
        while self._producing.is_set():
            if paced is not None:
                # a frame only while the host waits for one, and none ahead of what it has
                # received — unless the last one has been on its way too long (lost on the wire)
                waiting, got = paced(self.name)
                made = self.latest[1]
                if not waiting or (made > got and time.monotonic() - made_at < PACED_RESEND_S):
                    time.sleep(PACED_POLL_S)
                    continue
            try:
                data = self.kinect.source.read_frame(self.name).data
            except Exception as e:          # the source failed: the stream goes quiet, and says why
                self.producer_error = e
                return
            self._payload_slots(data)       # packed and cut into packets here, off the bus's thread
            self.latest = (data, self.latest[1] + 1)
            made_at = time.monotonic()
            next_t = max(next_t + FRAME_PERIOD_S, time.monotonic() - FRAME_PERIOD_S)
            wait = next_t - time.monotonic()
            if wait > 0:
                time.sleep(wait)

    def _next_frame(self, wire_faults: bool = False) -> None:
        """Start the next frame period: the frame's packets laid out in :attr:`slots`, then
        empty microframes to the period's end. ``wire_faults``: packets lost on the wire and
        bad magic drawn here for the whole frame (the wall clock's bus, which sends slots a
        transfer at a time); otherwise :meth:`EmulatedKinect._packet` draws them per packet."""
        if self.kinect.clock == "wall":
            data, made = self.latest
            if data is None or (not self.kinect.repeat_frames and made == self._sent_made):
                # nothing (new) made yet: this frame period is empty
                self.slots, self.lengths, self.pos = self.slots[:0], [], 0
                self.idle = int(round(FRAME_PERIOD_S / MICROFRAME_S))
                self.kinect.clock_s += FRAME_PERIOD_S
                return
            self._sent_made = made
        else:
            data = self.kinect.source.read_frame(self.name).data
        L = self.layout
        t0 = int(round(self.kinect.clock_s * TICKS_PER_S))
        # The frame's packets go out one after another, so each one's sequence number is known
        # now: made with it here, once per frame, not per packet on the bus's thread (the
        # emulator's own cost is what the streaming checks' host shares its CPU with). A
        # sequence-jump fault changes the numbers as packets go: set then per packet.
        self._numbered = self.kinect.faults.seq_jump_after is None
        slots = self._payload_slots(data).copy()
        k = np.arange(L.packets)
        slots[:, 5] = ((self.seq if self._numbered else 0) + k) & 0xFF
        ts = t0 + _packet_ticks(L.packets)
        slots[:, 8:12] = (ts & 0xFFFFFFFF).astype("<u4").view(np.uint8).reshape(-1, 4)
        lengths = list(packet_sizes(L))
        if wire_faults:
            f, rng = self.kinect.faults, self.kinect.rng
            if f.loss_rate:
                lost = rng.random(L.packets) < f.loss_rate
                slots[lost] = 0                   # lost on the way: the slot stays empty
                lengths = [0 if g else n for g, n in zip(lost.tolist(), lengths)]
            if f.bad_magic_rate:
                bad = rng.random(L.packets) < f.bad_magic_rate
                slots[bad, :2] = np.frombuffer(b"XX", np.uint8)
        self.slots, self.lengths, self.pos = slots, lengths, 0
        if self.kinect.keep_frames:         # by the end-of-frame packet's timestamp: the frame's
            self.kinect.sent_frames.setdefault(self.name, {})[int(ts[-1]) & 0xFFFFFFFF] = data
        self.frame_index += 1
        # the rest of the frame period is empty microframes
        self.idle = max(0, int(round(FRAME_PERIOD_S / MICROFRAME_S)) - L.packets)
        self.kinect.clock_s += FRAME_PERIOD_S

    def _payload_slots(self, data: np.ndarray) -> np.ndarray:
        """A frame's packets with everything but their sequence numbers and timestamps: the
        frame packed into its wire format and cut into payloads, with magic, flags and sizes.
        The last few are kept (a source that plays a short cycle of frames, as the wall-clock
        emulator's does, is packed once per frame)."""
        from hardware.packing import pack_10bit, pack_11bit
        hit = self._payload_cache.get(id(data))
        if hit is not None and hit[0] is data:
            return hit[1]
        L = self.layout
        packed = np.frombuffer(pack_11bit(data) if self.name == "depth" else pack_10bit(data) if self.name == "ir"
                               else np.ascontiguousarray(data, dtype=np.uint8).tobytes(), np.uint8)
        slots = np.zeros((L.packets, ISO_SLOT_BYTES), np.uint8)
        full = (L.packets - 1) * L.payload_bytes
        slots[:-1, HEADER_BYTES:HEADER_BYTES + L.payload_bytes] = packed[:full].reshape(L.packets - 1, L.payload_bytes)
        slots[-1, HEADER_BYTES:HEADER_BYTES + L.last_payload_bytes] = packed[full:]
        slots[:, :8] = header_template(L)
        if len(self._payload_cache) >= 8:
            self._payload_cache.pop(next(iter(self._payload_cache)))
        self._payload_cache[id(data)] = (data, slots)
        return slots

    def next_slot(self) -> bytes | None:
        """The packet of the next microframe (with its sequence number), or None (empty)."""
        if self.pos >= len(self.lengths):
            if self.idle > 0:
                self.idle -= 1
                return None
            self._next_frame()
            if not self.lengths:
                self.idle -= 1
                return None
        row = self.slots[self.pos]
        if not self._numbered:
            row[5] = self.seq & 0xFF
        pkt = row[:self.lengths[self.pos]].tobytes()
        self.pos += 1
        self.seq += 1
        self.sent += 1
        return pkt

    def send(self, n: int, x: "_EmuTransfer | None") -> tuple[int, int]:
        """The wall clock's bus: up to ``n`` microframes of this stream into the transfer ``x``
        (None: none queued, what is sent is lost), in whole-array steps, stopping at the end of
        ``x``, of the frame or of the empty microframes after it.

        Returns
        -------
        (int, int)
            Microframes used, and packets sent that found no transfer.
        """
        room = n if x is None else min(n, x.packets - x.pos)
        if self.pos >= len(self.lengths) and self.idle <= 0:
            self._next_frame(wire_faults=True)
        if self.pos >= len(self.lengths):           # the empty microframes after the frame
            m = min(room, self.idle)
            self.idle -= m
            return m, 0
        i, m = self.pos, min(room, len(self.lengths) - self.pos)
        lengths = self.lengths[i:i + m]
        lost = 0
        if x is None:
            lost = m - lengths.count(0)
        else:
            # one copy of whole slots, through memoryviews: holding the GIL (a numpy copy
            # this size lets go of it, and getting it back costs the host's threads)
            memoryview(x.buffer)[x.pos * ISO_SLOT_BYTES:(x.pos + m) * ISO_SLOT_BYTES] = \
                memoryview(self.slots.reshape(-1))[i * ISO_SLOT_BYTES:(i + m) * ISO_SLOT_BYTES]
            x.lengths[x.pos:x.pos + m] = lengths
        self.pos += m
        self.seq += m
        self.sent += m
        self.kinect.packets_sent += m
        return m, lost


_ZEROS = {}


def _zeros(n: int) -> bytes:
    """``n`` zero bytes, made once per size."""
    z = _ZEROS.get(n)
    if z is None:
        z = _ZEROS[n] = bytes(n)
    return z


@functools.lru_cache(maxsize=None)
def _packet_ticks(packets: int) -> np.ndarray:
    """Each packet's timestamp after its frame's first, in device ticks (one per microframe;
    read-only, made once per packet count)."""
    t = np.array([int(k * MICROFRAME_S * TICKS_PER_S) for k in range(packets)], np.int64)
    t.flags.writeable = False
    return t


class _EmuTransfer:
    """One isochronous transfer queued on an emulated endpoint: ``packets`` slots of 1920 bytes,
    filled a microframe each; ``on_done(self)`` when full (or cancelled, or the device gone)."""

    __slots__ = ("packets", "buffer", "lengths", "pos", "status", "on_done", "owner", "done_at")

    def __init__(self, packets: int, on_done, owner=None):
        self.packets = packets
        self.buffer = bytearray(packets * ISO_SLOT_BYTES)
        self.lengths = [0] * packets
        self.pos = 0
        self.status = "queued"
        self.on_done = on_done
        self.owner = owner
        self.done_at = 0.0

    def reset(self) -> None:
        """Empty the transfer's buffer and packet lengths and queue it again."""
        self.buffer[:] = _zeros(len(self.buffer))          # a memcpy, holding the GIL
        self.lengths = [0] * self.packets
        self.pos = 0
        self.status = "queued"


class EmulatedKinect:
    """The device side of one Kinect 1414: camera and motor state, streams, faults.

    Parameters
    ----------
    source : hardware.device.Device
        Where the frames come from (opened here; started and stopped as the host starts and
        stops the camera's streams; its accelerometer, tilt and LED serve the motor device).
    serial : str, optional
        The camera's serial string (default: the source's).
    depth_parameters : DepthParameters, optional
        What the firmware reports (default: those that reproduce the source's depth model,
        where the source has a ``kinect`` attribute; else the typical 1414's).
    faults : Faults, optional
    bus, hub_port : int
        Where it is on USB.
    reply_polls : int
        Empty replies before a command's reply is ready (the host polls, as libfreenect does).
    realtime : bool
        Pace iso reads to the bus's 8 000 microframes per second (else as fast as read).
    keep_frames : bool
        Keep every frame streamed (``sent_frames[stream][timestamp]``, the timestamp of its
        end-of-frame packet, which the host's frame carries): what a test compares with.
    clock : ``"demand"`` or ``"wall"``
        ``demand``: the next packet is made when the host reads (bit-exact unit tests; nothing
        is ever lost between reads). ``wall``: a bus thread sends a microframe every 125 µs
        whether or not the host has a transfer queued; a packet that finds none is lost and
        counted (``lost_no_transfer``), as on a real bus.
        On the wall clock a :class:`hardware.sim_device.SimulatedDevice` source is set to render
        each frame when read (its ``frames_ahead`` 0: the real-time threads need the cores).
    host_latency_s, host_jitter_s : float
        Wall clock only: how late (mean, and uniform ± jitter) a completed transfer reaches the
        host's completion callback, as an interrupt and libusb's event handling would deliver it.
    repeat_frames : bool
        Wall clock only. True (default): each frame period sends the newest frame read from the
        source, the same one again while the next is not ready — a steady 30 frames a second
        (the streaming tests). False: each frame read is sent once, and frame periods with
        nothing new are empty — a source that renders (≈ 0.3 s a frame) then delivers only
        frames made after its stream started and after whatever changed before, as a real
        Kinect's do (the simulated rig's captures on the wall clock).
    paced_by : callable (stream) → (bool, int), optional
        Wall clock only: read a frame from the source only while the host waits for one and has
        received every frame read before (``KinectUSB.host_demand``; one is read again after
        ``PACED_RESEND_S`` if the last never arrived whole). A renderer then renders each frame
        the host reads, no more — the frames the simulated devices give on demand, in the same
        order, while the bus keeps time (what ``kinectnet capture --simulate --usb`` runs). None:
        read the source continuously (at most at the frame rate).
    model : ``"1414"``, ``"1473"`` or ``"K4W"``
        Which Kinect, and so which USB devices it presents (see the module's docstring).
    audio : bool
        Present the audio device (045E:02AD; 02BE on a K4W). Without it a 1473 / K4W has only
        its all-zero camera serial.
    audio_serial : str, optional
        The audio device's serial string. Default: on a 1473 / K4W, ``serial`` (the serial the
        unit is known by); on a 1414, ``serial`` reversed (a serial of its own, so a driver
        that read it for a 1414 would be caught).
    """

    def __init__(self, source: Device, serial: str | None = None, depth_parameters: DepthParameters | None = None,
                 faults: Faults | None = None, bus: int = 1, hub_port: int = 1, reply_polls: int = 1,
                 realtime: bool = False, keep_frames: bool = False, clock: str = "demand",
                 host_latency_s: float = 0.0, host_jitter_s: float = 0.0, repeat_frames: bool = True,
                 paced_by=None, model: str = "1414", audio: bool = True, audio_serial: str | None = None):
        if model not in MODELS:
            raise ArgumentError(f"emulated Kinect: model must be one of {MODELS}, found {model!r}")
        self.source = source
        self.repeat_frames = bool(repeat_frames)
        self.paced_by = paced_by
        self.keep_frames = keep_frames
        self.sent_frames: dict[str, dict] = {}      # keep_frames: stream → {timestamp: frame array}
        self.serial = serial or source.serial
        self.model = model
        self.audio = bool(audio)
        if audio_serial is None:
            audio_serial = self.serial if model != "1414" else (self.serial[::-1] if self.serial[::-1] != self.serial
                                                                 else self.serial + "A")
        self.audio_serial = audio_serial
        # the camera's interface 0 alternate setting: 0 after SET_CONFIGURATION, as on any USB device
        self.altsetting = 0
        if depth_parameters is None:
            k = getattr(source, "kinect", None)
            if k is not None:
                depth_parameters = DepthParameters.from_depth_model(
                    k.depth.focal_px, k.depth.baseline_m, k.depth.doff,
                    float(np.linalg.norm(np.asarray(k.T_ir_rgb)[:3, 3])))
            else:
                depth_parameters = DepthParameters.from_depth_model(580.0, 0.075, 1090.0)
        self.depth_parameters = depth_parameters
        self.faults = faults or Faults()
        self.rng = np.random.default_rng(self.faults.seed)
        self.bus, self.hub_port = bus, hub_port
        self.reply_polls = reply_polls
        self.realtime = realtime
        self.registers: dict[int, int] = {}
        self.reply: bytes | None = None
        self.polls_left = 0
        self.streams: dict[int, _Stream | None] = {EP_DEPTH: None, EP_VIDEO: None}
        self.clock_s = 0.0
        self.packets_sent = 0
        self.unplugged = False
        self.commands: list[tuple[int, bytes]] = []     # what the host sent: (opcode, payload)
        self.tilt_deg = 0.0
        self.led = "green"
        self.lock = threading.RLock()
        self._t_read = None
        if clock not in ("demand", "wall"):
            raise ArgumentError(f"emulated Kinect: clock must be 'demand' or 'wall', found {clock!r}")
        self.clock = clock
        if clock == "wall" and getattr(source, "frames_ahead", 0):
            # A simulated source renders each frame when this device's producer reads it: on the
            # wall clock the bus, the packing and the host's driver run in real time beside the
            # renders, and frames rendered ahead took their cores (a depth + colour stream on 2
            # cores: 13.5–13.8 / 26–27 frames/s rendered on reading, 12.1–13.9 / 19–20 ahead).
            source.frames_ahead = 0
        self.host_latency_s, self.host_jitter_s = float(host_latency_s), float(host_jitter_s)
        self.queued: dict[int, deque] = {EP_DEPTH: deque(), EP_VIDEO: deque()}
        # transfers the host submitted since the bus's last batch: appended without the device's
        # lock (a deque's append is atomic), so a host's resubmission never waits for the bus
        self.submitted: dict[int, deque] = {EP_DEPTH: deque(), EP_VIDEO: deque()}
        self._bus_running = False
        self.lost_no_transfer: dict[int, int] = {EP_DEPTH: 0, EP_VIDEO: 0}   # packets with no transfer queued
        self._bus: threading.Thread | None = None
        self._bus_stop = threading.Event()

    # -- camera: control -------------------------------------------------------------------------
    def _check_plugged(self) -> None:
        if self.unplugged:
            raise _usb_error(errno.ENODEV, "No such device (it may have been disconnected)")

    def check_iso_endpoint(self, ep: int) -> None:
        """Refuse a transfer on an iso endpoint that the current alternate setting does not
        have: a Kinect for Windows' camera has them only in setting 1. On Linux the kernel
        rejects the URB (ENOENT: no such endpoint in the current setting), which libusb reports
        as LIBUSB_ERROR_IO; PyUSB raises that as USBError errno EIO."""
        if self.model == "K4W" and self.altsetting != K4W_ALT_SETTING:
            raise usb.core.USBError(
                f"Input/output error (emulated Kinect for Windows {self.serial}: endpoint 0x{ep:02x} is not in "
                f"its camera's interface 0 alternate setting {self.altsetting}; its isochronous endpoints are in "
                f"alternate setting {K4W_ALT_SETTING}, which the host must select after claiming the interface)",
                error_code=LIBUSB_ERROR_IO, errno=errno.EIO)

    def camera_control(self, bm: int, req: int, value: int, index: int, data) -> bytes | int:
        """A control transfer to the camera device, as the real one answers it: a command (bm 0x40) queued, its reply
        (bm 0xC0) read; a malformed command stalls the pipe (EPIPE).
        """
        with self.lock:
            self._check_plugged()
            if bm == 0x40 and req == 0:           # a command
                try:
                    hdr, payload = decode_command(bytes(data))
                except ProtocolError as e:        # a real device stalls the control pipe
                    raise _usb_error(errno.EPIPE, f"Pipe error (camera: malformed command: {e})") from e
                self.commands.append((hdr.cmd, payload))
                self.reply = encode_reply(hdr.cmd, hdr.tag, self._answer(hdr.cmd, payload))
                self.polls_left = self.reply_polls
                return len(data)
            if bm == 0xC0 and req == 0:           # the host polls for the reply
                if self.reply is None or self.polls_left > 0:
                    self.polls_left -= 1
                    return b""
                r, self.reply = self.reply, None
                return r
            raise _usb_error(errno.EPIPE, f"Pipe error (camera: unexpected control request {bm:#04x} {req:#04x})")

    def _answer(self, cmd: int, payload: bytes) -> bytes:
        words = struct.unpack(f"<{len(payload) // 2}H", payload)
        ack = struct.pack("<H", 0)
        if cmd == Opcode.READ_REGISTER:
            return ack + struct.pack("<H", self.registers.get(words[0], 0))
        if cmd == Opcode.WRITE_REGISTER:
            reg, value = words[0], words[1]
            self.registers[reg] = value
            self._register_written(reg, value)
            w = self.faults.write_status_reply
            return ack if w is None else struct.pack(f"<{len(w)}H", *w)
        if cmd == Opcode.FIXED_PARAMS:
            return self.depth_parameters.fixed_params_payload(
                FIXED_PARAMS_BYTES_1414 if self.model == "1414" else FIXED_PARAMS_BYTES_NEWER)
        if cmd == Opcode.ALGORITHM_PARAMS and words[0] == 0x00:
            return ack + struct.pack("<H", self.depth_parameters.const_shift)
        return struct.pack("<H", 1)               # NAK: not a command this emulator knows

    def _register_written(self, reg: int, value: int) -> None:
        if reg == Reg.DEPTH_STREAM:
            self._set_stream(EP_DEPTH, "depth" if value == 2 else None)
        elif reg == Reg.VIDEO_STREAM:
            self._set_stream(EP_VIDEO, {1: "rgb_bayer", 3: "ir"}.get(value))

    def _src(self) -> Device:
        if not self.source.is_open:
            self.source.open()
        return self.source

    def _set_stream(self, ep: int, name: str | None) -> None:
        self._src()
        old = self.streams[ep]
        if old is not None and (name is None or old.name != name):
            old.stop_producer()
            self.source.stop(old.name)
            self.streams[ep] = None
        if name is not None and self.streams[ep] is None:
            self.source.start(name)
            self.streams[ep] = _Stream(name, self)
            if self.clock == "wall":
                self.streams[ep].start_producer()
                self._start_bus()

    # -- camera: isochronous reads -----------------------------------------------------------------
    def _packet(self, stream: "_Stream | None") -> tuple[bytes | None, bool]:
        """The next microframe's packet on a stream, with the faults applied: (packet or None,
        stalled). Raises ENODEV once unplugged."""
        if stream is None:
            return None, False
        f = self.faults
        if f.stall_after is not None and stream.sent >= f.stall_after:
            return None, True                     # a stalled device: empty microframes
        if f.unplug_after is not None and self.packets_sent >= f.unplug_after:
            self.unplugged = True
            raise _usb_error(errno.ENODEV, "No such device (it may have been disconnected)")
        if f.seq_jump_after is not None and stream.sent == f.seq_jump_after:
            stream.seq += f.seq_jump
        pkt = stream.next_slot()
        if pkt is None:
            return None, False
        self.packets_sent += 1
        if f.loss_rate and self.rng.random() < f.loss_rate:
            return None, False                    # lost on the way: the slot stays empty
        if f.bad_magic_rate and self.rng.random() < f.bad_magic_rate:
            pkt = b"XX" + pkt[2:]
        return pkt, False

    def iso_read(self, ep: int, buff, timeout_ms: int, stop_at_eof: bool = False) -> int:
        """Fill ``buff`` (an array('B')) with packets at the 1920-byte stride; return the sum of
        the packets' lengths, as PyUSB's libusb1 backend does. On the wall clock: one transfer
        queued until its microframes have passed (the packets sent before it was queued, and
        after it completed, are lost). ``stop_at_eof`` (on demand): the rest of the transfer
        stays empty after a frame's last packet, so no later frame is read from the source
        before the host asks for more."""
        if self.clock == "wall":
            return self._iso_read_wall(ep, buff, timeout_ms)
        with self.lock:
            self._check_plugged()
            n = len(buff) // ISO_SLOT_BYTES
            stream = self.streams.get(ep)
            total = 0
            view = memoryview(buff).cast("B")
            stalled = False
            for i in range(n):
                if stream is None:
                    break
                pkt, stalled = self._packet(stream)
                if stalled:
                    break
                if pkt is None:
                    continue
                view[i * ISO_SLOT_BYTES:i * ISO_SLOT_BYTES + len(pkt)] = pkt
                total += len(pkt)
                if stop_at_eof and pkt[3] == stream.layout.eof:
                    break
            if stalled and total == 0:
                time.sleep(n * MICROFRAME_S)          # the transfer lasts its microframes, and is empty
            if self.realtime:
                now = time.monotonic()
                due = (self._t_read or now) + n * MICROFRAME_S
                if due > now:
                    time.sleep(due - now)
                self._t_read = max(due, now)
            return total

    # -- the wall clock: the bus, and transfers queued on it ---------------------------------------------
    def queue_transfer(self, ep: int, xfer: "_EmuTransfer") -> None:
        """Queue a transfer on an endpoint (the host controller's queue); the bus fills it one
        packet a microframe and hands it back through ``xfer.on_done``."""
        self._check_plugged()
        # Not under the device's lock: the bus holds it for a batch of microframes, and a host
        # whose resubmission waited for it would lose the GIL to the bus and wait again (with
        # several devices in one process that convoy left transfers unsubmitted for 100 ms).
        self.submitted[ep].append(xfer)
        if not self._bus_running:
            with self.lock:
                self._start_bus()

    def _take_submitted(self) -> None:
        """Move the transfers submitted since the last batch to the endpoints' queues (under the
        device's lock, at the start of a batch)."""
        for ep, sub in self.submitted.items():
            while sub:
                self.queued[ep].append(sub.popleft())

    def cancel_transfer(self, ep: int, xfer: "_EmuTransfer") -> None:
        """Cancel a queued isochronous transfer on endpoint ``ep`` (its callback gets status ``cancelled``)."""
        with self.lock:
            self._take_submitted()
            if xfer in self.queued[ep]:
                self.queued[ep].remove(xfer)
                xfer.status = "cancelled"
                xfer.on_done(xfer)

    def _start_bus(self) -> None:
        if not self._bus_running:
            self._bus_running = True
            self._bus_stop.clear()
            self._bus = threading.Thread(target=self._run_bus, name=f"emulated-bus-{self.serial}", daemon=True)
            self._bus.start()

    def stop_bus(self) -> None:
        """Stop the wall clock's thread (it starts again with the next transfer)."""
        self._bus_stop.set()
        if self._bus is not None:
            self._bus.join(timeout=2.0)
        self._bus_running = False

    def _run_bus(self) -> None:
        t0 = time.monotonic()
        done = 0
        while not self._bus_stop.is_set():
            due = int((time.monotonic() - t0) / MICROFRAME_S)
            if due < done + BUS_BATCH_MICROFRAMES:
                # the microframes since the last batch are sent together (a host controller fills
                # the transfers queued meanwhile): waking every 125 µs would only take the GIL
                # from the host's threads, which a real device never does
                time.sleep((done + BUS_BATCH_MICROFRAMES - due) * MICROFRAME_S)
                continue
            with self.lock:
                # every microframe that has passed, with the transfers queued now: a host
                # controller fills them while the host's threads are busy, so the microframes
                # a late bus thread catches up on land as they would have
                self._take_submitted()
                if self._whole_array_bus():
                    for ep in (EP_DEPTH, EP_VIDEO):
                        self._send(ep, due - done)
                else:
                    for _ in range(due - done):
                        self._microframe()
                        if self.unplugged:
                            break
            done = due
            if self.unplugged:
                self._bus_running = False
                return
            if not any(self.queued.values()) and not any(self.streams.values()):
                # nothing queued, nothing streaming: the bus is idle. Said first, then the
                # submissions looked at again, under the lock a submission takes to start a
                # bus: one that came meanwhile is either seen here or sees this bus stopped
                with self.lock:
                    self._bus_running = False
                    if not any(self.submitted.values()):
                        return
                    self._bus_running = True

    def _whole_array_bus(self) -> bool:
        """Whether the bus may send a transfer's worth of slots at a time: no fault that acts on
        one particular packet (a stall, an unplug or a sequence jump after so many packets),
        so that it is the same bus as :meth:`_microframe`'s, a packet at a time, only cheaper:
        the emulator's own cost is what the streaming checks' host shares its CPU with."""
        f = self.faults
        return f.stall_after is None and f.unplug_after is None and f.seq_jump_after is None and not self.unplugged

    def _send(self, ep: int, n: int) -> None:
        """``n`` microframes on one endpoint, into the transfers queued on it (what finds none
        is lost and counted), a run of slots at a time (:meth:`_Stream.send`)."""
        stream, q = self.streams.get(ep), self.queued[ep]
        while n > 0:
            x = q[0] if q else None
            if stream is None:                     # nothing streaming: empty microframes
                if x is None:
                    return
                m, lost = min(n, x.packets - x.pos), 0
            else:
                m, lost = stream.send(n, x)
            self.lost_no_transfer[ep] += lost
            n -= m
            if x is not None:
                x.pos += m
                if x.pos == x.packets:
                    q.popleft()
                    x.status = "completed"
                    x.on_done(x)

    def _microframe(self) -> None:
        for ep in (EP_DEPTH, EP_VIDEO):
            stream = self.streams.get(ep)
            q = self.queued[ep]
            try:
                pkt, _ = self._packet(stream)
            except usb.core.USBError:
                for q2 in self.queued.values():          # unplugged: every queued transfer fails
                    while q2:
                        x = q2.popleft()
                        x.status = "no_device"
                        x.on_done(x)
                return
            if not q:
                if pkt is not None:
                    self.lost_no_transfer[ep] += 1      # sent, and nothing queued to land in
                continue
            x = q[0]
            if pkt is not None:
                off = x.pos * ISO_SLOT_BYTES
                x.buffer[off:off + len(pkt)] = pkt
                x.lengths[x.pos] = len(pkt)
            x.pos += 1
            if x.pos == x.packets:
                q.popleft()
                x.status = "completed"
                x.on_done(x)

    def _iso_read_wall(self, ep: int, buff, timeout_ms: int) -> int:
        n = len(buff) // ISO_SLOT_BYTES
        done = threading.Event()
        x = _EmuTransfer(n, on_done=lambda _x: done.set())
        self.queue_transfer(ep, x)
        if not done.wait(timeout=max(timeout_ms / 1000.0, 2 * n * MICROFRAME_S) + 1.0):
            self.cancel_transfer(ep, x)
        if x.status == "no_device":
            raise _usb_error(errno.ENODEV, "No such device (it may have been disconnected)")
        view = memoryview(buff).cast("B")
        view[:n * ISO_SLOT_BYTES] = x.buffer[:n * ISO_SLOT_BYTES]
        return sum(x.lengths)

    # -- motor -------------------------------------------------------------------------------------
    def motor_control(self, bm: int, req: int, value: int, index: int, data) -> bytes | int:
        """A control transfer to the motor device: tilt, LED and the accelerometer's state, as the real one answers
        them.
        """
        with self.lock:
            self._check_plugged()
            if bm == 0x40 and req == MotorRequest.SET_TILT:
                deg = struct.unpack("<h", struct.pack("<H", value & 0xFFFF))[0] / 2.0
                self._src().set_tilt(deg)
                self.tilt_deg = deg
                return 0
            if bm == 0x40 and req == MotorRequest.SET_LED:
                names = {v: k for k, v in LED_CODES.items()}
                if value not in names:
                    raise _usb_error(errno.EPIPE, f"Pipe error (LED code {value})")
                self._src().set_led(names[value])
                self.led = names[value]
                return 0
            if bm == 0xC0 and req == MotorRequest.GET_STATE:
                a = self._src().accelerometer()
                x, y, z = (int(np.clip(round(c), -32768, 32767)) for c in a.counts)
                tilt = int(np.clip(round(2 * self.tilt_deg), -128, 127))
                return struct.pack(">xxhhhbB", x, y, z, tilt, 0)
            raise _usb_error(errno.EPIPE, f"Pipe error (motor: unexpected control request {bm:#04x} {req:#04x})")


# --- descriptors -------------------------------------------------------------------------------------
def _device_descriptor(pid: int, bcd: int, iserial: int, bus: int, address: int, ports: tuple) -> SimpleNamespace:
    return SimpleNamespace(bLength=18, bDescriptorType=1, bcdUSB=0x0200, bDeviceClass=0, bDeviceSubClass=0,
                           bDeviceProtocol=0, bMaxPacketSize0=64, idVendor=VID_MICROSOFT, idProduct=pid,
                           bcdDevice=bcd, iManufacturer=1, iProduct=2, iSerialNumber=iserial,
                           bNumConfigurations=1, address=address, bus=bus, port_number=ports[-1],
                           port_numbers=ports, speed=3)


_HUB_PORT = {"motor": 1, "audio": 2, "camera": 3}   # behind the Kinect's own hub (this emulator's choice)


@dataclass(eq=False)
class _USBDevice:
    kinect: EmulatedKinect
    role: str                 # "camera", "motor" or "audio"
    address: int

    @property
    def ports(self) -> tuple:
        """The device's port path: (the Kinect's hub port, the role's port on the Kinect's hub)."""
        return (self.kinect.hub_port, _HUB_PORT[self.role])

    @property
    def k4w_camera(self) -> bool:
        """A Kinect for Windows' camera: interface 0 has alternate settings 0 and 1."""
        return self.role == "camera" and self.kinect.model == "K4W"

    def descriptor(self) -> SimpleNamespace:
        """The role's USB device descriptor (VID:PID, bcdDevice, bus, address, ports) as PyUSB's backend gives it."""
        k = self.kinect
        if self.role == "camera":
            pid = PID_CAMERA_K4W if k.model == "K4W" else PID_CAMERA
            return _device_descriptor(pid, BCD_1414 if k.model == "1414" else BCD_NEWER, 3, k.bus, self.address,
                                      self.ports)
        if self.role == "audio":
            return _device_descriptor(PID_AUDIO_K4W if k.model == "K4W" else PID_AUDIO, 0x010B, 3, k.bus,
                                      self.address, self.ports)
        return _device_descriptor(PID_MOTOR, 0x010B, 0, k.bus, self.address, self.ports)

    def strings(self) -> dict:
        """The role's string descriptors by index: 1 maker, 2 product, 3 serial (camera and audio)."""
        k4w = self.kinect.model == "K4W"
        product = {"camera": "Kinect for Windows NUI Camera" if k4w else "Xbox NUI Camera",
                   "audio": "Kinect for Windows NUI Audio" if k4w else "Xbox NUI Audio",
                   "motor": "Xbox NUI Motor"}[self.role]
        s = {1: "Microsoft", 2: product}
        if self.role == "camera":
            s[3] = self.kinect.serial if self.kinect.model == "1414" else ZERO_SERIAL
        elif self.role == "audio":
            s[3] = self.kinect.audio_serial
        return s


@dataclass(eq=False)
class _Handle:
    device: _USBDevice
    claimed: set = field(default_factory=set)
    configuration: int = 1


class EmulatorBackend(usb.backend.IBackend):
    """A PyUSB backend whose devices are :class:`EmulatedKinect` s.

    Parameters
    ----------
    kinects : sequence of EmulatedKinect
        Each appears as the devices of its model (camera, and motor and audio device where it
        has them) at its bus position: addresses 10 (motor), 11 (camera), 12 (audio) for the
        first, 13, 14, 15 for the next, …
    """

    def __init__(self, kinects=()):
        super().__init__()
        self.devices: list[_USBDevice] = []
        self._plugged = 0
        for k in kinects:
            self.add(k)

    def add(self, kinect: EmulatedKinect, address: int | None = None) -> None:
        """Plug in another emulated Kinect (its motor at ``address``, its camera and audio device after)."""
        a = address if address is not None else 10 + 3 * self._plugged
        self._plugged += 1
        if kinect.model == "1414":
            self.devices.append(_USBDevice(kinect, "motor", a))
        self.devices.append(_USBDevice(kinect, "camera", a + 1))
        if kinect.audio:
            self.devices.append(_USBDevice(kinect, "audio", a + 2))

    # enumeration and descriptors
    def enumerate_devices(self):
        """PyUSB backend interface: the emulated devices still plugged in."""
        return iter([d for d in self.devices if not d.kinect.unplugged])

    def get_device_descriptor(self, dev):
        """PyUSB backend interface: the device descriptor."""
        return dev.descriptor()

    @staticmethod
    def _alt_endpoints(dev, alt: int) -> int:
        """Endpoints of interface 0 in alternate setting ``alt`` (IndexError: no such setting).
        A K4W camera's setting 0 has none: its iso endpoints are in setting 1."""
        if alt not in ((0, K4W_ALT_SETTING) if dev.k4w_camera else (0,)):
            raise IndexError(f"alternate setting {alt}")  # builtin: PyUSB's backend contract (core.py catches it)
        if dev.role != "camera" or (dev.k4w_camera and alt != K4W_ALT_SETTING):
            return 0
        return 2

    def get_configuration_descriptor(self, dev, config):
        """PyUSB backend interface: configuration 0's descriptor (IndexError for another)."""
        if config != 0:
            raise IndexError(f"configuration {config}")  # builtin: PyUSB's backend contract, as libusb1.py
        # every interface descriptor (9 bytes) and endpoint descriptor (7) of every setting
        alts = (0, K4W_ALT_SETTING) if dev.k4w_camera else (0,)
        total = 9 + sum(9 + 7 * self._alt_endpoints(dev, a) for a in alts)
        return SimpleNamespace(bLength=9, bDescriptorType=2, wTotalLength=total,
                               bNumInterfaces=1, bConfigurationValue=1, iConfiguration=0, bmAttributes=0x80,
                               bMaxPower=250, extra_descriptors=[])

    def get_interface_descriptor(self, dev, intf, alt, config):
        """PyUSB backend interface: interface 0's descriptor in alternate setting ``alt``."""
        if intf != 0 or config != 0:
            raise IndexError(f"interface {intf} alternate setting {alt}")  # builtin: PyUSB's backend contract
        n = self._alt_endpoints(dev, alt)
        return SimpleNamespace(bLength=9, bDescriptorType=4, bInterfaceNumber=0, bAlternateSetting=alt,
                               bNumEndpoints=n, bInterfaceClass=0xFF, bInterfaceSubClass=0xFF,
                               bInterfaceProtocol=0xFF, iInterface=0, extra_descriptors=[])

    def get_endpoint_descriptor(self, dev, ep, intf, alt, config):
        """PyUSB backend interface: endpoint ``ep``'s descriptor (isochronous, the real wMaxPacketSize)."""
        if ep not in range(self._alt_endpoints(dev, alt)):
            raise IndexError(f"endpoint {ep}")  # builtin: PyUSB's backend contract, as libusb1.py
        return SimpleNamespace(bLength=7, bDescriptorType=5, bEndpointAddress=(EP_VIDEO, EP_DEPTH)[ep],
                               bmAttributes=0x01, wMaxPacketSize=WMAXPACKETSIZE, bInterval=1, bRefresh=0,
                               bSynchAddress=0, extra_descriptors=[])

    # opening
    def open_device(self, dev):
        """PyUSB backend interface: a handle; the emulated permission fault raises EACCES."""
        dev.kinect._check_plugged()
        if dev.kinect.faults.open_error == "permission":
            raise _usb_error(errno.EACCES, "Access denied (insufficient permissions)")
        return _Handle(dev)

    def close_device(self, dev_handle):
        """PyUSB backend interface: nothing to release."""
        pass

    def set_configuration(self, dev_handle, config_value):
        """PyUSB backend interface: select a configuration (the camera's interfaces back to setting 0)."""
        dev_handle.device.kinect._check_plugged()
        dev_handle.configuration = config_value
        if dev_handle.device.role == "camera":
            dev_handle.device.kinect.altsetting = 0      # SET_CONFIGURATION puts every interface in setting 0

    def get_configuration(self, dev_handle):
        """PyUSB backend interface: the configuration selected."""
        return dev_handle.configuration

    def set_interface_altsetting(self, dev_handle, intf, altsetting):
        """SET_INTERFACE, as libusb answers it: the interface must be claimed and the setting
        must exist (LIBUSB_ERROR_NOT_FOUND otherwise)."""
        dev = dev_handle.device
        dev.kinect._check_plugged()
        try:
            if intf not in dev_handle.claimed:
                raise IndexError(f"interface {intf} not claimed")  # builtin: caught below, as _alt_endpoints' is
            self._alt_endpoints(dev, altsetting)
        except IndexError:
            raise usb.core.USBError("Entity not found", error_code=-5, errno=errno.ENOENT) from None
        if dev.role == "camera":
            dev.kinect.altsetting = altsetting

    def claim_interface(self, dev_handle, intf):
        """PyUSB backend interface: claim ``intf``; the emulated busy fault raises EBUSY."""
        dev_handle.device.kinect._check_plugged()
        if dev_handle.device.kinect.faults.open_error == "busy":
            raise _usb_error(errno.EBUSY, "Resource busy")
        dev_handle.claimed.add(intf)

    def release_interface(self, dev_handle, intf):
        """PyUSB backend interface: release ``intf``."""
        dev_handle.claimed.discard(intf)

    def is_kernel_driver_active(self, dev_handle, intf):
        """PyUSB backend interface: no kernel driver holds an emulated device."""
        return False

    def detach_kernel_driver(self, dev_handle, intf):
        """PyUSB backend interface: nothing to detach."""
        pass

    def attach_kernel_driver(self, dev_handle, intf):
        """PyUSB backend interface: nothing to attach."""
        pass

    def clear_halt(self, dev_handle, ep):
        """PyUSB backend interface: nothing halts."""
        pass

    # transfers
    def ctrl_transfer(self, dev_handle, bmRequestType, bRequest, wValue, wIndex, data, timeout):
        """PyUSB backend interface: a control transfer — string descriptors here, the rest to the camera or motor
        device.
        """
        dev = dev_handle.device
        if bmRequestType == 0x80 and bRequest == 6 and (wValue >> 8) == 3:     # GET_DESCRIPTOR string
            dev.kinect._check_plugged()
            idx = wValue & 0xFF
            if idx == 0:
                body = struct.pack("<H", LANGID_EN_US)
            else:
                text = dev.strings().get(idx)
                if text is None:
                    raise _usb_error(errno.EPIPE, "Pipe error")
                body = text.encode("utf-16-le")
            desc = bytes([2 + len(body), 3]) + body
            n = min(len(desc), len(data))
            data[:n] = array.array("B", desc[:n])
            return n
        if dev.role == "audio":       # nothing but its descriptors and strings are played
            dev.kinect._check_plugged()
            raise _usb_error(errno.EPIPE, f"Pipe error (audio device: control request {bmRequestType:#04x} "
                                          f"{bRequest:#04x} is not emulated)")
        handler = dev.kinect.camera_control if dev.role == "camera" else dev.kinect.motor_control
        r = handler(bmRequestType, bRequest, wValue, wIndex, data)
        if isinstance(r, int):
            return r
        n = min(len(r), len(data))
        if n:
            data[:n] = array.array("B", r[:n])
        return n

    def async_iso(self, dev_handle, ep: int, transfers: int, packets: int) -> "EmulatedIsoTransport":
        """The asynchronous isochronous transport the driver uses (:func:`hardware.iso_transport.async_transport`)."""
        if dev_handle.device.role != "camera":
            raise _usb_error(errno.EINVAL, "Invalid parameter")
        if 0 not in dev_handle.claimed:
            raise _usb_error(errno.EBUSY, "Resource busy (interface not claimed)")
        # checked here, where the host first reaches the endpoint: a submission refused inside
        # the transport would only be counted, and the host would see a silent stream
        dev_handle.device.kinect.check_iso_endpoint(ep)
        return EmulatedIsoTransport(dev_handle.device.kinect, ep, transfers, packets)

    def iso_read(self, dev_handle, ep, intf, buff, timeout):
        """PyUSB backend interface: a synchronous isochronous read on the camera (its interface claimed)."""
        if dev_handle.device.role != "camera":
            raise _usb_error(errno.EINVAL, "Invalid parameter")
        if intf not in dev_handle.claimed:
            raise _usb_error(errno.EBUSY, "Resource busy (interface not claimed)")
        dev_handle.device.kinect.check_iso_endpoint(ep)
        return dev_handle.device.kinect.iso_read(ep, buff, timeout)


# --- the host's side of the wall clock: asynchronous transfers -----------------------------------------
from hardware.iso_transport import IsoTransport  # noqa: E402  (the driver's transport interface)


class EmulatedIsoTransport(IsoTransport):
    """:class:`hardware.iso_transport.IsoTransport` on an emulated Kinect running on the wall
    clock: transfers are queued on the device's endpoint, filled by its bus thread, and handed
    back on this transport's event thread (after the device's ``host_latency_s`` ± ``host_jitter_s``),
    where the base class resubmits them — as libusb's event thread does for a real device."""

    def __init__(self, kinect: EmulatedKinect, endpoint: int, transfers: int, packets: int):
        super().__init__(endpoint, transfers, packets)
        self.kinect = kinect
        # on demand, a transfer is filled when the host's event thread takes it, and the host
        # may make that thread wait (it paces the device): nothing is lost, bit-exact tests
        self.paced_by_host = kinect.clock == "demand"
        self._done: deque = deque()
        self._ready = threading.Condition()
        self._rng = np.random.default_rng(kinect.faults.seed + endpoint)

    def _make(self, index: int):
        from hardware.iso_transport import _Transfer
        t = _Transfer(index)
        t.handle = _EmuTransfer(self.packets, self._on_done, owner=t)
        return t

    def _on_done(self, x: _EmuTransfer) -> None:       # on the bus thread: hand it to the host
        k = self.kinect
        x.done_at = time.monotonic() + k.host_latency_s + (
            k.host_jitter_s * (2 * self._rng.random() - 1) if k.host_jitter_s else 0.0)
        with self._ready:
            self._done.append(x)
            self._ready.notify()

    def _submit(self, t) -> None:
        t.handle.reset()
        if self.paced_by_host:
            self.kinect._check_plugged()
            with self._ready:
                self._done.append(t.handle)        # filled when the event thread takes it
                self._ready.notify()
            return
        self.kinect.queue_transfer(self.endpoint, t.handle)

    def _cancel(self, t) -> None:
        if self.paced_by_host:
            with self._ready:
                if t.handle in self._done:
                    self._done.remove(t.handle)
                else:
                    return
            t.handle.status = "cancelled"
            self._completed(t, b"", (), "cancelled")
            return
        self.kinect.cancel_transfer(self.endpoint, t.handle)

    def _fill_on_demand(self, x: _EmuTransfer) -> None:
        try:
            self.kinect.iso_read(self.endpoint, x.buffer, 100, stop_at_eof=True)   # into the zeroed buffer itself
            x.status = "completed"
        except usb.core.USBError:
            x.status = "no_device"

    def _run_events(self) -> None:
        while not (self._stopping.is_set() and self.counters.in_flight <= 0):
            with self._ready:
                if not self._done:
                    self._ready.wait(timeout=0.05)
                    continue
                x = self._done.popleft()
            if self.paced_by_host:
                self._fill_on_demand(x)
            else:
                wait = x.done_at - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
            data = bytes(x.buffer)                  # the copy; the buffer is reset on resubmission
            self._completed(x.owner, data, tuple(x.lengths), x.status)
