"""Capturing a rig of devices into capture folders: what ``kinectnet capture`` runs.

The devices are anything with the :class:`hardware.device.Device` interface — real Kinects
through the PyUSB driver, emulated ones behind it, simulated ones — and what is written is a
capture folder (:mod:`hardware.capture_folder`) that ``kinectnet calibrate internal``,
``kinectnet calibrate network`` and the fusion read exactly as they read renders.

Three captures, each guided by an :class:`Operator` (a person at the console, or a script that
moves boards in a simulation):

- :func:`capture_internal` (paper §3.1.1): sensor by sensor, the operator covers the projector
  and lights the lamps; for each view the board is moved, the lamp-lit IR and the colour image
  are grabbed, and the view is accepted only if the board is found in both; until enough views.
  Then, the projector uncovered, the depth views (the paper has none): the board at distances spread over
  the working range, raw depth and colour of each, kept when the colour image shows the board and
  the depth covers it — what ``kinectnet calibrate internal`` fits the unit's depth model to.
- :func:`capture_network` (§4.3): for each overlapping pair, board placements that both sensors
  see, both projectors on: projector-on IR, raw depth and colour of each.
- :func:`capture_scan` (§4.4): the time slots one after another — start the slot's devices, a
  frame each, stop them — so no depth map carries another unit's dots.
- :func:`capture_floor`: the empty bay, sensor by sensor (each alone: no other projector's dots),
  several depth frames each, which the fusion fits the floor to (:mod:`fusion.floor_file`).

Every frame is written as it arrives. When a capture stops half-way — a device unplugged or
stalled, the operator stopping it, a view that cannot be had, Ctrl-C — the frames captured before
are kept: the folder is closed with what it has (``frames.yaml``'s ``scene.interrupted`` says
what happened) and :class:`CaptureInterrupted` names it (Ctrl-C goes on as itself). It is put at
the output path only if nothing is there; an earlier capture there (``--overwrite``) stays as it
was, and the interrupted one is kept beside it as ``<name>.interrupted``.
"""
from __future__ import annotations

import time
from collections.abc import Mapping
from pathlib import Path

import cv2
import numpy as np

from calib.corners import find_board_corners
from calib.errors import ArgumentError, BoardNotFoundError, KinectnetError, OutputError
from calib.network_calibration import find_placement_corners
from calib.progress import ProgressCallback, notify
from calib.rig import Rig
from hardware.capture_folder import CaptureWriter
from scenes.targets import PAPER_BOARD, Checkerboard
from hardware.device import Device
from hardware.errors import DeviceError, DuplicateSerialError, NoDeviceError
from kinectnet.errors import CaptureAborted, CaptureInterrupted

__all__ = ["Operator", "ConsoleOperator", "CaptureAborted", "CaptureInterrupted", "rig_serials", "open_rig_devices",
           "grab", "capture_internal", "capture_network", "capture_scan", "capture_floor", "rig_with_device_depth",
           "rig_with_device_serials", "IR_ROWS", "FLOOR_FRAMES", "EMPTY_BAY", "DEPTH_VIEWS", "DEPTH_VIEW_RANGE_M",
           "DEPTH_VIEW_MIN_SHARE", "depth_view_distance_m", "board_depth_share", "planned_placement_prompt"]

IR_ROWS = 480        # the IR camera model's rows: the wire's 488-row IR frame is cut to them
#: Depth views of ``capture internal`` span this range of board distances, near to far (m): the
#: depth model's two terms are told apart by the spread of 1/z (calib.depth_calibration), and the
#: Kinect returns depth on a board from ≈ 0.6 m to beyond 3 m.
DEPTH_VIEW_RANGE_M = (0.7, 3.0)
#: Depth views per sensor ``kinectnet capture internal`` takes by default (≥ 3 make a depth model;
#: 10 give its two terms to ≈ 0.1 % and the distortion's map, ``docs/fidelity.md``).
DEPTH_VIEWS = 10
#: A depth view is kept when at least this share of the board's area in the depth image has depth.
DEPTH_VIEW_MIN_SHARE = 0.6


def planned_placement_prompt(pair, placement, view: int, wanted: int) -> str:
    """Where to hold the board for ``pair``, placement ``view`` of ``wanted`` (0-based): "pair (K1, K2),
    placement 3/12: hold the board at x=… y=… …" (:func:`planner.placements.format_placement`)."""
    from planner.placements import format_placement
    return f"pair ({pair[0]}, {pair[1]}), placement {view + 1}/{wanted}: {format_placement(placement)}"


def depth_view_distance_m(view: int, wanted: int, span=DEPTH_VIEW_RANGE_M) -> tuple[float, float]:
    """The board distance (lo, hi) in metres asked for depth view ``view`` of ``wanted``: the
    range cut into ``wanted`` equal steps of 1/z (the depth model is linear in 1/z), nearest first."""
    if not 0 <= view < wanted:
        raise ArgumentError(f"depth view {view} of {wanted}")
    a, b = 1.0 / span[0], 1.0 / span[1]
    step = (a - b) / wanted
    return 1.0 / (a - step * view), 1.0 / (a - step * (view + 1))


def board_depth_share(raw: np.ndarray, corners_rgb: np.ndarray, offset_px=(5, 4)) -> float:
    """Share of the board's inner-corner hull in a raw depth image (480, 640) that has depth.

    The hull is taken from the colour image's corners: the colour camera sits 2.5 cm beside the
    IR camera with a focal 10 % shorter, so at ≥ 0.7 m the hull shrunk to 80 % about its centre
    and moved by the depth image's (5, 4) px offset lies on the board in the depth image too —
    enough to tell a board with depth from one without (the calibration then measures the
    board's pixels exactly, through the calibrated cameras)."""
    c = np.asarray(corners_rgb, dtype=np.float64).reshape(-1, 2)
    centre = c.mean(axis=0)
    hull = cv2.convexHull(((c - centre) * 0.8 + centre + np.asarray(offset_px)).astype(np.float32))
    mask = np.zeros(raw.shape[:2], np.uint8)
    cv2.fillConvexPoly(mask, np.rint(hull).astype(np.int32), 1)
    inside = mask.astype(bool)
    if not inside.any():
        return 0.0
    return float(np.mean(raw[inside] < 2047))


class Operator:
    """What a capture asks of the person at the rig. Each method returns when they are done; a
    subclass that raises :class:`CaptureAborted` stops the capture."""

    def tell(self, message: str) -> None:
        """Something to know (a view refused, a slot done)."""

    def prepare_internal(self, sensor: str, device: Device) -> None:
        """Cover ``sensor``'s projector window and light the lamps beside it."""

    def finish_internal(self, sensor: str, device: Device) -> None:
        """Uncover the projector and switch the lamps off."""

    def place_board(self, sensors: tuple, view: int, wanted: int, attempt: int) -> None:
        """Put (move) the board where every one of ``sensors`` sees it whole, then hold it still."""

    def place_board_at(self, pair: tuple, placement, view: int, wanted: int, attempt: int) -> None:
        """Put the board for ``pair`` at a planned placement (:class:`planner.placements.BoardPlacement`,
        ``kinectnet capture network --placements``), view ``view`` of ``wanted`` (0-based), and hold it
        still. By default as :meth:`place_board`."""
        self.place_board(tuple(pair), view, wanted, attempt)

    def place_board_for_depth(self, sensor: str, view: int, wanted: int, attempt: int) -> None:
        """Depth view ``view`` of ``wanted``: the board where ``sensor`` sees it whole, at the
        view's share of the distance range (near to far: :func:`depth_view_distance_m`), facing
        the sensor within ≈ 30°, held still (the projector uncovered). By default as
        :meth:`place_board`."""
        self.place_board((sensor,), view, wanted, attempt)

    def clear_bay(self, what: str) -> None:
        """Get the bay ready for ``what`` (e.g. "the scan of the vehicle")."""


class ConsoleOperator(Operator):
    """The operator at the terminal: each step printed, Enter when done, ``q`` to stop."""

    def __init__(self, ask=input, say=print):
        self.ask, self.say = ask, say

    def _wait(self, message: str) -> None:
        if self.ask(f"{message} — Enter when done, q to stop: ").strip().lower() in ("q", "quit"):
            raise CaptureAborted("stopped by the operator")

    def tell(self, message):
        """Print ``message``."""
        self.say(message)

    def prepare_internal(self, sensor, device):
        """Ask for ``sensor``'s projector window to be covered and its lamps lit; wait for Enter.

        Raises
        ------
        CaptureAborted
            When the operator answers ``q`` (or ``quit``).
        """
        self._wait(f"{sensor}: cover its projector window (the left one, seen from the front) and switch on the "
                   f"lamps beside it")

    def finish_internal(self, sensor, device):
        """Ask for ``sensor``'s projector to be uncovered and its lamps put out; wait for Enter.

        Raises
        ------
        CaptureAborted
            When the operator answers ``q`` (or ``quit``).
        """
        self._wait(f"{sensor}: uncover its projector and switch the lamps off")

    def place_board(self, sensors, view, wanted, attempt):
        """Ask for the board in a new place where every one of ``sensors`` sees it whole (view ``view``
        of ``wanted``, 0-based; ``attempt`` > 0 says which try); wait for Enter.

        Raises
        ------
        CaptureAborted
            When the operator answers ``q`` (or ``quit``).
        """
        who = " and ".join(sensors)
        self._wait(f"view {view + 1}/{wanted}: move the board to a new place where {who} see"
                   f"{'s' if len(sensors) == 1 else ''} it whole, tilted a little, and hold it still"
                   + (f" (try {attempt + 1})" if attempt else ""))

    def place_board_at(self, pair, placement, view, wanted, attempt):
        """Ask for the board at a planned placement: "pair (K1, K2), placement 3/12: hold the board at
        x=… y=… …" (:func:`planned_placement_prompt`); wait for Enter.

        Raises
        ------
        CaptureAborted
            When the operator answers ``q`` (or ``quit``).
        """
        again = (f" (try {attempt + 1}: move it a few cm, or turn it a few degrees, until both see it whole)"
                 if attempt else "")
        self._wait(f"{planned_placement_prompt(pair, placement, view, wanted)}, and hold it still{again}")

    def place_board_for_depth(self, sensor, view, wanted, attempt):
        """Ask for the board at depth view ``view``'s distance from ``sensor`` (m,
        :func:`depth_view_distance_m`), facing it within 30°; wait for Enter.

        Raises
        ------
        CaptureAborted
            When the operator answers ``q`` (or ``quit``).
        """
        lo, hi = depth_view_distance_m(view, wanted)
        again = f" (try {attempt + 1})" if attempt else ""
        self._wait(f"{sensor} depth view {view + 1}/{wanted}: move the board {lo:.1f}–{hi:.1f} m from it, whole in "
                   f"view, facing it (tilted under 30°), and hold it still{again}")

    def clear_bay(self, what):
        """Ask for the bay to hold nothing but what ``what`` captures; wait for Enter.

        Raises
        ------
        CaptureAborted
            When the operator answers ``q`` (or ``quit``).
        """
        self._wait(f"ready for {what}: nothing but what should be captured in view of the sensors")


# --- devices --------------------------------------------------------------------------------------
def rig_serials(rig: Rig, attached: list) -> dict[str, str]:
    """Map the rig's sensors to the serials of attached devices (``DeviceInfo`` list).

    Raises
    ------
    NoDeviceError
        A sensor without a serial in the rig file, two sensors with one serial, or a serial that
        is not attached (all such are named, with the serials that are attached).
    DuplicateSerialError
        Two or more attached devices report a sensor's serial (named by bus and address, with
        what to do): the sensor's frames could come from either of them.
    """
    have = {d.serial for d in attached}
    no_serial = [s.name for s in rig if not s.serial]
    if no_serial:
        raise NoDeviceError(f"rig '{rig.name}': sensor(s) {no_serial} have no serial; give each sensor the serial "
                            f"of its Kinect in the rig file (attached: {sorted(have) or 'none'}; `kinectnet devices` "
                            f""
                            f"lists them)")
    named = {}
    for s in rig:
        named.setdefault(s.serial, []).append(s.name)
    twice = {serial: names for serial, names in named.items() if len(names) > 1}
    if twice:
        serial, names = next(iter(twice.items()))
        raise NoDeviceError(f"rig '{rig.name}': sensors {names} all name the Kinect with serial {serial!r}; each "
                            f"sensor is one Kinect: give each its own serial in the rig file (`kinectnet devices` "
                            f"lists them)")
    missing = [f"{s.name} ({s.serial})" for s in rig if s.serial not in have]
    if missing:
        raise NoDeviceError(f"rig '{rig.name}': no attached Kinect for {', '.join(missing)}; attached: "
                            f"{sorted(have) or 'none'}")
    for s in rig:
        same = [d for d in attached if d.serial == s.serial]
        if len(same) > 1:
            raise DuplicateSerialError.naming(s.serial, same, context=f"rig '{rig.name}': sensor {s.name}")
    return {s.name: s.serial for s in rig}


def open_rig_devices(rig: Rig, backend=None) -> dict[str, Device]:
    """Open the rig's Kinects on USB by the serials in the rig file (closing any opened if one fails).

    A model 1473 / Kinect for Windows is found by its audio device's serial, as
    :func:`hardware.pyusb_driver.list_kinects` lists it.

    Raises
    ------
    NoDeviceError, DuplicateSerialError
        As :func:`rig_serials`.
    hardware.errors.DeviceError
        A Kinect could not be opened (permissions, busy, unplugged: the message says what to do).
    """
    from hardware.pyusb_driver import KinectUSB, list_kinects
    serials = rig_serials(rig, list_kinects(backend))
    devices: dict[str, Device] = {}
    try:
        for name, serial in serials.items():
            devices[name] = KinectUSB(serial, backend=backend, sensor=name).open()
    except BaseException:
        for d in devices.values():
            d.close()
        raise
    return devices


def grab(device: Device, streams, timeout_s: float | None = None) -> dict:
    """One frame of each of ``streams`` (``depth``, ``ir``, ``rgb_bayer``): started, read, and
    stopped again — those this call started; a stream already running stays on. Depth runs
    beside either video stream; IR and colour take turns (they share an endpoint).
    ``timeout_s``: per frame; default 3 s (a stream just started), or the device's own
    :attr:`~hardware.device.Device.frame_timeout_s` where longer."""
    if timeout_s is None:
        timeout_s = max(3.0, device.frame_timeout_s)
    streams = list(streams)
    before = set(device.running)
    out = {}
    video = [s for s in streams if s in ("ir", "rgb_bayer")]
    first = (["depth"] if "depth" in streams else []) + video[:1]
    try:
        for s in first:
            device.start(s)
        for s in first:
            out[s] = device.read_frame(s, timeout_s)
        for s in video[1:]:
            device.stop(video[0])
            device.start(s)
            out[s] = device.read_frame(s, timeout_s)
    finally:
        for s in streams:
            if s in device.running and s not in before:
                device.stop(s)
    return out


def _demosaic(bayer: np.ndarray) -> np.ndarray:
    from sim.bayer import demosaic_grbg
    return demosaic_grbg(bayer)


def _add(w: CaptureWriter, sensor: str, frames: dict, view: int, lamps: bool, device: Device | None = None,
         rgb: np.ndarray | None = None) -> None:
    """The frames of one sensor in one view. ``lamps``: the internal calibration's frame, the
    projector covered and the lamps lit — what the operator was asked to do, since a Kinect
    1414 cannot tell (its frames say the projector runs whenever IR runs). The accelerometer's
    reading goes with every frame (``accel_counts``): the gravity vector, a prior for the
    network calibration."""
    ir = frames.get("ir")
    bayer = frames.get("rgb_bayer")
    depth = frames.get("depth")
    w.add(sensor, ir=None if ir is None else ir.data[:IR_ROWS],
          ir_projector=None if ir is None else not lamps,
          lamps=lamps, depth_raw=None if depth is None else depth.data,
          rgb_bayer=None if bayer is None else bayer.data,
          rgb=rgb if rgb is not None or bayer is None else _demosaic(bayer.data),
          view=view, accel_counts=_accel(device, frames))


def _accel(device: Device | None, frames: dict):
    """The accelerometer with the frames: the frame's own reading where it has one, else the
    device's now (None where it has no accelerometer, e.g. a Kinect without its motor device)."""
    for f in frames.values():
        if f.accel is not None:
            return f.accel.counts
    if device is None:
        return None
    try:
        return device.accelerometer().counts
    except DeviceError:
        return None


def rig_with_device_depth(rig: Rig, devices: Mapping) -> Rig:
    """The rig with each sensor's depth model (f·b, doff) taken from its device's firmware
    parameters where the device reports them (a Kinect on USB: ``KinectUSB.depth_parameters``),
    so the capture's ``rig.yaml`` turns its raw depth into metres as the device itself would.
    The focal length stays the rig's; the baseline becomes f·b / focal."""
    import dataclasses
    out = rig
    for name, dev in devices.items():
        p = getattr(dev, "depth_parameters", None)
        if p is None or name not in rig.names:
            continue
        fb, doff = p.depth_model_terms()
        k = rig.kinect(name)
        depth = dataclasses.replace(k.depth, baseline_m=fb / k.depth.focal_px, doff=doff)
        sensor = rig.sensor(name)
        out = out.with_sensor(dataclasses.replace(sensor, kinect=k.with_(depth=depth)))
    return out


def rig_with_device_serials(rig: Rig, devices: Mapping) -> Rig:
    """The rig with each sensor's serial that of the device that captured it, where the rig
    gives none (a simulated rig, the built-in paper rig): the capture's ``rig.yaml`` then says
    which Kinect took each sensor's frames, and ``kinectnet fuse`` can tell a scan of other
    Kinects from the calibrated ones. A rig file's own serials are the devices' already
    (:func:`open_rig_devices` opens them by it)."""
    import dataclasses
    out = rig
    for name, dev in devices.items():
        serial = getattr(dev, "serial", None)
        # "?" (unreadable), "unknown" (a recording that does not say) and the all-zero serial of
        # a 1473 without its audio device name no Kinect
        if name in rig.names and not rig.sensor(name).serial and serial and serial not in ("?", "unknown") \
                and set(serial) != {"0"}:
            out = out.with_sensor(dataclasses.replace(out.sensor(name), serial=serial))
    return out


class _Session:
    """A capture folder written frame by frame, closed with what it has if a device fails. Its
    ``rig.yaml`` carries the devices' own depth parameters (:func:`rig_with_device_depth`) and
    serials (:func:`rig_with_device_serials`)."""

    def __init__(self, out, rig: Rig, scene: dict, overwrite: bool, source: str, devices: Mapping | None = None):
        rig = rig_with_device_serials(rig_with_device_depth(rig, devices or {}), devices or {})
        self.w = CaptureWriter(out, rig, overwrite=overwrite, source=source, scene=scene)
        self.out = Path(out)

    def __enter__(self) -> CaptureWriter:
        self.w.open()
        return self.w

    def __exit__(self, exc_type, exc, tb):
        failed_write = None
        if exc_type is None:
            try:
                # the last frames' files are written behind the capture: one that cannot be
                # written (a full disk) stops it here, and the frames before it are kept as below
                self.w.wait()
            except OutputError as e:
                failed_write = e
                exc_type, exc = type(e), e
            else:
                self.w.close()
                return False
        if not self.w.frames:
            self.w.abort()
            if failed_write is not None:     # no exception is on its way out to raise it
                raise failed_write
            return False
        # whatever stopped it — a device lost, the operator's "q", a board not found, Ctrl-C —
        # the frames already captured are kept: a technician's twenty minutes are not thrown away
        # — as a new folder: never in place of an earlier capture at the same path (--overwrite
        # replaces one only with a complete capture)
        why = " ".join(str(exc).split()) or exc_type.__name__
        self.w.scene = dict(self.w.scene or {}, interrupted=why)
        path = self.w.close_beside("interrupted")
        beside = "" if path == self.out else f" (beside {self.out}, which is unchanged)"
        if self.w.dropped:      # frames whose files could not be written (a full disk): named, not kept
            beside += (f"; {len(self.w.dropped)} frame(s) whose files could not be written are left out: "
                       + "; ".join(self.w.dropped))
        self.saved = path
        if issubclass(exc_type, KinectnetError):
            raise CaptureInterrupted(f"{why} — the {len(self.w.frames)} frames captured before it are saved in "
                                     f"{path}{beside} (frames.yaml says where it stopped)", path,
                                     len(self.w.frames)) from exc
        if exc is not None:     # what the command line says on Ctrl-C (kinectnet.cli.main)
            exc.kinectnet_note = (f"the {len(self.w.frames)} frames captured before it are saved in {path}{beside} "
                                  f"(frames.yaml says where it stopped)")
        return False


SETTLE_FRAMES = 2    # depth frames dropped after a group of devices starts, before the one kept


def _start_together(devices: Mapping, sensors, settle_frames: int) -> None:
    """Start depth (and so the projector) on every one of ``sensors``, then drop each one's
    first ``settle_frames`` depth frames: a frame exposed while a later device of the group was
    still starting would hold fewer projectors than the others (and a real Kinect's first frames
    after starting are its auto exposure settling). Two suffice for the PyUSB driver's one-frame
    queue: of the frames a device delivers, only the first two (one queued, one in flight) can
    have been received before every device of the group ran — so a capture through the driver
    keeps the same frame a simulated device renders on demand, bit for bit."""
    for s in sensors:
        devices[s].start("depth")
    for s in sensors:
        for _ in range(settle_frames):
            devices[s].read_frame("depth")


def _stop_depth(devices: Mapping, sensors) -> None:
    for s in sensors:
        if devices[s].is_open and "depth" in devices[s].running:
            devices[s].stop("depth")


def _check_devices(devices: Mapping, sensors) -> None:
    missing = [s for s in sensors if s not in devices]
    if missing:
        raise NoDeviceError(f"no device for sensor(s) {missing}; devices given for {sorted(devices)}")


def capture_internal(devices: Mapping[str, Device], rig: Rig, out, views: int, operator: Operator, *,
                     sensors=None, board: Checkerboard = PAPER_BOARD, max_attempts: int = 5,
                     overwrite: bool = False, source: str = "kinect", progress: ProgressCallback | None = None,
                     depth_views: int = 0) -> Path:
    """The internal calibration's captures (paper §3.1.1), ``views`` accepted views per sensor,
    then ``depth_views`` projector-lit depth views per sensor.

    Parameters
    ----------
    devices : mapping sensor → Device
    rig : Rig
        The rig (written as the folder's ``rig.yaml``; its sensors' models are the nominal ones
        until calibrated).
    views : int
        Views to accept per sensor (the paper: 100).
    operator : Operator
    board : scenes.targets.Checkerboard
        The board (the paper's: 9 × 7 squares of 36 mm); written in ``frames.yaml``'s scene.
    max_attempts : int
        Tries per view before giving up on the sensor (raises).
    progress : ProgressCallback, optional
        A :class:`calib.progress.Progress` (stage the sensor: views accepted of those wanted) per
        view accepted.
    depth_views : int
        After the lamp-lit views and the projector uncovered, board views for the unit's depth
        model (the paper has none): raw depth and colour, the board at distances
        spread over :data:`DEPTH_VIEW_RANGE_M` (:meth:`Operator.place_board_for_depth`), kept
        when the board is found in the colour image and at least :data:`DEPTH_VIEW_MIN_SHARE` of
        it has depth. Their views are numbered on after the lamp-lit ones (``views`` …), with no
        IR image; ``kinectnet calibrate internal`` takes each one's board pose from its colour
        corners. 0: none (≥ 3 at distinct distances are needed for a depth model; 10 is good).

    Raises
    ------
    KinectnetError
        A view not accepted after ``max_attempts`` tries (names the sensor and what was missing).
    CaptureInterrupted
        A device failed; the views before it are saved.
    """
    sensors = list(sensors or rig.names)
    _check_devices(devices, sensors)
    pattern = (board.squares[0] - 1, board.squares[1] - 1)
    scene = {"kind": "board", "board_squares": list(board.squares), "board_square_size_m": board.square_size_m}
    with _Session(out, rig, scene, overwrite, source, devices) as w:
        for s in sensors:
            dev = devices[s]
            operator.prepare_internal(s, dev)
            for v in range(views):
                for attempt in range(max_attempts):
                    operator.place_board((s,), v, views, attempt)
                    fr = grab(dev, ("ir", "rgb_bayer"))
                    ir_ok = find_board_corners(fr["ir"].data[:IR_ROWS], pattern) is not None
                    rgb = _demosaic(fr["rgb_bayer"].data)      # checked here, written as it is
                    rgb_ok = find_board_corners(rgb, pattern) is not None
                    if ir_ok and rgb_ok:
                        _add(w, s, fr, v, lamps=True, device=dev, rgb=rgb)
                        notify(progress, s, v + 1, views, "view accepted")
                        break
                    why = " and ".join(n for n, ok in (("IR", ir_ok), ("colour", rgb_ok)) if not ok)
                    operator.tell(f"{s}: view {v + 1} not accepted: no {pattern[0]}×{pattern[1]} board in the {why} "
                                  f"image")
                else:
                    raise BoardNotFoundError(f"{s}: view {v + 1}: the board was not found in both images in "
                                         f"{max_attempts} tries; is it lit, whole in view, within 0.5–2.5 m?")
            operator.finish_internal(s, dev)
            for v in range(depth_views):
                _capture_depth_view(w, s, dev, v, depth_views, views + v, pattern, rig.kinect(s).depth.offset_px,
                                    operator, max_attempts, progress)
    return Path(out)


def _capture_depth_view(w: CaptureWriter, s: str, dev: Device, v: int, wanted: int, view_id: int, pattern,
                        offset_px, operator: Operator, max_attempts: int, progress: ProgressCallback | None) -> None:
    """One accepted depth view of :func:`capture_internal` (raises after ``max_attempts`` refusals);
    ``offset_px``: the sensor's depth image offset."""
    lo, hi = depth_view_distance_m(v, wanted)
    for attempt in range(max_attempts):
        operator.place_board_for_depth(s, v, wanted, attempt)
        fr = grab(dev, ("depth", "rgb_bayer"))
        rgb = _demosaic(fr["rgb_bayer"].data)
        corners = find_board_corners(rgb, pattern)
        share = None if corners is None else board_depth_share(fr["depth"].data, corners, offset_px)
        if share is not None and share >= DEPTH_VIEW_MIN_SHARE:
            _add(w, s, fr, view_id, lamps=False, device=dev, rgb=rgb)
            notify(progress, s, v + 1, wanted, "depth view accepted")
            return
        why = (f"no {pattern[0]}×{pattern[1]} board in the colour image" if share is None else
               f"depth on only {share:.0%} of the board (at least {DEPTH_VIEW_MIN_SHARE:.0%} wanted): is the "
               f"projector uncovered, the board {lo:.1f}–{hi:.1f} m away and facing the sensor?")
        operator.tell(f"{s}: depth view {v + 1} not accepted: {why}")
    raise BoardNotFoundError(f"{s}: depth view {v + 1}: not accepted in {max_attempts} tries (board in the colour "
                         f"image with depth over it); is the projector uncovered, the board whole in view, "
                         f"{lo:.1f}–{hi:.1f} m away?")


def capture_network(devices: Mapping[str, Device], rig: Rig, out, pairs, per_pair: int | None, operator: Operator, *,
                    board: Checkerboard = PAPER_BOARD, max_attempts: int = 5, overwrite: bool = False,
                    source: str = "kinect", settle_frames: int = SETTLE_FRAMES,
                    progress: ProgressCallback | None = None, placements: Mapping | None = None) -> Path:
    """Board placements in every pair's overlap (§4.3), both projectors on: per placement (a
    ``view``), each sensor's projector-on IR, raw depth and colour. A placement is kept only
    when both sensors find the board in their colour images. ``progress``: a
    :class:`calib.progress.Progress` (stage the pair, ``K0-K1``) per placement kept.

    ``placements`` (pair → list of :class:`planner.placements.BoardPlacement`, a plan's
    ``board_placements``): the board is asked for at each of a pair's placements in turn
    (:meth:`Operator.place_board_at`), the first ``per_pair`` of them when ``per_pair`` is given
    (every one when it is None); ``pairs`` then defaults to the plan's pairs.

    Raises
    ------
    KinectnetError, CaptureInterrupted
        As :func:`capture_internal`.
    """
    planned = {tuple(k): list(v) for k, v in placements.items()} if placements is not None else None
    pairs = [tuple(p) for p in (pairs if pairs is not None else planned or ())]
    if planned is not None:
        missing = [p for p in pairs if p not in planned]
        if missing:
            raise ArgumentError(f"pairs {missing}: no planned placements (the plan has them for "
                                 f"{list(planned)})")
    elif per_pair is None:
        raise ArgumentError("capture network: expected placements per pair (per_pair) or planned placements")
    _check_devices(devices, {s for p in pairs for s in p})
    pattern = (board.squares[0] - 1, board.squares[1] - 1)
    scene = {"kind": "network", "squares": list(board.squares), "square_size_m": board.square_size_m,
             "pairs": [list(p) for p in pairs]}
    view = 0
    with _Session(out, rig, scene, overwrite, source, devices) as w:
        for a, b in pairs:
            todo = planned[(a, b)][:per_pair] if planned is not None else [None] * per_pair
            for k, where in enumerate(todo):
                for attempt in range(max_attempts):
                    if where is None:
                        operator.place_board((a, b), k, len(todo), attempt)
                    else:
                        operator.place_board_at((a, b), where, k, len(todo), attempt)
                    # both projectors on while each captures: the paper's placements, as rendered
                    try:
                        _start_together(devices, (a, b), settle_frames)
                        fr = {s: grab(devices[s], ("depth", "ir", "rgb_bayer")) for s in (a, b)}
                    finally:
                        _stop_depth(devices, (a, b))
                    rgb = {s: _demosaic(fr[s]["rgb_bayer"].data) for s in (a, b)}   # checked, then written
                    found = find_placement_corners([rgb[a], rgb[b]], pattern)
                    seen = [s for s, c in zip((a, b), found) if c is not None]
                    if len(seen) == 2:
                        for s in (a, b):
                            _add(w, s, fr[s], view, lamps=False, device=devices[s], rgb=rgb[s])
                        view += 1
                        notify(progress, f"{a}-{b}", k + 1, len(todo), "placement kept")
                        break
                    operator.tell(f"({a}, {b}) placement {k + 1}: the board is not seen by "
                                  f"{' and '.join(s for s in (a, b) if s not in seen)}")
                else:
                    raise BoardNotFoundError(f"pair ({a}, {b}): placement {k + 1}: no board both sensors see in "
                                         f"{max_attempts} tries")
    return Path(out)


def capture_scan(devices: Mapping[str, Device], rig: Rig, out, slots, operator: Operator, *,
                 streams=("depth", "rgb_bayer"), settle_s: float = 0.0, settle_frames: int = SETTLE_FRAMES,
                 overwrite: bool = False,
                 source: str = "kinect", scene: dict | None = None, progress: ProgressCallback | None = None) -> Path:
    """The scene captured slot by slot (§4.4): the devices of a slot started together, a frame
    of each of ``streams`` from each, stopped, then the next slot.

    Parameters
    ----------
    slots : sequence of sequence of str
        From :func:`kinectnet.acquisition.time_slots` (or the interference slots).
    settle_s : float
        Wait after starting a slot's devices.
    settle_frames : int
        Depth frames dropped per device once the slot's devices all run (:data:`SETTLE_FRAMES`).
    progress : ProgressCallback, optional
        A :class:`calib.progress.Progress` (stage ``slot <i>``, the slot's sensors) per slot.

    Raises
    ------
    CaptureInterrupted
        As :func:`capture_internal`.
    """
    slots = [list(s) for s in slots]
    _check_devices(devices, {s for slot in slots for s in slot})
    operator.clear_bay("the scan")
    with _Session(out, rig, dict(scene or {"kind": "scan"}, slots=slots), overwrite, source, devices) as w:
        for i, slot in enumerate(slots):
            try:
                _start_together(devices, slot, settle_frames)   # the whole slot's projectors on together
                if settle_s:
                    time.sleep(settle_s)
                for s in slot:
                    _add(w, s, grab(devices[s], streams), 0, lamps=False, device=devices[s])
            finally:
                _stop_depth(devices, slot)
            notify(progress, f"slot {i + 1}", i + 1, len(slots), ", ".join(slot))
    return Path(out)


#: Depth frames per sensor of the empty bay (each frame's noise lets other floor pixels through;
#: the experiment's full run takes as many).
FLOOR_FRAMES = 8
#: ``frames.yaml``'s scene kind of a floor capture: what ``kinectnet fuse --floor`` expects.
EMPTY_BAY = "empty bay"


def capture_floor(devices: Mapping[str, Device], rig: Rig, out, frames: int, operator: Operator, *,
                  sensors=None, settle_frames: int = SETTLE_FRAMES, overwrite: bool = False,
                  source: str = "kinect", progress: ProgressCallback | None = None) -> Path:
    """The empty bay's floor: ``frames`` depth frames of each sensor, one sensor at a time.

    A sensor alone sees only its own dots, so nothing is lost to interference; the floor is
    fitted to these frames with the calibrated rig when a scan is fused (``kinectnet fuse
    --floor``), and holds until a sensor moves.

    Parameters
    ----------
    devices : mapping sensor → Device
    rig : Rig
        Written as the folder's ``rig.yaml`` (names and serials: the fusion checks them
        against the calibrated rig).
    frames : int
        Depth frames per sensor (:data:`FLOOR_FRAMES`).
    operator : Operator
        Asked once to clear the bay.
    sensors : sequence of str, optional
        Default: every sensor of the rig.
    settle_frames : int
        Depth frames dropped after each sensor starts (:data:`SETTLE_FRAMES`).
    progress : ProgressCallback, optional
        A :class:`calib.progress.Progress` (stage the sensor) per depth frame kept.

    Raises
    ------
    CaptureInterrupted
        As :func:`capture_internal`: a device failed; the frames before it are saved.
    """
    sensors = list(sensors or rig.names)
    _check_devices(devices, sensors)
    operator.clear_bay("the empty bay's floor (no vehicle, no people, nothing on the floor)")
    with _Session(out, rig, {"kind": EMPTY_BAY, "frames_per_sensor": frames}, overwrite, source, devices) as w:
        for s in sensors:
            try:
                _start_together(devices, (s,), settle_frames)
                for k in range(frames):
                    _add(w, s, {"depth": devices[s].read_frame("depth")}, k, lamps=False, device=devices[s])
                    notify(progress, s, k + 1, frames, "depth frame")
            finally:
                _stop_depth(devices, (s,))
    return Path(out)
