"""A PyUSB driver for the Kinect for Xbox 360 (camera 045E:02AE, motor 045E:02B0; model 1414).

Written from the protocol's facts (``shared/notes/kinect-v1-usb.md``, :mod:`hardware.protocol`);
the same code runs a real Kinect (PyUSB's libusb1 backend, the ``libusb-package`` wheel's
libusb) and, in the tests, the emulated one (:class:`hardware.usb_emulator.EmulatorBackend`).

- :func:`list_kinects`: the attached cameras, by serial, with their model and bus position.
- :class:`KinectUSB`: one Kinect as a :class:`hardware.device.Device`. Opening claims the
  camera's interface 0 (detaching a kernel driver first), reads the firmware's depth parameters
  (fixed parameters and const shift: :attr:`KinectUSB.depth_parameters`, used for raw → mm by
  :meth:`KinectUSB.depth_mm`), and finds its motor (the motor device behind the same hub).
  Each started stream keeps 32 isochronous transfers × 32 packets queued, resubmitted from their
  completion callbacks (:mod:`hardware.iso_transport`: a host controller moves iso data only
  while a transfer is queued), and has a reader thread that parses the completed copies, each
  1920-byte slot by its own header (:class:`hardware.reassembly.FrameAssembler`), and unpacks
  whole frames (:mod:`hardware.packing`) into a queue (one frame deep by default: the freshest,
  a newer frame taking the place of one nobody read). A frame with a lost or bad packet is
  counted (``counters[stream].frames_incomplete``) and never delivered.

Errors say what to do: no Kinect (cable, power adapter, ``lsusb``), permission denied (udev
rule), busy (another program has it), unplugged mid-stream (frames delivered before are kept by
whoever took them: :mod:`hardware.rig_capture` writes each frame as it arrives).
"""
from __future__ import annotations

import array
import errno
import queue
import struct
import threading
import time

import numpy as np
import usb.core
import usb.util

from hardware.device import AccelReading, Device, DeviceInfo, Frame, STREAMS
from hardware.errors import (DeviceBusyError, DeviceDisconnected, DeviceError, DevicePermissionError, FrameTimeout,
                             NoDeviceError, ProtocolError, StreamError)
from hardware.protocol import (ISO_SLOT_BYTES, LAYOUTS, LED_CODES, PID_CAMERA, PID_CAMERA_K4W,
                               PID_MOTOR, VID_MICROSOFT, DepthParameters, MotorRequest, Opcode, Reg, decode_reply,
                               encode_command, model_of)
from hardware.iso_transport import PACKETS, TRANSFERS, async_transport
from hardware.reassembly import FrameAssembler

__all__ = ["list_kinects", "KinectUSB", "UDEV_HINT", "default_backend"]

UDEV_HINT = ('on Linux, allow your user to use it with a udev rule, e.g. a file '
             '/etc/udev/rules.d/51-kinect.rules holding SUBSYSTEM=="usb", ATTR{idVendor}=="045e", '
             'ATTR{idProduct}=="02ae", MODE="0666" (and the same for 02b0, the motor), then unplug and '
             'replug the Kinect')
COMPLETION_BACKLOG_S = 1.0    # completed transfers the parser may fall behind by, in seconds of microframes
# Whole frames a stream keeps for read_frame. One: a capture wants the freshest frame, and a
# frame the reader holds back is one it has not yet received from the device, so what
# read_frame returns after the host changed something (started another projector) was exposed
# at most two frames earlier (this one queued, one in flight). A recorder that must not lose
# frames to a slow consumer passes a deeper queue.
QUEUE_FRAMES = 1
REPLY_POLLS = 200             # reply polls before a command is given up


def default_backend():
    """PyUSB's libusb1 backend on the libusb that the ``libusb-package`` wheel ships (a bare
    machine has none of its own), or PyUSB's default; None where there is no libusb at all."""
    try:
        import libusb_package
        import usb.backend.libusb1 as libusb1
        be = libusb1.get_backend(find_library=libusb_package.find_library)
        if be is not None:
            return be
    except ImportError:
        pass
    import usb.backend.libusb1 as libusb1
    return libusb1.get_backend()


def _usb_errno(e: usb.core.USBError) -> int | None:
    return getattr(e, "errno", None) or (-e.backend_error_code if getattr(e, "backend_error_code", None) else None)


def _find(backend, pid_set) -> list:
    if backend is None:
        raise NoDeviceError("no USB access: PyUSB found no libusb library (install the libusb-package wheel, "
                            "`pip install libusb-package`, or the system's libusb-1.0)")
    return list(usb.core.find(find_all=True, backend=backend,
                              custom_match=lambda d: d.idVendor == VID_MICROSOFT and d.idProduct in pid_set))


def _serial(dev) -> str:
    try:
        return usb.util.get_string(dev, dev.iSerialNumber) or ""
    except (usb.core.USBError, ValueError, NotImplementedError):
        return ""          # strings need the device opened: a permission problem shows as no serial


def _info(dev) -> DeviceInfo:
    return DeviceInfo(_serial(dev) or "?", model_of(dev.idProduct, dev.bcdDevice), dev.bus, dev.address, "pyusb")


def list_kinects(backend=None) -> list[DeviceInfo]:
    """The Kinect cameras on USB (serial, model, bus, address), in bus order.

    A serial of ``?`` means its string could not be read: usually permissions (see
    :data:`UDEV_HINT`). An empty list means none is attached.
    """
    backend = default_backend() if backend is None else backend
    if backend is None:
        return []
    return sorted((_info(d) for d in _find(backend, (PID_CAMERA, PID_CAMERA_K4W))),
                  key=lambda i: (i.bus or 0, i.address or 0))


def _hub_path(dev) -> tuple:
    ports = getattr(dev, "port_numbers", None) or ()
    return (dev.bus,) + tuple(ports[:-1])


class _Reader(threading.Thread):
    """One stream's reader: transfers kept queued (:mod:`hardware.iso_transport`), their copies
    parsed here, off the submission path → packets → whole frames → the queue."""

    def __init__(self, kinect: "KinectUSB", stream: str):
        super().__init__(name=f"kinect-{kinect.serial}-{stream}", daemon=True)
        self.kinect, self.stream = kinect, stream
        self.layout = LAYOUTS[stream]
        self.assembler = FrameAssembler(self.layout, kinect.counters[stream])
        self.frames: queue.Queue = queue.Queue(kinect.queue_frames)
        # completed transfers not parsed yet: a second of them; beyond, they are dropped and
        # counted (their packets show as lost: the frames they were in are never delivered)
        self.transport = async_transport(kinect._camera, self.layout.endpoint, kinect.iso_transfers,
                                         kinect.iso_packets)
        paced = self.transport.paced_by_host
        self.completions: queue.Queue = queue.Queue(
            2 if paced else int(COMPLETION_BACKLOG_S / (kinect.iso_packets * 125e-6)))
        self.completions_dropped = 0
        self.frames_replaced = 0          # whole frames nobody read before a newer one came
        self.stop_flag = threading.Event()
        self.error: Exception | None = None
        self.delivered = 0

    def begin(self) -> None:
        """Queue the transfers and start parsing (before the stream's registers are written)."""
        self.start()
        self.transport.start(self._enqueue)

    def end(self) -> None:
        self.stop_flag.set()            # first: nothing waits on a queue while the transfers come back
        self.transport.stop()
        self.join(timeout=2.0)

    def _enqueue(self, c) -> None:     # on the transport's event thread: quick, never blocks
        if self.transport.paced_by_host:
            # an emulator on demand: parsed here, and a full frame queue makes this thread wait,
            # which is how the host paces it (the next transfer is filled only then: the device
            # has read no frame beyond the one queued and the one waiting to be)
            if self.error is None and not self.stop_flag.is_set():
                try:
                    self._handle(c)
                except Exception as e:
                    self.error = e
            return
        try:
            self.completions.put_nowait(c)
        except queue.Full:
            self.completions_dropped += 1

    def _put(self, item) -> None:
        """The freshest frames: a full queue gives up its oldest frame for this one (on demand,
        the reader waits instead, and so does the emulated device)."""
        if self.transport.paced_by_host:
            while not self.stop_flag.is_set():
                try:
                    self.frames.put(item, timeout=0.1)
                    return
                except queue.Full:
                    continue
            return
        while True:
            try:
                self.frames.put_nowait(item)
                return
            except queue.Full:
                try:
                    self.frames.get_nowait()
                    self.frames_replaced += 1
                except queue.Empty:
                    pass

    def _handle(self, c) -> None:
        """One completed transfer: its packets into frames, whole frames unpacked and queued."""
        from hardware.packing import unpack_10bit, unpack_11bit
        if c.status == "no_device":
            raise usb.core.USBError("No such device (it may have been disconnected)",
                                    error_code=-errno.ENODEV, errno=errno.ENODEV)
        shape = STREAMS[self.stream].shape
        for f in self.assembler.feed(c.data):
            if self.stream == "depth":
                data = unpack_11bit(f.data, shape)
            elif self.stream == "ir":
                data = unpack_10bit(f.data, shape)
            else:
                data = np.frombuffer(f.data, np.uint8).reshape(shape).copy()
            self._put((data, f.timestamp, time.monotonic()))

    def run(self) -> None:
        try:
            while not (self.stop_flag.is_set() and self.completions.empty()):
                try:
                    c = self.completions.get(timeout=0.1)
                except queue.Empty:
                    continue
                self._handle(c)
        except Exception as e:           # handed to read_frame, which raises it there
            self.error = e


class KinectUSB(Device):
    """A Kinect for Xbox 360 on USB.

    Parameters
    ----------
    serial : str, optional
        Which Kinect (its camera's serial); None: the only one attached (an error if several).
    backend : PyUSB backend, optional
        Default: :func:`default_backend`. The tests pass an emulator's.
    sensor : str, optional
        The rig's name for it (frames carry it).
    transfer_timeout_ms : int
        Timeout of one iso transfer (a stall shows as :class:`FrameTimeout` after
        ``read_frame``'s own timeout).
    queue_frames : int
        Whole frames each stream holds for ``read_frame`` (:data:`QUEUE_FRAMES`); a frame that
        finds the queue full takes the place of the oldest (counted: ``frames_replaced``).
    iso_transfers, iso_packets : int
        Isochronous transfers kept queued per stream, and packets in each
        (:mod:`hardware.iso_transport`: 32 × 32; libfreenect's, in C, 16 × 16).
    """

    def __init__(self, serial: str | None = None, backend=None, sensor: str | None = None,
                 transfer_timeout_ms: int = 100, queue_frames: int = QUEUE_FRAMES, iso_transfers: int = TRANSFERS,
                 iso_packets: int = PACKETS):
        self.queue_frames = int(queue_frames)
        self.iso_transfers, self.iso_packets = int(iso_transfers), int(iso_packets)
        self._backend = default_backend() if backend is None else backend
        cams = _find(self._backend, (PID_CAMERA, PID_CAMERA_K4W))
        if not cams:
            raise NoDeviceError("no Kinect for Xbox 360 (USB 045E:02AE) is attached: check that its USB cable is "
                                "plugged in and that its own power adapter is connected (USB alone cannot power "
                                "it); `lsusb` should list 045e:02ae, 045e:02b0 and 045e:02ad")
        found = [(c, _serial(c)) for c in cams]
        if serial is None:
            if len(found) > 1:
                raise DeviceError(f"{len(found)} Kinects are attached ({', '.join(s or '?' for _, s in found)}): "
                                  f"say which one by its serial")
            cam, ser = found[0]
        else:
            match = [(c, s) for c, s in found if s == serial]
            if not match:
                raise NoDeviceError(f"no Kinect with serial {serial!r}; attached: "
                                    f"{', '.join(s or '? (serial unreadable: permissions)' for _, s in found)}")
            cam, ser = match[0]
        super().__init__(DeviceInfo(ser or "?", model_of(cam.idProduct, cam.bcdDevice), cam.bus, cam.address, "pyusb"),
                         sensor)
        self._camera = cam
        self._motor = None
        self._tag = 0
        self._readers: dict[str, _Reader] = {}
        self.transfer_timeout_ms = transfer_timeout_ms
        self.depth_parameters: DepthParameters | None = None
        self._disconnected = False

    # -- errors ------------------------------------------------------------------------------------
    def _translate(self, e: usb.core.USBError, doing: str) -> DeviceError:
        code = _usb_errno(e)
        name = self._name()
        if code in (errno.EACCES, errno.EPERM):
            return DevicePermissionError(f"{name}: permission denied while {doing} ({e}); {UDEV_HINT}")
        if code == errno.EBUSY:
            return DeviceBusyError(f"{name}: the device is busy while {doing} ({e}): another program holds it "
                                   f"(libfreenect, OpenNI, another kinectnet, or a kernel driver that could not be "
                                   f"detached); close it and try again")
        if code in (errno.ENODEV, errno.ENOENT, errno.ESHUTDOWN):
            self._disconnected = True
            return DeviceDisconnected(f"{name}: the device was disconnected while {doing} ({e}); plug it back in "
                                      f"and open it again")
        return DeviceError(f"{name}: USB error while {doing}: {e}")

    # -- opening -----------------------------------------------------------------------------------
    def _open_device(self) -> None:
        cam = self._camera
        try:
            try:
                if cam.is_kernel_driver_active(0):
                    cam.detach_kernel_driver(0)
            except (NotImplementedError, usb.core.USBError):
                pass      # not on this platform, or nothing attached
            cam.set_configuration()
            usb.util.claim_interface(cam, 0)
        except usb.core.USBError as e:
            raise self._translate(e, "opening the camera") from e
        if self.info.serial == "?":        # readable now that it is open
            self.info = DeviceInfo(_serial(cam) or "?", self.info.model, self.info.bus, self.info.address, "pyusb")
        try:
            self.depth_parameters = DepthParameters.from_replies(
                self._command(Opcode.FIXED_PARAMS, [0, 0, 0, 0, 0]),
                self._command(Opcode.ALGORITHM_PARAMS, [0x00, 0, 1, 30, 0]))
        except usb.core.USBError as e:
            raise self._translate(e, "reading its depth parameters") from e
        self._motor = self._find_motor()

    def _find_motor(self):
        motors = _find(self._backend, (PID_MOTOR,))
        path = _hub_path(self._camera)
        same = [m for m in motors if _hub_path(m) == path]
        if same:
            return same[0]
        cams = _find(self._backend, (PID_CAMERA,))
        return motors[0] if len(motors) == 1 and len(cams) == 1 else None

    def _close_device(self) -> None:
        try:
            usb.util.release_interface(self._camera, 0)
            usb.util.dispose_resources(self._camera)
            if self._motor is not None:
                usb.util.dispose_resources(self._motor)
        except usb.core.USBError:
            pass     # closing an unplugged device: nothing to release

    # -- the control protocol ------------------------------------------------------------------------
    def _command(self, cmd: int, words) -> bytes:
        """Send one 'GM' command and return its reply's payload (the tag advances after each)."""
        payload = struct.pack(f"<{len(words)}H", *words)
        self._camera.ctrl_transfer(0x40, 0, 0, 0, encode_command(cmd, self._tag, payload))
        for _ in range(REPLY_POLLS):
            r = self._camera.ctrl_transfer(0xC0, 0, 0, 0, 0x200)
            if len(r) not in (0, 0x200):
                break
            time.sleep(0.0005)
        else:
            raise ProtocolError(f"{self._name()}: no reply to command 0x{cmd:02x} after {REPLY_POLLS} polls")
        reply = decode_reply(bytes(r), cmd, self._tag)
        self._tag = (self._tag + 1) & 0xFFFF
        return reply

    def write_register(self, reg: int, value: int) -> None:
        """Write a camera register; ProtocolError on a NAK."""
        r = self._command(Opcode.WRITE_REGISTER, [reg, value])
        if len(r) < 2 or struct.unpack_from("<H", r)[0] != 0:
            raise ProtocolError(f"{self._name()}: register 0x{reg:03x} ← {value}: the device refused (reply {r.hex()})")

    def read_register(self, reg: int) -> int:
        r = self._command(Opcode.READ_REGISTER, [reg])
        if len(r) < 4 or struct.unpack_from("<H", r)[0] != 0:
            raise ProtocolError(f"{self._name()}: reading register 0x{reg:03x}: the device refused (reply {r.hex()})")
        return struct.unpack_from("<H", r, 2)[0]

    # -- streams -------------------------------------------------------------------------------------
    def _start(self, stream: str) -> None:
        reader = _Reader(self, stream)
        try:
            if stream == "depth":
                self._readers[stream] = reader
                reader.begin()                     # the transfers are queued before the stream starts
                for reg, v in ((Reg.PROJECTOR_CYCLE, 0), (Reg.DEPTH_STREAM, 0), (Reg.DEPTH_FORMAT, 3),
                               (Reg.DEPTH_RES, 1), (Reg.DEPTH_FPS, 30), (Reg.DEPTH_STREAM, 2), (Reg.DEPTH_MIRROR, 0)):
                    self.write_register(reg, v)
            else:
                self._readers[stream] = reader
                reader.begin()
                if stream == "rgb_bayer":
                    regs = ((Reg.VIDEO_FORMAT, 0), (Reg.VIDEO_RES, 1), (Reg.VIDEO_FPS, 30), (Reg.VIDEO_STREAM, 1),
                            (Reg.VIDEO_MIRROR, 0))
                else:
                    regs = ((Reg.IR_FORMAT, 0), (Reg.IR_RES, 1), (Reg.IR_FPS, 30), (Reg.PROJECTOR_CYCLE, 0),
                            (Reg.VIDEO_STREAM, 3), (Reg.IR_MIRROR, 0))
                for reg, v in regs:
                    self.write_register(reg, v)
        except usb.core.USBError as e:
            self._stop_reader(stream)
            raise self._translate(e, f"starting the {stream} stream") from e

    def _stop_reader(self, stream: str) -> None:
        r = self._readers.pop(stream, None)
        if r is not None:
            r.end()

    def _stop(self, stream: str) -> None:
        try:
            if not self._disconnected:
                self.write_register(Reg.DEPTH_STREAM if stream == "depth" else Reg.VIDEO_STREAM, 0)
        except usb.core.USBError as e:
            if _usb_errno(e) not in (errno.ENODEV, errno.ENOENT):
                raise self._translate(e, f"stopping the {stream} stream") from e
        finally:
            self._stop_reader(stream)

    def _read_frame(self, stream: str, timeout_s: float) -> Frame:
        r = self._readers[stream]
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                data, ts, host_t = r.frames.get(timeout=min(0.05, max(0.0, deadline - time.monotonic())))
                break
            except queue.Empty:
                if r.error is not None:
                    e = r.error
                    if isinstance(e, usb.core.USBError):
                        raise self._translate(e, f"reading the {stream} stream (after {r.delivered} whole "
                                                 f"frames)") from e
                    raise DeviceError(f"{self._name()}: the {stream} reader failed: {e}") from e
                if time.monotonic() >= deadline:
                    c = self.counters[stream]
                    raise FrameTimeout(f"{self._name()}: no whole {stream} frame within {timeout_s:g} s "
                                       f"({c.frames} delivered, {c.frames_incomplete} incomplete, {c.packets} "
                                       f"packets, {c.packets_lost} lost): is the device stalled?")
        seq = r.delivered
        r.delivered += 1
        return Frame(stream, data, int(ts), host_t, seq, self.serial, self.sensor,
                     projector=True if stream in ("depth", "ir") else None)

    # -- motor, LED, accelerometer ---------------------------------------------------------------------
    def _need_motor(self, what: str):
        if self._motor is None:
            raise StreamError(f"{self._name()}: no motor device (045E:02B0) found beside the camera, so no {what}; "
                              f"a model 1473 / Kinect for Windows drives it through its audio device, which "
                              f"this driver does not do")
        return self._motor

    def _accelerometer(self) -> AccelReading:
        m = self._need_motor("accelerometer")
        try:
            b = bytes(m.ctrl_transfer(0xC0, MotorRequest.GET_STATE, 0, 0, MotorRequest.STATE_BYTES))
        except usb.core.USBError as e:
            raise self._translate(e, "reading the accelerometer") from e
        if len(b) < MotorRequest.STATE_BYTES:
            raise ProtocolError(f"{self._name()}: motor state of {len(b)} bytes, expected {MotorRequest.STATE_BYTES}")
        x, y, z, tilt, status = struct.unpack_from(">hhhbB", b, 2)
        return AccelReading(np.array([x, y, z]), tilt / 2.0 if tilt != -128 else float("nan"),
                            {0: "stopped", 1: "at_limit", 4: "moving"}.get(status, "unknown"))

    def _set_tilt(self, degrees: float) -> None:
        m = self._need_motor("tilt")
        try:
            m.ctrl_transfer(0x40, MotorRequest.SET_TILT, int(round(2 * degrees)) & 0xFFFF, 0, b"")
        except usb.core.USBError as e:
            raise self._translate(e, "setting the tilt") from e

    def _set_led(self, state: str) -> None:
        m = self._need_motor("LED")
        try:
            m.ctrl_transfer(0x40, MotorRequest.SET_LED, LED_CODES[state], 0, b"")
        except usb.core.USBError as e:
            raise self._translate(e, "setting the LED") from e

    # -- depth ------------------------------------------------------------------------------------------
    def depth_mm(self, raw) -> np.ndarray:
        """Depth (mm, float64; NaN = no data) of raw values by this device's own parameters."""
        if self.depth_parameters is None:
            raise StreamError(f"{self._name()}: open the device first: its depth parameters are read then")
        return self.depth_parameters.raw_to_mm(raw)
