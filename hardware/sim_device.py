"""A simulated Kinect: one sensor of a rig, rendered by ``sim/``, behind the :class:`~hardware.device.Device`
interface, so that every pipeline command runs against simulated and real devices alike.

What it renders, per stream (:data:`hardware.device.STREAMS`):

``depth``
    The raw 11-bit depth the sensor outputs, with its (5, 4) px offset, exactly as
    ``sim.renderer.KinectRenderer.render(..., ("depth",), seed=frame_seed)`` makes it: the device
    adds nothing. With the projector covered the chip sees no pattern of its own: every pixel
    is 2047 (what it might correlate in other units' dots then is not modelled).
``ir``
    The 10-bit IR image, 488 rows as on the wire: lit by the dot pattern with the projector
    uncovered (the renderer's ``ir_projector``), by the lamps and the room only with it covered
    (``ir_lamps``). **The 488 rows:** rows 0–479 are the IR camera model's 640 × 480 pixel grid
    (the one the rig's intrinsics, the depth offset and every ``calib`` routine use); rows
    480–487 are 8 more rows of the same lens below it, rendered with the same intrinsics and
    distortion on a 488-row sensor. They hold real image content (not a fill that would look
    like dark pixels), so ``frame.data[:480]`` is what ``calib`` wants, and a calibration run on
    all 488 rows finds the same fx, fy, cx, cy. Which 8 rows a real Kinect adds (top, bottom or
    split) is not documented; this is the simulator's choice.
``rgb_bayer``
    The renderer's GRBG Bayer mosaic, 8-bit.

Operator state, as on the real rig for internal calibration (paper §3.1.1): the Kinect 1414 has
no projector switch, so the operator covers its window (:meth:`SimulatedDevice.cover_projector`)
and lights lamps beside the sensor (:meth:`SimulatedDevice.set_lamps`). Frames carry the flags.

Time. The device has its own clock, simulated and deterministic: frames of every running stream
fall on one grid of ``1/fps`` s (a real Kinect's depth and video frames of one instant carry
timestamps within ~2 ms of each other); a stream started at simulated time *t* delivers its
first frame at the next grid instant after *t*, and one more per instant after that, each read
moving the clock on to that frame's instant. Frames are rendered when read (or ahead of the
read, below): however long a render takes on the host, the simulated clock advances by exactly
one frame period, and no frame is dropped. :meth:`SimulatedDevice.advance` lets simulated time
pass without reading (an operator moving a board): the frames that fall in the gap are skipped,
as a host that does not read loses them. ``Frame.timestamp`` is the clock in ticks of 60 MHz (libfreenect's
documented rate: 2,000,000 ticks per frame at 30 fps), as an unsigned 32-bit counter that wraps
every 71.6 s, starting at a per-device value drawn from the seed (a real counter starts at
power-up: two devices' counters never agree). ``Frame.host_time_s`` is ``time.monotonic()``
when the frame was ready.

Seeds. Frame *k* of the *r*-th run (start) of a stream is rendered with the seed
:meth:`SimulatedDevice.frame_seed` (stream, k, r), drawn from (device seed, stream, r, k) by a
``numpy.random.SeedSequence``: the same device and seed give the same frames bit for bit, every
frame of a run has its own noise, and a stream stopped and started again does not repeat the
noise of its earlier run. :func:`simulated_rig_devices` gives each sensor its own device seed.

Frames made ahead. A real Kinect streams 30 frames a second whatever its host does; a render of
one frame takes longer than a frame period on two cores (docs/speed.md). While a stream's reads
find the device as the reads before them left it — the same scene object, lamps, pose (tilt),
projector window and other projectors, :data:`STEADY_READS` reads in a row: a sensor streaming a
scene that stands still, as the floor's empty bay — the next ``frames_ahead`` frames are rendered
on other threads (:func:`calib.parallel.ahead`) while the reader waits for or handles the one it
has: two frames in flight. A read takes a frame made ahead only where everything it was rendered
from is what the read finds (:meth:`SimulatedDevice._render_inputs`), and renders afresh otherwise
(an operator moved the board, covered the projector): the frames are the same bit for bit with
or without, in any order of reads (``tests/hardware/test_sim_device.py``). A stream read a few
frames per change (a board moved before every view or placement) renders nothing ahead, and an
emulated Kinect on the wall clock has its source render on reading (``hardware.usb_emulator``).

Tilt. :meth:`~hardware.device.Device.set_tilt` turns the sensor about its IR camera's x axis (through
the camera's centre) by that angle relative to its rig pose, positive up (the optical axis turns
towards −y, as a Kinect tilted up by its motor): renders and the accelerometer follow. The rig
then no longer describes where the sensor looks: its calibration does not hold until the tilt is
set back to 0. (A real Kinect's motor tilts about a pivot in its base, relative to the horizon
as its accelerometer measures it, in 0.5° steps; on a level rig such as the paper's, "relative to
the rig pose" and "relative to the horizon" agree.)
"""
from __future__ import annotations

import hashlib
import math
import time
from dataclasses import replace

import numpy as np

from calib.cpu_dispatch import thread_limit
from calib.kinect import RAW_INVALID
from calib.parallel import ahead
from calib.rig import Rig
from calib.transforms import R_from_axis_angle, make_T
from hardware.device import COUNTS_PER_G, STREAMS, AccelReading, Device, DeviceInfo, Frame
from hardware.errors import DeviceDisconnected, DeviceError, NoDeviceError, StreamError
from scenes.scene import Scene, lamps_beside
from sim.seeds import derive_seed

__all__ = ["SimulatedDevice", "default_frames_ahead", "simulated_rig_devices", "sim_serial", "CLOCK_HZ", "IR_WIRE_ROWS",
           "ACCEL_NOISE_SIGMA_COUNTS", "ACCEL_NOISE_MAX_COUNTS", "PACKETS_PER_FRAME", "STEADY_READS"]

#: The Kinect's frame timestamps count ticks of this clock (Hz), in an unsigned 32-bit counter.
CLOCK_HZ = 60_000_000
#: Rows of the IR stream on the wire at 640 wide (the IR camera model has 480).
IR_WIRE_ROWS = STREAMS["ir"].shape[0]
#: Accelerometer noise: normal with this σ (counts), rounded, clipped to ±ACCEL_NOISE_MAX_COUNTS —
#: the last-digit jitter of a KXSD9 at rest.
ACCEL_NOISE_SIGMA_COUNTS = 0.7
ACCEL_NOISE_MAX_COUNTS = 2
#: Reads in a row that find the device unchanged (this one counted) before a stream's next frames
#: are rendered ahead: a reader that has read this many is streaming. Fewer are what a capture
#: reads per view or placement (two settling frames and the one kept,
#: ``kinectnet.rig_capture.SETTLE_FRAMES``), where a frame made ahead would be rendered for
#: nothing: the board moves or the stream stops after it.
STEADY_READS = 4
#: Isochronous packets per frame at 640 wide (the project's Kinect v1 USB notes, §3), for the
#: device's counters: the simulated device never loses one.
PACKETS_PER_FRAME = {"depth": 242, "ir": 205, "rgb_bayer": 162}

# Fixed indices of the streams and of the accelerometer in the seed sequences (do not reorder:
# they fix every frame's noise).
_STREAM_INDEX = {"depth": 0, "ir": 1, "rgb_bayer": 2}
_ACCEL_INDEX = 3
_CLOCK_INDEX = 4


def sim_serial(sensor: str) -> str:
    """A stable fake serial for a simulated sensor: ``"SIM"`` + 13 upper-case hex digits of a
    hash of its name, 16 characters like a real Kinect's (``"A00366A08793039A"``)."""
    return "SIM" + hashlib.sha1(sensor.encode("utf-8")).hexdigest()[:13].upper()


def _gravity_counts(T_world_ir: np.ndarray) -> np.ndarray:
    """(3,) float: what a resting accelerometer along the IR camera's axes reads, in counts
    (819 per g): the direction of gravity (world −z) in the IR frame, times 1 g."""
    return COUNTS_PER_G * (np.asarray(T_world_ir, dtype=np.float64)[:3, :3].T @ np.array([0.0, 0.0, -1.0]))


class SimulatedDevice(Device):
    """One sensor of a rig, rendered by ``sim/``, behind the Device interface.

    Parameters
    ----------
    rig : calib.rig.Rig
        The true rig: the sensor's Kinect model and its pose in the world
        (``rig.T_world_sensor``) are what the frames are rendered with.
    sensor : str
        The sensor's name in the rig.
    scene : scenes.scene.Scene
        What stands in front of it (replace it between frames with :meth:`set_scene`).
    serial : str, optional
        Default: the rig sensor's ``serial`` where the rig has one (so a rig file mapping serials
        to names works with simulated devices), else :func:`sim_serial` of the sensor's name.
    seed : int
        Non-negative; seeds every frame's noise, the accelerometer's and the clock's start.
    settings : sim.renderer.RenderSettings, optional
        For the renderer made here (ignored when ``renderer`` is given).
    renderer : sim.renderer.KinectRenderer, optional
        A renderer of this sensor's model to reuse (e.g. from
        ``kinectnet.scan_capture.scan_renderers``): it keeps its correlation reference.
    fps : float
        Frame rate of the simulated clock (Hz); the Kinect's is 30.
    accel_bias_counts : (3,) float
        A constant offset the accelerometer adds to its readings (counts along x, y, z).
    frames_ahead : int, optional
        Frames of a steady stream rendered ahead of its reads (see the module docstring); 0
        renders each frame when it is read. Default :func:`default_frames_ahead`.

    Attributes
    ----------
    renderer : sim.renderer.KinectRenderer
        The one renderer every frame of this device is made with.
    scene : scenes.scene.Scene
    projector_covered : bool
        The operator covered the projector's window (default False).
    lamps : bool or None
        None (default): the scene's own lamps, as given. True: lamps lit — the scene's own if
        it has any, else two beside the sensor (``scenes.scene.lamps_beside`` of its rig pose:
        they stand on the floor, they do not tilt with it). False: no lamps.
    tilt_deg : float
        The motor's tilt relative to the rig pose (degrees, positive up).
    led : str
        The LED's state (``hardware.device.LED_STATES``); ``blink_green`` until set, as a
        Kinect that no driver has set.
    time_s : float
        The simulated clock (s since the device was made).
    made_ahead : dict str → int
        Per stream, the frames read that had been rendered ahead.
    dropped_ahead : dict str → int
        Per stream, the frames rendered ahead and not read (what they were rendered from had
        changed by the read, or the stream stopped).

    Raises
    ------
    hardware.errors.NoDeviceError
        ``sensor`` is not a sensor of the rig (the message lists the rig's sensors).
    hardware.errors.DeviceError
        Another argument is not what is expected (the message says which and why).
    """

    def __init__(self, rig: Rig, sensor: str, scene: Scene, *, serial: str | None = None, seed: int = 0,
                 settings=None, renderer=None, fps: float = 30.0, accel_bias_counts=(0.0, 0.0, 0.0),
                 frames_ahead: int | None = None):
        if not isinstance(rig, Rig):
            raise DeviceError(f"simulated device: expected a calib.rig.Rig, found {type(rig).__name__}")
        if sensor not in rig.names:
            raise NoDeviceError(f"no simulated Kinect for sensor {sensor!r}: rig '{rig.name}' has the sensors "
                                f"{rig.names}")
        where = f"simulated Kinect of sensor {sensor} (rig '{rig.name}')"
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise DeviceError(f"{where}: seed must be a non-negative integer, found {seed!r}")
        if not (isinstance(fps, (int, float, np.number)) and np.isfinite(fps) and fps > 0):
            raise DeviceError(f"{where}: fps must be a positive number of frames per second, found {fps!r}")
        bias = np.asarray(accel_bias_counts, dtype=np.float64)
        if bias.shape != (3,) or not np.all(np.isfinite(bias)):
            raise DeviceError(f"{where}: accel_bias_counts must be 3 finite numbers (counts along x, y, z), "
                              f"found {accel_bias_counts!r}")
        if frames_ahead is None:
            frames_ahead = default_frames_ahead()
        if isinstance(frames_ahead, bool) or not isinstance(frames_ahead, (int, np.integer)) or frames_ahead < 0:
            raise DeviceError(f"{where}: frames_ahead must be a non-negative integer (frames of a steady stream "
                              f"rendered before they are read), found {frames_ahead!r}")
        if serial is None:
            serial = rig.sensor(sensor).serial or sim_serial(sensor)
        if not isinstance(serial, str) or not serial:
            raise DeviceError(f"{where}: serial must be a non-empty string, found {serial!r}")
        super().__init__(DeviceInfo(serial=serial, model="simulated", backend="sim"), sensor=sensor)
        from sim.renderer import KinectRenderer, RenderSettings
        if renderer is None:
            renderer = KinectRenderer(rig.kinect(sensor), settings if settings is not None else RenderSettings(),
                                      name=sensor)
        elif not isinstance(renderer, KinectRenderer):
            raise DeviceError(f"{where}: renderer must be a sim.renderer.KinectRenderer, found "
                              f"{type(renderer).__name__}")
        self.rig = rig
        self.seed = int(seed)
        self.fps = float(fps)
        self.accel_bias_counts = bias
        self.renderer = renderer
        self._ir_renderer = None          # the 488-row IR renderer, made on the first IR frame
        self.scene = self._check_scene(scene)
        self.projector_covered = False
        self.lamps: bool | None = None
        self.tilt_deg = 0.0
        self.led = "blink_green"
        self.time_s = 0.0
        self._lit: tuple | None = None    # (scene, lamps state, the scene rendered) for Mitsuba's cache
        self._others: list = []
        self._other_renderers: dict = {}
        self._unplugged = False
        self._clock_offset = derive_seed(self.seed, _CLOCK_INDEX)
        self._accel_reads = 0
        self._runs = {s: 0 for s in STREAMS}      # how many times each stream was started
        self._next_tick = {s: 0 for s in STREAMS}  # grid index of each running stream's next frame
        self.frames_ahead = int(frames_ahead)
        # per stream: the inputs its last read rendered from, and the frames rendered ahead
        # {sequence: (inputs, Future)}
        self._last_inputs: dict = {s: None for s in STREAMS}
        self._steady_reads = {s: 0 for s in STREAMS}      # reads in a row that found the same inputs
        self._ahead: dict = {s: {} for s in STREAMS}
        self.made_ahead = {s: 0 for s in STREAMS}
        self.dropped_ahead = {s: 0 for s in STREAMS}

    # -- configuration --------------------------------------------------------------------
    def _check_scene(self, scene) -> Scene:
        if not isinstance(scene, Scene):
            raise DeviceError(f"{self._name()}: expected a scenes.scene.Scene, found {type(scene).__name__}")
        return scene

    def set_scene(self, scene: Scene) -> None:
        """What stands in front of the sensor from the next frame on (a board the operator
        moved, a vehicle driven in)."""
        self.scene = self._check_scene(scene)

    def cover_projector(self, covered: bool = True) -> None:
        """The operator covers (True) or uncovers (False) the projector's window: covered, the
        IR stream shows no dots and depth has no data."""
        self.projector_covered = bool(covered)

    def set_lamps(self, on: bool | None) -> None:
        """The operator lights (True) or puts out (False) the lamps; None: the scene's own
        lamps, as given (see the class's ``lamps`` attribute)."""
        self.lamps = None if on is None else bool(on)

    def set_other_projectors(self, others) -> None:
        """Other projectors that light the scene during this device's depth and IR frames
        (interference).

        Parameters
        ----------
        others : sequence
            Each one of: a rig sensor's name (its projector at its rig pose, on),
            a :class:`SimulatedDevice` (its projector at its current pose, tilt included, lit
            while it runs depth or IR with its projector uncovered — decided at each frame),
            or a ``sim.kernels.Projector``.

        Raises
        ------
        hardware.errors.DeviceError
            A name that is not one of the rig's other sensors, or an object of another kind.
        """
        from sim.kernels import Projector
        out = []
        for o in others:
            if isinstance(o, str):
                if o == self.sensor:
                    raise DeviceError(f"{self._name()}: other projector {o!r} is this sensor's own (it lights "
                                      f"its frames whenever its projector is uncovered)")
                if o not in self.rig.names:
                    raise DeviceError(f"{self._name()}: other projector {o!r} is not a sensor of rig "
                                      f"'{self.rig.name}'; its sensors are {self.rig.names}")
            elif isinstance(o, SimulatedDevice):
                if o is self:
                    raise DeviceError(f"{self._name()}: a device cannot be its own other projector")
            elif not isinstance(o, Projector):
                raise DeviceError(f"{self._name()}: other projector {o!r}: expected a rig sensor's name, a "
                                  f"SimulatedDevice or a sim.kernels.Projector, found {type(o).__name__}")
            out.append(o)
        self._others = out

    def unplug(self) -> None:
        """Simulate the cable pulled: every later read, accelerometer reading or motor
        command raises :class:`~hardware.errors.DeviceDisconnected` (closing still works)."""
        self._unplugged = True
        for stream, pending in self._ahead.items():
            self._drop(stream, dict(pending))

    def advance(self, seconds: float) -> None:
        """Let ``seconds`` of simulated time pass without reading frames; frames of running
        streams that fall in the gap are skipped (they are not delivered, so sequence numbers
        do not count them; timestamps jump)."""
        try:
            dt = float(seconds)
        except (TypeError, ValueError):
            dt = float("nan")
        if not (np.isfinite(dt) and dt >= 0):
            raise DeviceError(f"{self._name()}: advance() takes a non-negative number of seconds, "
                              f"found {seconds!r}")
        self.time_s += dt
        for s in self._running:
            self._next_tick[s] = max(self._next_tick[s], self._first_tick_after(self.time_s))

    # -- what is rendered -------------------------------------------------------------------
    @property
    def kinect(self):
        """The sensor's true model (``calib.kinect.KinectModel``): what it renders with, and
        what an emulated USB Kinect streaming it reports as its firmware's depth parameters."""
        return self.rig.kinect(self.sensor)

    @property
    def T_world_rig(self) -> np.ndarray:
        """(4, 4) the sensor's IR camera pose in the world by the rig (no tilt)."""
        return self.rig.T_world_sensor(self.sensor)

    @property
    def T_world_ir(self) -> np.ndarray:
        """(4, 4) the IR camera's true pose in the world now: the rig pose turned by the tilt
        about the camera's x axis (positive up: the optical axis turns towards −y)."""
        R = R_from_axis_angle(np.array([1.0, 0.0, 0.0]), math.radians(self.tilt_deg))
        return self.T_world_rig @ make_T(R, np.zeros(3))

    @property
    def projector_lit(self) -> bool:
        """Whether this device's projector lights the scene now: it runs with depth or IR
        (the 1414 has no switch) and its window is not covered."""
        return self._open and not self.projector_covered and bool({"depth", "ir"} & self._running)

    def projector_light(self):
        """This device's projector as a light (``sim.kernels.Projector``) at its current pose,
        or None while it is not lit (:attr:`projector_lit`)."""
        return self.renderer.projector(self.T_world_ir) if self.projector_lit else None

    def render_scene(self) -> Scene:
        """The scene as rendered now: :attr:`scene` with the lamps the operator set. The same
        object is returned until the scene or the lamps change, so Mitsuba keeps it loaded."""
        key = (self.scene, self.lamps)
        if self._lit is not None and self._lit[0] is key[0] and self._lit[1] == key[1]:
            return self._lit[2]
        s = self.scene
        if self.lamps is True and not s.lamps:
            s = s.with_lamps(lamps_beside(self.T_world_rig))
        elif self.lamps is False and s.lamps:
            s = s.with_lamps(())
        self._lit = (self.scene, self.lamps, s)
        return s

    def other_projectors(self) -> list:
        """The other projectors lighting this device's frames now (``sim.kernels.Projector``)."""
        from sim.renderer import KinectRenderer
        out = []
        for o in self._others:
            if isinstance(o, str):
                r = self._other_renderers.get(o)
                if r is None:
                    # the projector exactly as kinectnet.scan_capture makes it (same pattern, power)
                    r = self._other_renderers[o] = KinectRenderer(self.rig.kinect(o), self.renderer.settings, name=o)
                out.append(r.projector(self.rig.T_world_sensor(o)))
            elif isinstance(o, SimulatedDevice):
                p = o.projector_light()
                if p is not None:
                    out.append(p)
            else:
                out.append(o)
        return out

    def frame_seed(self, stream: str, sequence: int, run: int | None = None) -> int:
        """The render seed of frame ``sequence`` of the ``run``-th start of ``stream`` (from
        1; default: the current or last run)."""
        if stream not in STREAMS:
            raise StreamError(f"{self._name()}: unknown stream {stream!r}; expected one of {list(STREAMS)}")
        run = self._runs[stream] if run is None else int(run)
        return derive_seed(self.seed, _STREAM_INDEX[stream], run, int(sequence))

    @property
    def ir_renderer(self):
        """The renderer of the 488-row IR stream: this sensor's model with an IR camera of 488
        rows, same intrinsics and distortion (see the module docstring)."""
        if self._ir_renderer is None:
            from sim.renderer import KinectRenderer
            k = self.renderer.kinect
            ir = replace(k.ir, height=IR_WIRE_ROWS)
            self._ir_renderer = KinectRenderer(k.with_(ir=ir), self.renderer.settings, name=self.renderer.name)
        return self._ir_renderer

    def _render_inputs(self, stream: str) -> tuple:
        """Everything a frame of ``stream`` is rendered from now, but its seed: (the scene as
        rendered, T_world_ir (4, 4), the projector covered, the other projectors lighting it).
        Two frames with equal inputs (:meth:`_same_inputs`) and seeds are the same bits."""
        if stream == "ir":
            self.ir_renderer  # noqa: B018 — made here, not on the thread that renders ahead
        others = () if stream == "rgb_bayer" else tuple(self.other_projectors())
        return self.render_scene(), self.T_world_ir, self.projector_covered, others

    @staticmethod
    def _same_inputs(a: tuple, b: tuple) -> bool:
        from sim.renderer import KinectRenderer
        return (a[0] is b[0] and np.array_equal(a[1], b[1]) and a[2] == b[2]
                and KinectRenderer._projectors_key(a[3]) == KinectRenderer._projectors_key(b[3]))

    def _render(self, stream: str, seed: int, inputs: tuple | None = None) -> np.ndarray:
        """The frame of ``stream`` rendered with ``seed`` from ``inputs`` (:meth:`_render_inputs`;
        default: the device as it is now). A function of those alone: it reads nothing of the
        device that can change, so it may run on another thread."""
        # The generators are split as KinectRenderer.render splits them (first child: IR, second:
        # colour), so a depth frame equals render(..., ("depth",), seed=seed).raw_depth bit for
        # bit (tests pin it). The renderer's parts are called directly rather than render(): it
        # would also cast rays for the object truth, and raise where the sensor sees nothing,
        # where a real Kinect simply delivers a frame without data.
        scene, T, covered, others = self._render_inputs(stream) if inputs is None else inputs
        rng_ir, rng_rgb = np.random.default_rng(seed).spawn(2)
        if stream == "rgb_bayer":
            bayer, _ = self.renderer.render_rgb(scene, T, rng_rgb)
            return bayer
        nir = self.renderer.mitsuba_scene(scene, "nir")   # one Mitsuba scene for both renderers
        if stream == "depth":
            if covered:
                return np.full(STREAMS["depth"].shape, RAW_INVALID, dtype=np.uint16)
            ir, _ = self.renderer.render_ir(scene, T, True, list(others), rng_ir, nir)
            return self.renderer.render_depth(ir)
        ir, _ = self.ir_renderer.render_ir(scene, T, not covered, list(others), rng_ir, nir)
        return ir

    def _frame_data(self, stream: str, sequence: int) -> np.ndarray:
        """Frame ``sequence`` of the running ``stream``: the one rendered ahead where it was
        rendered from what the device is now, else rendered here. Where the stream is steady
        (this read and the :data:`STEADY_READS` − 1 before it found the same inputs) the next
        frames are started ahead first, so that they render while this one is waited for or
        rendered: two frames in flight."""
        inputs = self._render_inputs(stream)
        pending = self._ahead[stream]
        made = pending.pop(sequence, None)
        last, self._last_inputs[stream] = self._last_inputs[stream], inputs
        steady = last is not None and self._same_inputs(last, inputs)
        self._steady_reads[stream] = self._steady_reads[stream] + 1 if steady else 1
        if not steady:           # what is pending was started from what the device no longer is
            self._drop(stream, dict(pending))
        elif self._steady_reads[stream] >= STEADY_READS:
            for k in range(sequence + 1, sequence + 1 + self.frames_ahead):
                if k not in pending:
                    pending[k] = (inputs, ahead(self._render, stream, self.frame_seed(stream, k), inputs))
        return self._taken_or_rendered(stream, sequence, inputs, made)

    def _taken_or_rendered(self, stream: str, sequence: int, inputs: tuple, made) -> np.ndarray:
        """Frame ``sequence`` of ``stream``: ``made`` ((inputs, Future) or None), the frame
        rendered ahead for it, where it was rendered from ``inputs``, else rendered here."""
        data = None
        if made is not None and self._same_inputs(made[0], inputs):
            try:
                data = made[1].result()
                self.made_ahead[stream] += 1
            except Exception:    # noqa: BLE001 — rendered again here, where its error is the reader's
                data = None
        elif made is not None:
            self._drop(stream, {sequence: made})
        if data is None:
            data = self._render(stream, self.frame_seed(stream, sequence), inputs)
        return data

    def _drop(self, stream: str, pending: dict) -> None:
        """Forget frames rendered ahead (``pending``, {sequence: (inputs, Future)}): those not yet
        started are not rendered."""
        for k, (_, fut) in pending.items():
            self._ahead[stream].pop(k, None)
            fut.cancel()
            self.dropped_ahead[stream] += 1

    # -- time -----------------------------------------------------------------------------
    def _first_tick_after(self, t: float) -> int:
        """Index of the first frame instant strictly after simulated time ``t``."""
        return int(math.floor(t * self.fps + 1e-9)) + 1

    def _timestamp(self, t: float) -> int:
        return (self._clock_offset + int(round(t * CLOCK_HZ))) % (1 << 32)

    # -- the Device interface ---------------------------------------------------------------
    def _check_plugged(self) -> None:
        if self._unplugged:
            raise DeviceDisconnected(f"{self._name()}: the device went away (simulated unplug); plug it in "
                                     f"again by making a new device")

    def _open_device(self) -> None:
        self._check_plugged()

    def _close_device(self) -> None:
        pass

    def _start(self, stream: str) -> None:
        self._check_plugged()
        self._runs[stream] += 1
        self._next_tick[stream] = self._first_tick_after(self.time_s)
        self._last_inputs[stream] = None
        self._steady_reads[stream] = 0

    def _stop(self, stream: str) -> None:
        self._drop(stream, dict(self._ahead[stream]))
        self._last_inputs[stream] = None

    def _read_frame(self, stream: str, timeout_s: float) -> Frame:
        # timeout_s has nothing to wait for: a simulated frame is ready when it is rendered
        self._check_plugged()
        tick = self._next_tick[stream]
        t = tick / self.fps
        sequence = self.counters[stream].frames
        seed = self.frame_seed(stream, sequence)
        data = self._frame_data(stream, sequence)
        self._next_tick[stream] = tick + 1
        self.time_s = max(self.time_s, t)
        c = self.counters[stream]
        c.frames += 1
        c.packets += PACKETS_PER_FRAME[stream]
        lamps = bool(self.render_scene().lamps)
        projector = None if stream == "rgb_bayer" else not self.projector_covered
        accel = self._reading(derive_seed(seed, _ACCEL_INDEX))
        return Frame(stream=stream, data=data, timestamp=self._timestamp(t), host_time_s=time.monotonic(),
                     sequence=sequence, serial=self.serial, sensor=self.sensor, projector=projector,
                     projector_covered=self.projector_covered, lamps=lamps, accel=accel)

    def _reading(self, noise_seed: int) -> AccelReading:
        rng = np.random.default_rng(noise_seed)
        noise = np.clip(np.rint(rng.normal(0.0, ACCEL_NOISE_SIGMA_COUNTS, 3)),
                        -ACCEL_NOISE_MAX_COUNTS, ACCEL_NOISE_MAX_COUNTS)
        counts = np.rint(_gravity_counts(self.T_world_ir) + self.accel_bias_counts + noise).astype(np.int64)
        return AccelReading(counts=counts, tilt_deg=float(self.tilt_deg), motor_status="stopped")

    def _accelerometer(self) -> AccelReading:
        self._check_plugged()
        self._accel_reads += 1
        return self._reading(derive_seed(self.seed, _ACCEL_INDEX, self._accel_reads))

    def _set_tilt(self, degrees: float) -> None:
        # the motor is modelled as reaching the angle at once ("stopped" right after)
        self._check_plugged()
        self.tilt_deg = float(degrees)

    def _set_led(self, state: str) -> None:
        self._check_plugged()
        self.led = state


def default_frames_ahead() -> int:
    """Frames of a steady stream a :class:`SimulatedDevice` renders ahead of its reads: 1, or 0
    where ``KINECTNET_THREADS=1`` asks for one thread (nothing is then rendered beside the
    reader)."""
    return 0 if thread_limit() == 1 else 1


def simulated_rig_devices(rig: Rig, scene: Scene, seed: int = 0, *, settings=None,
                          renderers: dict | None = None, fps: float = 30.0,
                          frames_ahead: int | None = None) -> dict[str, SimulatedDevice]:
    """One :class:`SimulatedDevice` per sensor of the rig, in rig order, all in one scene.

    Parameters
    ----------
    rig : calib.rig.Rig
    scene : scenes.scene.Scene
    seed : int
        The run's seed (non-negative); each sensor's device seed is drawn from it and the
        sensor's index in the rig, so one sensor's frames do not change when others are added
        after it.
    settings : sim.renderer.RenderSettings, optional
    renderers : dict str → sim.renderer.KinectRenderer, optional
        Renderers to reuse (``kinectnet.scan_capture.scan_renderers``); sensors without one get
        their own.
    fps : float
    frames_ahead : int, optional
        Each device's :class:`SimulatedDevice` ``frames_ahead``.

    Returns
    -------
    dict str → SimulatedDevice
        Unopened; their projectors do not light each other's frames until
        :meth:`SimulatedDevice.set_other_projectors` says so.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise DeviceError(f"simulated rig '{getattr(rig, 'name', rig)}': seed must be a non-negative integer, "
                          f"found {seed!r}")
    renderers = renderers or {}
    return {n: SimulatedDevice(rig, n, scene, seed=derive_seed(seed, i), settings=settings, renderer=renderers.get(n),
                               fps=fps, frames_ahead=frames_ahead)
            for i, n in enumerate(rig.names)}
