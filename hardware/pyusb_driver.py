"""A PyUSB driver for the Kinect for Xbox 360 (camera 045E:02AE, motor 045E:02B0, audio 045E:02AD;
models 1414 and 1473) and the Kinect for Windows (camera 045E:02BF).

Written from the protocol's facts (``shared/notes/kinect-v1-usb.md``, :mod:`hardware.protocol`);
the same code runs a real Kinect (PyUSB's libusb1 backend, the ``libusb-package`` wheel's
libusb) and, in the tests, the emulated one (:class:`hardware.usb_emulator.EmulatorBackend`).

- :func:`list_kinects`: the attached cameras, by serial, with their model and bus position.
- :class:`KinectUSB`: one Kinect as a :class:`hardware.device.Device`. Opening claims the
  camera's interface 0 (detaching a kernel driver first; on a Kinect for Windows, then selects
  its alternate setting 1, without which its iso endpoints refuse transfers), reads the firmware's depth parameters
  (fixed parameters and const shift: :attr:`KinectUSB.depth_parameters`, used for raw → mm by
  :meth:`KinectUSB.depth_mm`), and finds its motor (the motor device behind the same hub).
  Each started stream keeps 32 isochronous transfers × 32 packets queued, resubmitted from their
  completion callbacks (:mod:`hardware.iso_transport`: a host controller moves iso data only
  while a transfer is queued), and has a reader thread that parses the completed copies, each
  1920-byte slot by its own header (:class:`hardware.reassembly.FrameAssembler`), and unpacks
  whole frames (:mod:`hardware.packing`) into a queue (one frame deep by default: the freshest,
  a newer frame taking the place of one nobody read). A frame with a lost or bad packet is
  counted (``counters[stream].frames_incomplete``) and never delivered.

libfreenect's quirks, kept (``docs/hardware.md``, "libfreenect's quirks"):

- a register write answered with a non-zero status (some real 1414s answer ``[0005 0001]`` and
  stream on) is counted (:attr:`KinectUSB.write_status_warnings`, and per stream
  ``counters[stream].write_status_warnings``) and logged on this module's logger, not raised;
- a model 1473 or a Kinect for Windows reports the all-zero serial :data:`ZERO_SERIAL`; the unit is
  known by its audio device's serial (the audio device behind the same hub), which
  :func:`list_kinects` and :class:`KinectUSB` use in its place; with no audio device found the
  zero serial stays, and ``DeviceInfo.note`` says so;
- two attached Kinects with one serial cannot be chosen by it:
  :class:`hardware.errors.DuplicateSerialError`, naming where each is.

Errors say what to do: no Kinect (cable, power adapter, ``lsusb``), permission denied (udev
rule), busy (another program has it), unplugged mid-stream (frames delivered before are kept by
whoever took them: :mod:`hardware.rig_capture` writes each frame as it arrives).
"""
from __future__ import annotations

import errno
import logging
import queue
import struct
import threading
import time

import numpy as np
import usb.core
import usb.util

from hardware.device import AccelReading, Device, DeviceInfo, Frame, STREAMS
from hardware.errors import (DeviceBusyError, DeviceDisconnected, DeviceError, DevicePermissionError,
                             DuplicateSerialError, FrameTimeout, NoDeviceError, ProtocolError, StreamError)
from hardware.protocol import (AUDIO_PIDS, K4W_ALT_SETTING, LAYOUTS, LED_CODES, PID_CAMERA,
                               PID_CAMERA_K4W, PID_MOTOR, VID_MICROSOFT, ZERO_SERIAL, DepthParameters, MotorRequest,
                               Opcode, Reg, decode_reply, encode_command, model_of)
from hardware.iso_transport import PACKETS, TRANSFERS, async_transport
from hardware.reassembly import FrameAssembler

__all__ = ["list_kinects", "KinectUSB", "UDEV_HINT", "default_backend", "ACK"]

log = logging.getLogger(__name__)

UDEV_HINT = ('on Linux, allow your user to use it with a udev rule, e.g. a file '
             '/etc/udev/rules.d/51-kinect.rules holding SUBSYSTEM=="usb", ATTR{idVendor}=="045e", '
             'ATTR{idProduct}=="02ae", MODE="0666" (and the same for 02b0, the motor, and 02ad, the audio device '
             'whose serial names a model 1473; 02bf and 02be on a Kinect for Windows), then unplug and '
             'replug the Kinect')
ACK = b"\x00\x00"              # a register write's reply payload when all is well: status 0, nothing else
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


def _hub_path(dev) -> tuple | None:
    """The device's parent hub as (bus, ports to it); None where the platform does not say
    (no ``port_numbers``): then no two devices can be known to share a hub."""
    ports = getattr(dev, "port_numbers", None) or ()
    return (dev.bus,) + tuple(ports[:-1]) if ports else None


def _sibling(camera, candidates: list, cameras: list):
    """The one of ``candidates`` (motor or audio devices) that belongs to ``camera``'s Kinect, or None.

    A Kinect's devices sit behind its own hub, so first the candidate with the camera's parent
    hub; failing that (a platform that does not give port numbers), the only candidate on the
    camera's bus, then the only one attached — as libfreenect's fnusb_find_sibling_device
    does, but only where the camera is also the only one there (on its bus, then attached):
    libfreenect would lend a second camera the first one's audio serial, and two cameras with
    one serial could not be told apart.
    """
    path = _hub_path(camera)
    if path is not None:
        for c in candidates:
            if _hub_path(c) == path:
                return c
    same_bus = [c for c in candidates if c.bus == camera.bus]
    if len(same_bus) == 1 and sum(k.bus == camera.bus for k in cameras) == 1:
        return same_bus[0]
    if len(candidates) == 1 and len(cameras) == 1:
        return candidates[0]
    return None


def _identity(camera, audio_devices: list, cameras: list) -> tuple[str, str]:
    """(serial, note) of a camera: its own serial string, or, where that is the all-zero one of a
    model 1473 / Kinect for Windows, that of its audio device (the serial the unit is known by,
    as libfreenect does); the note says which, or why the zero serial stayed. A serial of ``?``:
    its string could not be read (usually permissions, :data:`UDEV_HINT`)."""
    own = _serial(camera)
    if own[:len(ZERO_SERIAL)] != ZERO_SERIAL:
        return own or "?", ""
    audio = _sibling(camera, audio_devices, cameras)
    if audio is None:
        return ZERO_SERIAL, ("the camera reports the all-zero serial of a model 1473 / Kinect for Windows and no "
                             "audio device (045E:02AD; 02BE on a Kinect for Windows) was found beside it, whose "
                             "serial would name it: two such Kinects cannot be told apart")
    serial = _serial(audio)
    try:
        usb.util.dispose_resources(audio)     # only its serial was wanted: let the device go again
    except usb.core.USBError:
        pass
    if not serial:
        return ZERO_SERIAL, (f"the camera reports the all-zero serial of a model 1473 / Kinect for Windows and the "
                             f"serial of its audio device (045E:{audio.idProduct:04X}, bus {audio.bus} address "
                             f"{audio.address}) could not be read: permissions? {UDEV_HINT}")
    return serial, f"serial of its audio device 045E:{audio.idProduct:04X}"


def _cameras_with_identity(backend) -> list[tuple[object, str, str]]:
    """Every attached camera with its (serial, note), in bus order."""
    cams = sorted(_find(backend, (PID_CAMERA, PID_CAMERA_K4W)), key=lambda d: (d.bus or 0, d.address or 0))
    audio = _find(backend, AUDIO_PIDS) if cams else []
    return [(c, *_identity(c, audio, cams)) for c in cams]


def _duplicates_noted(found: list) -> list[tuple[object, str, str]]:
    """``found`` with a note on each camera whose serial another attached one reports too."""
    out = []
    for c, serial, note in found:
        others = [o for o, s, _ in found if s == serial and o is not c and serial != "?"]
        if others:
            where = ", ".join(f"bus {o.bus} address {o.address}" for o in others)
            note = "; ".join(n for n in (note, f"the same serial as the Kinect at {where}: a serial cannot "
                                               f"choose between them") if n)
        out.append((c, serial, note))
    return out


def list_kinects(backend=None) -> list[DeviceInfo]:
    """The Kinect cameras on USB (serial, model, bus, address), in bus order.

    A model 1473 or Kinect for Windows is listed by its audio device's serial (its camera
    reports zeros); ``note`` says so, or why the zero serial stayed, or that another attached
    Kinect reports the same serial. A serial of ``?`` means its string could not be read:
    usually permissions (see :data:`UDEV_HINT`). An empty list means none is attached.
    """
    backend = default_backend() if backend is None else backend
    if backend is None:
        return []
    return [DeviceInfo(serial, model_of(c.idProduct, c.bcdDevice), c.bus, c.address, "pyusb", note)
            for c, serial, note in _duplicates_noted(_cameras_with_identity(backend))]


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
        self.waiting = threading.Event()     # a read_frame of this stream waits now

    def begin(self) -> None:
        """Queue the transfers and start parsing (before the stream's registers are written)."""
        self.start()
        self.transport.start(self._enqueue)

    def end(self) -> None:
        """Stop the thread and cancel the transfers; waits at most 2 s for the thread."""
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
        """One completed transfer: its packets into frames, whole frames queued in their wire
        format (unpacked by the reading thread, :meth:`unpack`: numpy's whole-frame steps let
        go of the GIL, and each time this thread waited to get it back while its transfers
        piled up — with three Kinects in one process the depth readers fell a second behind)."""
        if c.status == "no_device":
            raise usb.core.USBError("No such device (it may have been disconnected)",
                                    error_code=-errno.ENODEV, errno=errno.ENODEV)
        for f in self.assembler.feed(c.data):
            self._put((f.data, f.timestamp, time.monotonic()))

    def unpack(self, packed: bytes) -> np.ndarray:
        """A whole frame from its wire format to the stream's array."""
        from hardware.packing import unpack_10bit, unpack_11bit
        shape = STREAMS[self.stream].shape
        if self.stream == "depth":
            return unpack_11bit(packed, shape)
        if self.stream == "ir":
            return unpack_10bit(packed, shape)
        return np.frombuffer(packed, np.uint8).reshape(shape).copy()

    def run(self) -> None:
        """Parse completed transfers into frames until stopped and the completions are drained."""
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
        (:mod:`hardware.iso_transport`: 64 × 32; libfreenect's, in C, 16 × 16).
    """

    def __init__(self, serial: str | None = None, backend=None, sensor: str | None = None,
                 transfer_timeout_ms: int = 100, queue_frames: int = QUEUE_FRAMES, iso_transfers: int = TRANSFERS,
                 iso_packets: int = PACKETS):
        self.queue_frames = int(queue_frames)
        self.iso_transfers, self.iso_packets = int(iso_transfers), int(iso_packets)
        self._backend = default_backend() if backend is None else backend
        found = _cameras_with_identity(self._backend)
        if not found:
            raise NoDeviceError("no Kinect for Xbox 360 (USB 045E:02AE) is attached: check that its USB cable is "
                                "plugged in and that its own power adapter is connected (USB alone cannot power "
                                "it); `lsusb` should list 045e:02ae, 045e:02b0 and 045e:02ad")
        if serial is None:
            if len(found) > 1:
                raise DeviceError(f"{len(found)} Kinects are attached ({', '.join(s for _, s, _ in found)}): "
                                  f"say which one by its serial")
            cam, ser, note = found[0]
        else:
            match = [(c, s, n) for c, s, n in found if s == serial]
            if not match:
                attached = ", ".join(s if s != "?" else "? (serial unreadable: permissions)" for _, s, _ in found)
                raise NoDeviceError(f"no Kinect with serial {serial!r}; attached: {attached}")
            if len(match) > 1:
                # taking the first would open whichever the bus lists first: not necessarily
                # the one the rig file means, and its frames would be written as the other's
                raise DuplicateSerialError.naming(serial, [c for c, _, _ in match])
            cam, ser, note = match[0]
        super().__init__(DeviceInfo(ser, model_of(cam.idProduct, cam.bcdDevice), cam.bus, cam.address, "pyusb", note),
                         sensor)
        self._camera = cam
        self._motor = None
        #: Register writes answered with something other than a bare ACK since this object was
        #: made (logged, not raised: see :meth:`write_register`).
        self.write_status_warnings = 0
        self._write_replies_logged: set[bytes] = set()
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
        if cam.idProduct == PID_CAMERA_K4W:
            self._select_k4w_alt_setting()
        if self.info.serial == "?":        # readable now that it is open
            ser, note = _identity(cam, _find(self._backend, AUDIO_PIDS), _find(self._backend, (PID_CAMERA,
                                                                                               PID_CAMERA_K4W)))
            self.info = DeviceInfo(ser, self.info.model, self.info.bus, self.info.address, "pyusb", note)
        try:
            self.depth_parameters = DepthParameters.from_replies(
                self._command(Opcode.FIXED_PARAMS, [0, 0, 0, 0, 0]),
                self._command(Opcode.ALGORITHM_PARAMS, [0x00, 0, 1, 30, 0]))
        except usb.core.USBError as e:
            raise self._translate(e, "reading its depth parameters") from e
        self._motor = self._find_motor()

    def _select_k4w_alt_setting(self) -> None:
        """Interface 0's alternate setting 1: a Kinect for Windows' iso endpoints carry data only
        there (in setting 0 every transfer on them is refused), as libfreenect selects it."""
        try:
            self._camera.set_interface_altsetting(interface=0, alternate_setting=K4W_ALT_SETTING)
        except (usb.core.USBError, ValueError) as e:
            if isinstance(e, usb.core.USBError) and _usb_errno(e) in (errno.ENODEV, errno.EACCES, errno.EPERM,
                                                                      errno.EBUSY):
                raise self._translate(e, "selecting the camera's alternate setting 1") from e
            raise DeviceError(f"{self._name()}: a Kinect for Windows (045E:02BF) streams only in alternate setting "
                              f"{K4W_ALT_SETTING} of its camera's interface 0, and selecting it failed ({e}); "
                              f"unplug and replug it, then try again") from e

    def _find_motor(self):
        if self.model != "1414":
            return None     # a 1473 / Kinect for Windows drives its motor through its audio device
        cams = _find(self._backend, (PID_CAMERA, PID_CAMERA_K4W))
        return _sibling(self._camera, _find(self._backend, (PID_MOTOR,)), cams)

    def describe(self) -> str:
        """One line: serial, model, where on USB, what to know about its serial, and the
        register writes it answered with a non-zero status (if any)."""
        line = self.info.describe()
        if self.write_status_warnings:
            line += (f"   ({self.write_status_warnings} register write(s) answered with a non-zero status; "
                     f"streaming goes on)")
        return line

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
        """Write a camera register.

        A reply other than a bare ACK (status word 0, nothing after it) is counted
        (:attr:`write_status_warnings`) and logged on this module's logger, not raised:
        libfreenect's write_register only warns, and real 1414 units answer register writes
        with ``[0005 0001]`` while streaming normally — failing there would refuse a working
        Kinect. The first such reply of each kind is a warning, later ones debug messages (a
        capture writes these registers at every start and stop). A reply that breaks the
        protocol (magic, tag, length) still raises :class:`~hardware.errors.ProtocolError`.
        """
        r = self._command(Opcode.WRITE_REGISTER, [reg, value])
        if r != ACK:
            self.write_status_warnings += 1
            words = " ".join(f"{w:04x}" for w in struct.unpack(f"<{len(r) // 2}H", r[:len(r) // 2 * 2]))
            if r in self._write_replies_logged:
                log.debug("%s: register 0x%03x <- %d answered [%s] (%d such replies so far)", self._name(), reg,
                          value, words, self.write_status_warnings)
            else:
                self._write_replies_logged.add(r)
                log.warning("%s: register 0x%03x <- %d answered [%s], not [0000]: counted (write_status_warnings), "
                            "not fatal, as libfreenect only warns (some real Kinects answer so and stream on); "
                            "further replies like it are logged at debug level", self._name(), reg, value, words)

    def read_register(self, reg: int) -> int:
        """The camera's 16-bit register ``reg``.

        Raises
        ------
        ProtocolError
            If the device refuses the read (names the register and the reply).
        """
        r = self._command(Opcode.READ_REGISTER, [reg])
        if len(r) < 4 or struct.unpack_from("<H", r)[0] != 0:
            raise ProtocolError(f"{self._name()}: reading register 0x{reg:03x}: the device refused (reply {r.hex()})")
        return struct.unpack_from("<H", r, 2)[0]

    # -- streams -------------------------------------------------------------------------------------
    def _start(self, stream: str) -> None:
        warned = self.write_status_warnings
        try:
            reader = _Reader(self, stream)
            if stream == "depth":
                self._readers[stream] = reader
                reader.begin()                     # the transfers are queued before the stream starts
                self._check_queued(reader, stream)
                for reg, v in ((Reg.PROJECTOR_CYCLE, 0), (Reg.DEPTH_STREAM, 0), (Reg.DEPTH_FORMAT, 3),
                               (Reg.DEPTH_RES, 1), (Reg.DEPTH_FPS, 30), (Reg.DEPTH_STREAM, 2), (Reg.DEPTH_MIRROR, 0)):
                    self.write_register(reg, v)
            else:
                self._readers[stream] = reader
                reader.begin()
                self._check_queued(reader, stream)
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
            err = self._translate(e, f"starting the {stream} stream")
            if self._camera.idProduct == PID_CAMERA_K4W and _usb_errno(e) in (errno.EIO, errno.ENOENT):
                # what a host sees where the alternate setting was not selected: say so
                err = DeviceError(f"{err}; a Kinect for Windows (045E:02BF) refuses isochronous transfers unless its "
                                  f""
                                  f""
                                  f"camera's interface 0 is in alternate setting {K4W_ALT_SETTING}, which opening it "
                                  f""
                                  f""
                                  f"selects: unplug and replug it, then open it again")
            raise err from e
        except DeviceError:
            self._stop_reader(stream)
            raise
        finally:
            self.counters[stream].write_status_warnings += self.write_status_warnings - warned

    def _check_queued(self, reader: "_Reader", stream: str) -> None:
        """Raise if the host refused every one of the stream's transfers: no data could ever
        come, and waiting would only end in a timeout that blames the device."""
        c = reader.transport.counters
        if c.submitted == 0 and c.resubmit_errors > 0:
            why = (f"; a Kinect for Windows refuses them unless its interface 0 is in alternate setting "
                   f"{K4W_ALT_SETTING}" if self._camera.idProduct == PID_CAMERA_K4W else "")
            raise StreamError(f"{self._name()}: the host refused all {c.resubmit_errors} isochronous transfers of the "
                              f""
                              f""
                              f"{stream} stream on endpoint 0x{reader.layout.endpoint:02x}{why}; unplug and replug "
                              f"the Kinect, then open it again")

    def _stop_reader(self, stream: str) -> None:
        r = self._readers.pop(stream, None)
        if r is not None:
            r.end()

    def _stop(self, stream: str) -> None:
        warned = self.write_status_warnings
        try:
            if not self._disconnected:
                self.write_register(Reg.DEPTH_STREAM if stream == "depth" else Reg.VIDEO_STREAM, 0)
        except usb.core.USBError as e:
            if _usb_errno(e) not in (errno.ENODEV, errno.ENOENT):
                raise self._translate(e, f"stopping the {stream} stream") from e
        finally:
            self.counters[stream].write_status_warnings += self.write_status_warnings - warned
            self._stop_reader(stream)

    def host_demand(self, stream: str) -> tuple[bool, int]:
        """(a :meth:`read_frame` of ``stream`` is waiting now, whole frames it delivered since the
        stream started). A real Kinect streams regardless; an emulated one whose frames are
        rendered paces itself by this (:class:`hardware.usb_emulator.EmulatedKinect` ``paced_by``)."""
        r = self._readers.get(stream)
        return (False, 0) if r is None else (r.waiting.is_set(), r.delivered)

    def _read_frame(self, stream: str, timeout_s: float) -> Frame:
        r = self._readers[stream]
        r.waiting.set()
        try:
            return self._next_whole_frame(r, stream, timeout_s)
        finally:
            r.waiting.clear()

    def _next_whole_frame(self, r: "_Reader", stream: str, timeout_s: float) -> Frame:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                packed, ts, host_t = r.frames.get(timeout=min(0.05, max(0.0, deadline - time.monotonic())))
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
                                       f"packets, {c.packets_lost} lost): is the device stalled?") from None
        seq = r.delivered
        r.delivered += 1
        return Frame(stream, r.unpack(packed), int(ts), host_t, seq, self.serial, self.sensor,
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
