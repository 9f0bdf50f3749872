"""The layout search on Dask, and a found layout confirmed by the full simulation.

``planner.search`` runs the search with any evaluator; here is the one that spreads each
generation's candidates over a Dask cluster — a local one (:func:`local_client`, worker
processes on this machine) or an existing one (:func:`connect`, ``--scheduler ADDRESS``). The
problem (vehicle name or mesh path, constraints) is scattered to every worker once; each worker
builds the vehicle's geometry and its Mitsuba scene on first use. Results come back in the
candidates' order, so a Dask run ranks exactly as a serial one.

:func:`confirm_layout` renders the layout's scan with the full Kinect simulation (dot pattern,
correlation, noise: ``sim.renderer``) and measures what the search predicted: the share of the
surface that got depth within range, and the vehicle's dimensions from the fused scan.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from calib.progress import ProgressCallback, notify
from calib.rig import Rig
from planner.analysis import VehicleGeometry
from planner.errors import SchedulerError
from planner.search import SearchProblem, evaluate_candidate

__all__ = ["SchedulerError", "local_client", "connect", "dask_evaluator", "SimulatedCoverage", "confirm_layout"]

#: How long to wait for a scheduler given by address (s).
CONNECT_TIMEOUT_S = 20


def local_client(workers: int = 2):
    """A Dask client on a new local cluster of ``workers`` processes, one thread each (Mitsuba
    runs its own threads inside each). Close it with ``client.close(); client.cluster.close()``."""
    from dask.distributed import Client, LocalCluster
    if workers < 1:
        raise SchedulerError(f"local Dask cluster: expected at least 1 worker, found {workers}")
    try:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                               silence_logs=logging.ERROR)
    except Exception as e:        # distributed raises many kinds when it cannot start processes
        raise SchedulerError(f"could not start a local Dask cluster of {workers} workers: {e}") from e
    return Client(cluster)


def connect(address: str):
    """A Dask client on the existing scheduler at ``address`` (``tcp://host:8786``)."""
    from dask.distributed import Client
    try:
        return Client(address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as e:
        raise SchedulerError(f"cannot reach the Dask scheduler at {address!r} within {CONNECT_TIMEOUT_S} s "
                             f"({type(e).__name__}: {e}); start one with `dask scheduler` and workers with "
                             f"`dask worker {address}` on machines where kinectnet is installed") from e


def dask_evaluator(client, problem: SearchProblem):
    """An evaluator for :func:`planner.search.search_layouts` that runs every candidate of a
    generation on ``client``'s workers; results in the candidates' order, ``progress``
    (:class:`calib.progress.Progress`, stage ``evaluate``) as each completes."""
    from dask.distributed import as_completed
    problem_future = client.scatter(problem, broadcast=True, hash=False)

    def evaluate(cands, progress: ProgressCallback | None = None):
        futures = client.map(evaluate_candidate, [problem_future] * len(cands), cands, pure=False)
        if progress is not None:
            for i, _ in enumerate(as_completed(futures)):
                notify(progress, "evaluate", i + 1, len(cands))
        return client.gather(futures)
    return evaluate


@dataclass(frozen=True)
class SimulatedCoverage:
    """What the full simulation of a layout's scan saw.

    ``coverage``: share of the reachable surface (area; ``VehicleGeometry.reachable``) with a
    depth point of a sensor within range closer than ``tolerance_m``; ``by_face``: the same per
    face (of the face's area); ``measured_mm`` / ``errors_mm``: height, length, wheelbase from the
    fused scan and their errors (NaN when not measurable, the reason in ``notes``)."""

    coverage: float
    by_face: dict
    tolerance_m: float
    measured_mm: dict
    errors_mm: dict
    notes: tuple


def confirm_layout(rig: Rig, vg: VehicleGeometry, range_m=(0.8, 3.0), seed: int = 0, tolerance_m: float = 0.02,
                   floor_frames: int = 3, renderers: dict | None = None) -> SimulatedCoverage:
    """Render the scan of ``vg``'s vehicle by ``rig`` (each sensor alone: no interference, as in
    time slots) and the empty bay, fuse with the true poses and measure (module docstring)."""
    from scipy.spatial import cKDTree

    from calib.transforms import transform_points
    from fusion.cloud import depth_cloud
    from fusion.errors import EmptyCloudError, FusionInputError, MeasurementError
    from fusion.floor_file import calibrate_floor
    from fusion.measure import measure_vehicle
    from scenes.vehicles import scan_scene
    from planner.analysis import FACES
    from sim.renderer import KinectRenderer, RenderSettings

    rend = renderers or {s: KinectRenderer(rig.kinect(s), RenderSettings(), s) for s in rig.names}
    scene, bay = scan_scene(list(vg.objects)), scan_scene([])
    frames = {s: [rend[s].render(scene, rig.T_world_sensor(s), ("depth",), seed=seed + i).raw_depth]
              for i, s in enumerate(rig.names)}
    cloud = depth_cloud(frames, rig)
    world = transform_points(rig.T_world_ref, cloud.points)
    keep = (cloud.z_sensor_m >= range_m[0]) & (cloud.z_sensor_m <= range_m[1])
    d, _ = cKDTree(world[keep]).query(vg.points, distance_upper_bound=tolerance_m)
    got = np.isfinite(d)
    A = vg.area_m2
    by_face = {f: float(A[(vg.face == i) & got].sum() / A[vg.face == i].sum())
               for i, f in enumerate(FACES) if A[vg.face == i].sum() > 0}
    truth = {"height": vg.height_m * 1e3, "length": vg.length_m * 1e3, "wheelbase": vg.wheelbase_m * 1e3}
    measured = {q: float("nan") for q in truth}
    notes = ()
    try:
        empty = {s: [rend[s].render(bay, rig.T_world_sensor(s), ("depth",), seed=seed + 1000 + 10 * k + i).raw_depth
                     for k in range(floor_frames)] for i, s in enumerate(rig.names)}
        m = measure_vehicle(cloud, floor=calibrate_floor(empty, rig).plane, seed=seed, require_wheelbase=False)
        measured = {"height": m.height_mm, "length": m.length_mm, "wheelbase": m.wheelbase_mm}
        notes = tuple(m.notes)
    except (FusionInputError, EmptyCloudError, MeasurementError) as e:
        notes = (str(e),)
    errors = {q: measured[q] - truth[q] for q in truth}
    reach = vg.reachable
    return SimulatedCoverage(float(A[got & reach].sum() / A[reach].sum()), by_face, tolerance_m, measured, errors,
                             notes)
