"""The simulated Kinect behind the Device interface: streams, operator state, timing, seeds,
accelerometer and motor, errors. Renders cost ~0.2–1 s each, so the module shares one renderer
(and its correlation reference) and renders few frames."""
import cv2
import numpy as np
import pytest

from calib.kinect import RAW_INVALID
from hardware.device import COUNTS_PER_G, STREAMS
from hardware.errors import DeviceDisconnected, DeviceError, NoDeviceError, StreamError
from hardware.sim_device import (ACCEL_NOISE_MAX_COUNTS, CLOCK_HZ, IR_WIRE_ROWS, STEADY_READS, SimulatedDevice,
                                 default_frames_ahead, sim_serial, simulated_rig_devices)
from scenes.paper_rig import paper_rig
from scenes.vehicles import CAR, scan_scene
from sim.renderer import KinectRenderer
from tests import seeds

SENSOR = "K1"            # level, 2.2 m from the car's side
SEED = seeds.seed(3)
# A level sensor reads 1 g along +y: rounding plus the noise bound.
LEVEL_TOL_COUNTS = ACCEL_NOISE_MAX_COUNTS + 1
TILT_TOL_DEG = 0.5
# 3×3 median residual, relative to the image mean: the dot pattern is made of isolated bright
# dots the median removes (measured ≈ 0.19 on the car, the projector's glow under the dots
# included; 0.35 without it); lamp light is smooth, only noise is left (measured ≈ 0.04).
DOTS_MIN_MEDIAN_RESIDUAL = 0.12
NO_DOTS_MAX_MEDIAN_RESIDUAL = 0.08
# The device's lamp-lit IR (rows 0–479) against the renderer's 480-row ir_lamps of the same scene
# and seed: their noise draws differ (488 rows drawn), so compare 7×7 box means, relative to
# the image mean (measured ≈ 1.0 %: noise and an auto exposure metered on 8 more rows; one row
# of misalignment gives ≈ 3.5 %).
IR_ROWS_MATCH_TOL = 0.02
# K0's projector on during K1's depth frame (neighbours on the car's side): K1 loses some of its
# depth where the patterns overlap (measured ≈ 4.6 %).
INTERFERENCE_MIN_LOST = 0.01


@pytest.fixture(scope="module")
def world():
    rig = paper_rig()
    scene = scan_scene(CAR)
    renderer = KinectRenderer(rig.kinect(SENSOR), name=SENSOR)
    return rig, scene, renderer


def make(world, **kw):
    rig, scene, renderer = world
    kw.setdefault("seed", SEED)
    return SimulatedDevice(rig, SENSOR, scene, renderer=renderer, **kw)


@pytest.fixture(scope="module")
def frames(world):
    """One device's frames: two depth, IR with the dots, IR covered with lamps, depth covered,
    colour."""
    d = make(world)
    out = {}
    with d:
        d.start("depth")
        out["depth"] = [d.read_frame("depth"), d.read_frame("depth")]
        d.start("ir")
        out["ir"] = d.read_frame("ir")
        d.stop("ir")
        d.cover_projector(True)
        d.set_lamps(True)
        d.start("ir")
        out["ir_lamps"] = d.read_frame("ir")
        out["depth_covered"] = d.read_frame("depth")
        out["lamp_scene"] = d.render_scene()
        out["ir_lamps_seed"] = d.frame_seed("ir", 0)
        d.stop("ir")
        d.stop("depth")
        d.cover_projector(False)
        d.set_lamps(None)
        d.start("rgb_bayer")
        out["rgb"] = d.read_frame("rgb_bayer")
        out["seeds"] = {s: d.frame_seed(s, 0, run=1) for s in STREAMS}
    return d, out


def test_frames_have_the_streams_shapes_dtypes_and_ranges(frames):
    _, f = frames
    for key, stream in (("ir", "ir"), ("ir_lamps", "ir"), ("rgb", "rgb_bayer"), ("depth_covered", "depth")):
        spec = STREAMS[stream]
        assert f[key].stream == stream
        assert f[key].data.shape == spec.shape and f[key].data.dtype == spec.dtype, key
        assert int(f[key].data.max()) <= spec.max_value, key
    depth = f["depth"][0].data
    assert depth.shape == (480, 640) and depth.dtype == np.uint16 and int(depth.max()) <= RAW_INVALID
    valid = depth != RAW_INVALID
    # the car's side fills much of the view, the sky above it gives nothing
    assert 0.2 < valid.mean() < 0.95, f"{valid.mean():.1%} of depth pixels valid"
    assert f["ir"].data.shape[0] == IR_WIRE_ROWS == 488
    # the 8 wire rows below the camera model's 480 are image, not a fill: the floor, lit
    assert f["ir_lamps"].data[480:].mean() > 10
    assert 20 < f["rgb"].data.mean() < 235


def test_depth_is_the_renderers_depth_bit_for_bit(frames, world):
    d, f = frames
    _, scene, renderer = world
    r = renderer.render(scene, d.T_world_rig, ("depth",), seed=f["seeds"]["depth"])
    np.testing.assert_array_equal(f["depth"][0].data, r.raw_depth)


def test_colour_is_the_renderers_bayer_bit_for_bit(frames, world):
    d, f = frames
    _, scene, renderer = world
    r = renderer.render(scene, d.T_world_rig, ("rgb",), seed=f["seeds"]["rgb_bayer"])
    np.testing.assert_array_equal(f["rgb"].data, r.bayer)


def test_each_frame_has_its_own_noise(frames):
    _, f = frames
    a, b = (x.data for x in f["depth"])
    both = (a != RAW_INVALID) & (b != RAW_INVALID)
    assert (a[both] != b[both]).mean() > 0.01
    assert len(set(f["seeds"].values())) == 3


def test_same_seed_same_frames_other_seed_other_noise(frames, world):
    _, f = frames
    seen = {}
    for seed in (SEED, SEED + 1):
        with make(world, seed=seed) as d:
            d.start("ir")
            seen[seed] = d.read_frame("ir").data
    np.testing.assert_array_equal(seen[SEED], f["ir"].data)
    diff = seen[SEED + 1].astype(int) - f["ir"].data
    assert (diff != 0).mean() > 0.2
    # other noise, same scene: the frames agree on average
    assert abs(seen[SEED + 1].mean() - f["ir"].data.mean()) < 0.02 * f["ir"].data.mean()


def _median_residual(img):
    x = img[:480].astype(np.float32)
    return float(np.abs(x - cv2.medianBlur(x, 3)).mean() / x.mean())


def test_uncovered_ir_has_dots_covered_with_lamps_has_none_and_no_depth(frames):
    _, f = frames
    assert _median_residual(f["ir"].data) > DOTS_MIN_MEDIAN_RESIDUAL
    assert _median_residual(f["ir_lamps"].data) < NO_DOTS_MAX_MEDIAN_RESIDUAL
    assert np.all(f["depth_covered"].data == RAW_INVALID)


def test_lamp_lit_ir_rows_are_the_camera_models_grid(frames, world):
    d, f = frames
    _, _, renderer = world
    r = renderer.render(f["lamp_scene"], d.T_world_rig, ("ir_lamps",), seed=f["ir_lamps_seed"])
    box = lambda a: cv2.blur(a.astype(np.float32), (7, 7))  # noqa: E731
    dev = box(f["ir_lamps"].data[:480])
    err = float(np.abs(dev - box(r.ir)).mean() / dev.mean())
    shifted = float(np.abs(dev[1:] - box(r.ir)[:-1]).mean() / dev.mean())
    assert err < IR_ROWS_MATCH_TOL, f"rows 0–479 differ from the renderer's by {err:.2%}"
    assert err < 0.5 * shifted, f"aligned {err:.2%}, shifted one row {shifted:.2%}"


def test_frame_flags(frames):
    d, f = frames
    for x in f["depth"] + [f["ir"]]:
        assert (x.projector, x.projector_covered, x.lamps) == (True, False, False)
    for x in (f["ir_lamps"], f["depth_covered"]):
        assert (x.projector, x.projector_covered, x.lamps) == (False, True, True)
    assert f["rgb"].projector is None and f["rgb"].projector_covered is False
    assert [x.sequence for x in f["depth"]] == [0, 1] and f["depth_covered"].sequence == 2
    assert f["ir"].sequence == 0 and f["ir_lamps"].sequence == 0
    for x in f["depth"] + [f["ir"], f["rgb"]]:
        assert x.serial == d.serial and x.sensor == SENSOR and x.accel is not None
    assert d.serial == sim_serial(SENSOR) and len(d.serial) == 16 and d.serial.startswith("SIM")
    assert d.info.backend == "sim" and d.model == "simulated"
    assert d.counters["rgb_bayer"].frames == 1


def test_timestamps_tick_at_60_MHz_on_one_frame_grid(frames):
    _, f = frames
    per_frame = CLOCK_HZ / 30
    ts = lambda x: x.timestamp  # noqa: E731
    a, b = f["depth"]
    assert (ts(b) - ts(a)) % 2 ** 32 == per_frame
    # IR, started after two depth frames, lands on the same grid, one frame later
    assert (ts(f["ir"]) - ts(b)) % 2 ** 32 == per_frame
    for x in (f["ir_lamps"], f["depth_covered"], f["rgb"]):
        assert ((ts(x) - ts(a)) % 2 ** 32) % per_frame == 0
    assert f["depth"][1].host_time_s >= f["depth"][0].host_time_s


def test_simulated_time_passes_between_reads_on_advance(world):
    with make(world) as d:
        d.start("ir")
        a = d.read_frame("ir")
        d.advance(1.0)              # the operator moves the board: 30 frames go by unread
        b = d.read_frame("ir")
    assert b.sequence == a.sequence + 1
    assert (b.timestamp - a.timestamp) % 2 ** 32 == 31 * CLOCK_HZ // 30


def test_restarting_a_stream_does_not_repeat_its_noise(world):
    d = make(world)
    assert d.frame_seed("ir", 0, run=1) != d.frame_seed("ir", 0, run=2)
    assert d.frame_seed("ir", 0, run=1) == make(world).frame_seed("ir", 0, run=1)


def test_level_accelerometer_reads_one_g_down_y(world):
    with make(world) as d:
        readings = np.array([d.accelerometer().counts for _ in range(50)])
    with make(world) as d:
        again = d.accelerometer().counts
    np.testing.assert_allclose(readings, np.tile([0, COUNTS_PER_G, 0], (50, 1)), atol=LEVEL_TOL_COUNTS)
    assert len({tuple(r) for r in readings}) > 1, "the accelerometer should carry some noise"
    np.testing.assert_array_equal(again, readings[0])   # the same seed reads the same


def test_accelerometer_bias_is_added(world):
    with make(world, accel_bias_counts=(30, -20, 10)) as d:
        c = np.mean([d.accelerometer().counts for _ in range(50)], axis=0)
    np.testing.assert_allclose(c, [30, COUNTS_PER_G - 20, 10], atol=1.0)


@pytest.mark.parametrize("tilt_deg", [15.0, -20.0])
def test_tilt_turns_the_sensor_and_the_accelerometer_follows(world, tilt_deg):
    with make(world) as d:
        d.set_tilt(tilt_deg)
        a = d.accelerometer()
        axis = d.T_world_ir[:3, 2]
    y, z = float(a.counts[1]), float(a.counts[2])
    assert np.degrees(np.arctan2(-z, y)) == pytest.approx(tilt_deg, abs=TILT_TOL_DEG)
    assert a.tilt_deg == tilt_deg and a.motor_status == "stopped"
    # positive tilt looks up: the optical axis gains +z in the world
    assert np.degrees(np.arcsin(axis[2])) == pytest.approx(tilt_deg, abs=1e-9)


def test_led_is_recorded(world):
    with make(world) as d:
        d.set_led("red")
        assert d.led == "red"
        with pytest.raises(StreamError, match="LED state"):
            d.set_led("purple")


def test_other_projectors_by_name_and_by_device_agree_and_cost_depth(world, frames):
    rig, scene, _ = world
    _, f = frames
    out = {}
    k0 = SimulatedDevice(rig, "K0", scene)
    with k0:
        k0.start("depth")      # its projector runs with depth: lit
        for key, others in (("name", ["K0"]), ("device", [k0])):
            with make(world) as d:
                d.set_other_projectors(others)
                d.start("depth")
                out[key] = d.read_frame("depth").data
    np.testing.assert_array_equal(out["name"], out["device"])
    alone = f["depth"][0].data != RAW_INVALID
    lost = (alone & (out["name"] == RAW_INVALID)).sum() / alone.sum()
    assert lost > INTERFERENCE_MIN_LOST, f"K0's projector took {lost:.2%} of K1's depth"
    k0.close()
    assert k0.projector_light() is None     # closed: no light


def _reads_through_changes(world, frames_ahead):
    """A device's frames through a session of steady runs of reads (long enough for frames to
    be rendered ahead: ``STEADY_READS``) and changes to what it renders, each change before a
    read that a frame had been started ahead for: (the frames' data, the device)."""
    rig, _, _ = world
    other = SimulatedDevice(rig, "K0", world[1], frames_ahead=0)
    d = make(world, frames_ahead=frames_ahead)
    d.set_other_projectors([other])
    got = []
    run = STEADY_READS         # reads in a row from which the next frame is rendered ahead

    def read(stream, n):
        for _ in range(n):
            got.append(d.read_frame(stream).data)

    with d, other:
        d.start("depth")
        read("depth", run + 2)   # the last two rendered ahead
        d.set_tilt(2.0)          # the pose
        read("depth", run)
        d.cover_projector(True)  # the projector's window
        read("depth", 1)
        d.cover_projector(False)
        read("depth", run)
        d.set_lamps(True)        # the scene as rendered
        read("depth", run)
        other.start("depth")     # another sensor's projector lights the scene
        read("depth", run)
        d.advance(1.0)           # frames skipped: the sequence, and so the seeds, go on
        read("depth", 2)
        d.stop("depth")
        d.start("depth")         # a new run (its own seeds), too short to render ahead
        read("depth", run - 1)
        d.start("ir")
        read("ir", run + 1)
        d.stop("ir")
        d.start("rgb_bayer")
        read("rgb_bayer", run + 1)
    return got, d


def test_frames_made_ahead_are_the_frames_rendered_on_reading(world):
    """A steady stream's next frame is rendered ahead, and taken only where nothing it was
    rendered from has changed by the read: the same frames, bit for bit, as a device that
    renders every frame when it is read, through every change a read can find."""
    want, plain = _reads_through_changes(world, 0)
    got, d = _reads_through_changes(world, 1)
    assert len(got) == len(want)
    for k, (a, b) in enumerate(zip(got, want)):
        np.testing.assert_array_equal(a, b, err_msg=f"read {k}")
    assert sum(plain.made_ahead.values()) == sum(plain.dropped_ahead.values()) == 0
    # Taken: the first run's last two, both reads after advance() (which changes nothing
    # rendered), IR's and colour's last. Dropped: the frame ahead of each change (tilt, window,
    # lamps, the other projector) and of each stream's last read (stopped, closed).
    assert d.made_ahead == {"depth": 4, "ir": 1, "rgb_bayer": 1}, d.made_ahead
    assert d.dropped_ahead == {"depth": 5, "ir": 1, "rgb_bayer": 1}, d.dropped_ahead


def test_frames_ahead_default_and_one_thread(monkeypatch):
    monkeypatch.delenv("KINECTNET_THREADS", raising=False)
    assert default_frames_ahead() == 1
    monkeypatch.setenv("KINECTNET_THREADS", "1")
    assert default_frames_ahead() == 0      # one thread asked for: nothing rendered beside the reader


def test_video_streams_exclude_each_other_and_stopped_streams_cannot_be_read(world):
    with make(world) as d:
        d.start("rgb_bayer")
        with pytest.raises(StreamError, match="rgb_bayer"):
            d.start("ir")
        with pytest.raises(StreamError, match="not running"):
            d.read_frame("depth")
        d.stop("rgb_bayer")
        with pytest.raises(StreamError, match="not running"):
            d.read_frame("rgb_bayer")
    with pytest.raises(StreamError, match="not open"):
        d.start("depth")


def test_unknown_sensor_names_the_rigs_sensors(world):
    rig, scene, _ = world
    with pytest.raises(NoDeviceError) as e:
        SimulatedDevice(rig, "K9", scene)
    for n in rig.names:
        assert n in str(e.value)
    assert "K9" in str(e.value)


def test_bad_arguments_are_refused_with_our_errors(world):
    rig, scene, _ = world
    with pytest.raises(DeviceError, match="seed"):
        make(world, seed=-1)
    with pytest.raises(DeviceError, match="fps"):
        make(world, fps=0)
    with pytest.raises(DeviceError, match="accel_bias_counts"):
        make(world, accel_bias_counts=(1, 2))
    with pytest.raises(DeviceError, match="frames_ahead"):
        make(world, frames_ahead=-1)
    with pytest.raises(DeviceError, match="Scene"):
        SimulatedDevice(rig, SENSOR, "car")
    d = make(world)
    with pytest.raises(DeviceError, match="K7"):
        d.set_other_projectors(["K7"])
    with pytest.raises(DeviceError, match="own"):
        d.set_other_projectors([SENSOR])
    with d, pytest.raises(StreamError, match="31"):
        d.set_tilt(40.0)


def test_unplugged_device_raises_disconnected(world):
    with make(world) as d:
        d.start("depth")
        d.unplug()
        with pytest.raises(DeviceDisconnected, match=SENSOR):
            d.read_frame("depth")
        with pytest.raises(DeviceDisconnected):
            d.accelerometer()


def test_rig_devices_one_per_sensor_with_their_own_seeds(world):
    rig, scene, renderer = world
    devs = simulated_rig_devices(rig, scene, seed=1, renderers={SENSOR: renderer})
    assert list(devs) == rig.names
    assert devs[SENSOR].renderer is renderer
    assert len({d.seed for d in devs.values()}) == len(rig)
    assert len({d.serial for d in devs.values()}) == len(rig)
    assert simulated_rig_devices(rig, scene, seed=1)[SENSOR].seed == devs[SENSOR].seed
