"""Capture a scene with a rig, slot by slot or with every projector on (paper §4.4).

In each time slot the sensors of the slot capture together: each renders its depth and colour
with its own projector and those of the other sensors of the slot on (they light the scene at
the same time), and nobody else's. The paper's slots keep neighbours apart; "all on" is the
capture the slots avoid. :func:`capture_scan` does either, with the devices' start and stop
times of :func:`kinectnet.acquisition.slot_schedule`; :func:`scan_interference` measures what
the slots save (``sim.interference``).

Each sensor's frame seed depends on the run's seed and the sensor's place in the rig only, so
the same sensor gets the same noise in every capture of a run, and a capture alone, slotted or
all on differs only by the light of the other projectors.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.parallel import ordered_map
from calib.progress import ProgressCallback, notify, within
from calib.rig import Rig
from kinectnet.acquisition import DeviceTiming, SlotError, SlotSchedule, check_slots, slot_schedule, time_slots
from scenes.scene import Scene
from kinectnet.errors import ScanError
from sim.batch import FrameJob, render_frames
from sim.seeds import derive_seed

__all__ = ["SCAN_STREAMS", "ScanCapture", "scan_renderers", "capture_scan", "capture_all_on",
           "capture_alone", "depth_fraction", "ScanInterference", "scan_interference", "INTERFERENCE_PAIR_LOSS",
           "measured_interference", "interference_pairs", "interference_slots"]

SCAN_STREAMS = ("depth", "rgb")


def scan_renderers(rig: Rig, settings=None) -> dict:
    """One ``sim.renderer.KinectRenderer`` per sensor of the rig (its true model). Pass them to
    several captures: each keeps its chip reference and the scene loaded in Mitsuba."""
    from sim.renderer import KinectRenderer, RenderSettings
    settings = settings if settings is not None else RenderSettings()
    return {n: KinectRenderer(rig.kinect(n), settings, name=n) for n in rig.names}


@dataclass
class ScanCapture:
    """One capture of a scene by a rig.

    Attributes
    ----------
    frames : dict str → sim.renderer.KinectFrame
        Each sensor's frame (rig order).
    slots : tuple of tuple of str
        The slots in capture order (all on: one slot with every sensor).
    schedule : SlotSchedule
        When each device started, captured and stopped (s).
    seeds : dict str → int
        Each frame's seed.
    projectors_on : dict str → tuple of str
        For each sensor, the other sensors whose projectors were on during its frame.
    all_on : bool
        Whether every projector was on together.
    """

    frames: dict
    slots: tuple[tuple[str, ...], ...]
    schedule: SlotSchedule
    seeds: dict[str, int]
    projectors_on: dict[str, tuple[str, ...]]
    all_on: bool = False

    @property
    def total_s(self) -> float:
        """Duration of the capture (s), first start request to last device stopped."""
        return self.schedule.total_s


def _capture(rig: Rig, scene: Scene, slots, all_on: bool, streams, seed: int, timing: DeviceTiming,
             settings, renderers, progress: ProgressCallback | None) -> ScanCapture:
    renderers = renderers if renderers is not None else scan_renderers(rig, settings)
    missing = [n for n in rig.names if n not in renderers]
    if missing:
        raise SlotError(f"no renderer for sensor(s) {missing}; renderers given for {sorted(renderers)}")
    index = {n: i for i, n in enumerate(rig.names)}
    T = {n: rig.T_world_sensor(n) for n in rig.names}
    frames, seeds, on = {}, {}, {}
    jobs, where = [], []
    for k, slot in enumerate(slots):
        # every projector of the slot is on while its sensors capture
        projectors = {n: renderers[n].projector(T[n]) for n in slot}
        for n in slot:
            seeds[n] = derive_seed(seed, index[n])
            on[n] = tuple(m for m in slot if m != n)
            jobs.append(FrameJob(renderers[n], scene, T[n], tuple(streams), seeds[n],
                                 tuple(projectors[m] for m in on[n])))
            where.append((k, n))
    # a frame depends on its scene, pose, seed and the projectors on only, not on the slots'
    # order: every slot's frames render in one batch (sim.batch)
    for done, ((k, n), frame) in enumerate(zip(where, render_frames(jobs)), start=1):
        frames[n] = frame
        notify(progress, "scan_capture", done, len(jobs), f"slot {k + 1}/{len(slots)}: {n}"
               + (f" (with {', '.join(on[n])} on)" if on[n] else " (alone)"))
    schedule = slot_schedule(slots, timing, seed=seed)
    return ScanCapture({n: frames[n] for n in rig.names}, tuple(tuple(s) for s in slots), schedule,
                       {n: seeds[n] for n in rig.names}, {n: on[n] for n in rig.names}, all_on)


def capture_scan(rig: Rig, scene: Scene, slots=None, *, edges=None, streams=SCAN_STREAMS, seed: int = 0,
                 timing: DeviceTiming = DeviceTiming(), settings=None, renderers=None,
                 progress: ProgressCallback | None = None) -> ScanCapture:
    """Capture the scene slot by slot.

    Parameters
    ----------
    rig : Rig
        The true rig (sensor models and poses) the frames are rendered with.
    scene : Scene
    slots : sequence of sequence of str, optional
        The time slots; default :func:`kinectnet.acquisition.time_slots` of the overlap graph
        (the paper's [[K0, K2], [K1, K3, K4]] on its rig).
    edges : sequence of (str, str), optional
        The rig's overlap graph; default ``kinectnet.network.overlap_pairs(rig)`` (a few
        seconds: pass it when capturing several times).
    streams : iterable of str
        What each sensor renders (``sim.renderer.KinectRenderer.render``): depth and colour.
    seed : int
        Seeds every frame (:func:`sim.seeds.derive_seed` of the run's seed and the sensor's index)
        and the devices' drawn start and stop times.
    timing : DeviceTiming
    settings : sim.renderer.RenderSettings, optional
        For renderers made here.
    renderers : dict str → KinectRenderer, optional
        Renderers to reuse (:func:`scan_renderers`).
    progress : ProgressCallback, optional
        A :class:`calib.progress.Progress` (stage ``scan_capture``) after each frame.

    Raises
    ------
    SlotError
        A slot names a sensor the rig does not have, a sensor is in no slot or in two, or two
        sensors of a slot overlap (their projectors would interfere) — each naming the slot and
        the sensors.
    """
    if edges is None:
        from kinectnet.network import overlap_pairs
        edges = overlap_pairs(rig)
    slots = time_slots(rig.names, edges) if slots is None else [list(s) for s in slots]
    check_slots(slots, rig.names, edges)
    return _capture(rig, scene, slots, False, streams, seed, timing, settings, renderers, progress)


def capture_all_on(rig: Rig, scene: Scene, *, streams=SCAN_STREAMS, seed: int = 0,
                   timing: DeviceTiming = DeviceTiming(), settings=None, renderers=None,
                   progress: ProgressCallback | None = None) -> ScanCapture:
    """Capture the scene with every projector on together (one slot holding every sensor):
    what slotted capture avoids. Parameters as :func:`capture_scan`."""
    return _capture(rig, scene, [list(rig.names)], True, streams, seed, timing, settings, renderers, progress)


def capture_alone(rig: Rig, scene: Scene, *, streams=SCAN_STREAMS, seed: int = 0,
                  timing: DeviceTiming = DeviceTiming(), settings=None, renderers=None,
                  progress: ProgressCallback | None = None) -> ScanCapture:
    """Capture the scene one sensor at a time (a slot each): no frame has another projector's
    light, the reference interference is measured against. Parameters as :func:`capture_scan`."""
    return _capture(rig, scene, [[n] for n in rig.names], False, streams, seed, timing, settings, renderers,
                    progress)


def depth_fraction(capture: ScanCapture, rig: Rig, name_prefix) -> tuple[int, float]:
    """How much of some objects the capture has depth on, pooled over the sensors.

    Parameters
    ----------
    capture : ScanCapture
        With depth (its frames carry the object truth, ``KinectFrame.ir_object``).
    rig : Rig
        The rig it was captured with (each sensor's depth offset aligns its depth with the IR
        grid the truth is on).
    name_prefix : str or tuple of str
        Objects whose names start so: ``"car_windshield"``, ``("car_headlamp_", "car_rear_lamp_")``.

    Returns
    -------
    (pixels, fraction)
        IR pixels of all sensors that look at those objects, and the fraction of them with
        depth (NaN when none looks at them).
    """
    from calib.kinect import RAW_INVALID
    seen = with_depth = 0
    for n, f in capture.frames.items():
        if f.raw_depth is None:
            raise ScanError(f"sensor {n}: the capture has no depth (streams without 'depth')")
        m = f.object_mask(name_prefix)
        seen += int(m.sum())
        with_depth += int((rig.kinect(n).undo_depth_offset(f.raw_depth) != RAW_INVALID)[m].sum())
    return seen, (with_depth / seen if seen else float("nan"))


@dataclass
class ScanInterference:
    """Depth that other projectors cost, all on and slotted (``sim.interference``).

    Attributes
    ----------
    regions : dict str → (480, 640) bool
        Each sensor's overlap region: the pixels whose surface point another sensor's
        projector lights when all are on (IR image grid).
    all_on, slotted : sim.interference.InterferenceReport
        Depth lost in those regions, all on and in the slots, against each sensor alone.
    slotted_frame : sim.interference.InterferenceReport
        Slotted, over whole frames.
    alone, all_on_capture, slotted_capture : ScanCapture
    """

    regions: dict
    all_on: object
    slotted: object
    slotted_frame: object
    alone: ScanCapture
    all_on_capture: ScanCapture
    slotted_capture: ScanCapture


def scan_interference(rig: Rig, scene: Scene, slots=None, *, edges=None, streams=("depth",), seed: int = 0,
                      settings=None, renderers=None, progress: ProgressCallback | None = None) -> ScanInterference:
    """Capture alone, all on and slotted with the same frame seeds, and measure the depth lost
    in each sensor's overlap region (:func:`sim.interference.overlap_region` with every other
    projector on) against the sensor alone.

    Parameters as :func:`capture_scan` (``streams`` default depth only: colour plays no part).
    ``progress`` (:class:`calib.progress.Progress`, stage ``scan_capture``) counts the 3·len(rig)
    frames.
    """
    from sim.interference import InterferenceReport, depth_loss, overlap_region
    if "depth" not in tuple(streams):
        raise ScanError(f"scan_interference compares depth: streams must include 'depth', found {tuple(streams)}")
    renderers = renderers if renderers is not None else scan_renderers(rig, settings)
    n = len(rig)
    kw = dict(streams=streams, seed=seed, renderers=renderers)
    alone = capture_alone(rig, scene, progress=within(progress, 0, 3 * n), **kw)
    all_on = capture_all_on(rig, scene, progress=within(progress, n, 3 * n), **kw)
    slotted = capture_scan(rig, scene, slots, edges=edges, progress=within(progress, 2 * n, 3 * n), **kw)
    T = {s: rig.T_world_sensor(s) for s in rig.names}

    def region(s):
        return overlap_region(renderers[s], scene, T[s], [renderers[m].projector(T[m]) for m in rig.names if m != s])
    # each sensor's region is its own: on every core (one's ray casts beside another's NumPy steps)
    regions = dict(zip(rig.names, ordered_map(region, rig.names)))

    def report(capture, region_of):
        return InterferenceReport(tuple(
            depth_loss(rig.kinect(s), alone.frames[s].raw_depth, capture.frames[s].raw_depth, region_of(s), s)
            for s in rig.names))

    frame = lambda s: np.ones_like(regions[s])  # noqa: E731
    return ScanInterference(regions, report(all_on, regions.get), report(slotted, regions.get),
                            report(slotted, frame), alone, all_on, slotted)


#: Two sensors interfere when either loses at least this share of its depth to the other's
#: projector: half the issue's 0.5 % bound for a whole slotted capture, so a slot's few weak
#: interferers cannot add up past it.
INTERFERENCE_PAIR_LOSS = 0.0025


def measured_interference(rig: Rig, scene: Scene, *, seed: int = 0, settings=None, renderers=None,
                          progress: ProgressCallback | None = None) -> dict[tuple[str, str], float]:
    """For every ordered pair (a, b): the share of b's depth (b alone) that b loses when a's
    projector is on too — measured by rendering, same frame seeds (``len(rig)²`` depth frames).

    The overlap graph (calibration neighbours) misses sensors whose projectors reach each
    other's views from afar: on the paper's rig K3 and K4 lose 1.4–2 % of their depth to K1 at
    4–5 m, which the paper's slots [[K0, K2], [K1, K3, K4]] put together.

    ``progress`` (:class:`calib.progress.Progress`, stage ``interference``) after each frame with
    another projector on, counting every frame.
    """
    from calib.kinect import RAW_INVALID
    renderers = renderers if renderers is not None else scan_renderers(rig, settings)
    names = rig.names
    T = {n: rig.T_world_sensor(n) for n in names}
    index = {n: i for i, n in enumerate(names)}
    # b alone, then b with each other a's projector on, for every b: rendered in one batch
    # (sim.batch), read in that order
    order = [(b, a) for b in names for a in (None, *[m for m in names if m != b])]
    jobs = [FrameJob(renderers[b], scene, T[b], ("depth",), derive_seed(seed, index[b]),
                     () if a is None else (renderers[a].projector(T[a]),)) for b, a in order]
    total = len(order)
    out = {}
    alone = None
    for done, ((b, a), f) in enumerate(zip(order, render_frames(jobs)), start=1):
        valid = f.raw_depth != RAW_INVALID
        if a is None:
            alone, n_alone = valid, int(valid.sum())
            continue
        out[(a, b)] = float((alone & ~valid).sum() / n_alone) if n_alone else 0.0
        notify(progress, "interference", done, total,
               f"{b} with {a}'s projector on: {100 * out[(a, b)]:.2f} % of its depth lost")
    return out


def interference_pairs(loss: dict[tuple[str, str], float],
                       threshold: float = INTERFERENCE_PAIR_LOSS) -> list[tuple[str, str]]:
    """Unordered pairs (in first-seen order) where either sensor loses ≥ ``threshold`` of its
    depth to the other's projector (:func:`measured_interference`)."""
    out = []
    for (a, b), f in loss.items():
        if max(f, loss.get((b, a), 0.0)) >= threshold and (b, a) not in out and (a, b) not in out:
            out.append((a, b))
    return out


def interference_slots(rig: Rig, edges, loss: dict[tuple[str, str], float],
                       threshold: float = INTERFERENCE_PAIR_LOSS) -> list[list[str]]:
    """Slots that keep apart both the calibration neighbours (``edges``) and every pair that
    interferes measurably (:func:`interference_pairs`): a DSatur colouring of their union."""
    return time_slots(rig.names, list(edges) + interference_pairs(loss, threshold))
