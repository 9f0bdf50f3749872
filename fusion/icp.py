"""Optional refinement of the rig's poses by ICP between overlapping sensors (paper §4.4).

"For further assessment of the algorithm, an ICP algorithm was further applied on the final
results, but it did not significantly improve the registration." This module does the same
and says whether it helped: for each overlapping pair (e.g. the paper's calibration pairs
(K1, K0), (K1, K2), (K2, K3), (K0, K4)), Open3D's point-to-plane ICP aligns the sensor farther
from the reference to the one nearer it, and the correction moves that sensor and every sensor
placed through it (a tree from the reference, as the pairwise calibration chains them).

Per pair it reports the overlap's nearest-neighbour distances before and after (RMS and median,
over the same source points: those within ``max_distance_m`` of the other sensor's points
before), the pose change (mm, degrees) and, where the overlap is too small to register, that it
left the pose alone.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from calib.cpu_dispatch import serial_work_threads
from calib.rig import Rig, RigSensor
from calib.transforms import invert_T, rotation_angle_deg, transform_points
from fusion.cloud import FusedCloud
from fusion.errors import FusionInputError
from fusion.open3d_backend import open3d

__all__ = ["PairRefinement", "IcpRefinement", "refine_poses_icp", "overlap_distances"]

ICP_VOXEL_M = 0.01            # both clouds thinned to one point per 1 cm voxel: ICP's cost, not
                              # its accuracy (noise σ ≈ 7 mm at 2.3 m)
ICP_MAX_DISTANCE_M = 0.05     # correspondences farther than this are not the same surface
ICP_MIN_POINTS = 300          # fewer overlapping (thinned) points: too few to register
ICP_MAX_ITERATIONS = 60
ICP_NORMAL_NEIGHBOURS = 30
ICP_KERNEL_M = 0.02           # Tukey kernel: a residual beyond this (≈ 3σ at 2.3 m) has no say
SIGNIFICANT_GAIN = 0.10       # a pair's correction is kept if its overlap's median distance falls
SIGNIFICANT_GAIN_MM = 1.0     # ... by ≥ 10 % and by ≥ 1 mm,
SUPPORTED_GAIN = 0.2          # ... and by ≥ 0.2 of how far the correction moves the overlap
ICP_SOURCE_REACH = 4.0        # ICP is given the source's thinned points within this many
                              # correspondence distances of the target (see _icp_source)


@dataclass(frozen=True)
class PairRefinement:
    """ICP of one overlapping pair.

    Attributes
    ----------
    target, source : str
        The sensor kept (nearer the reference) and the one moved.
    status : str
        "refined" (the correction was applied), "no gain" (ICP ran, but the overlap's median
        distance did not fall by ``SIGNIFICANT_GAIN`` and ``SIGNIFICANT_GAIN_MM``, or by
        ``SUPPORTED_GAIN`` of how far it would move the overlap: pose kept),
        "too few points" (pose kept), or "loop" (a pair that closes a loop of the pairs' graph:
        measured, not used to move a sensor).
    overlap_points : int
        Thinned source points within ``max_distance_m`` of the target's before ICP.
    rms_before_mm, median_before_mm, rms_after_mm, median_after_mm : float
        Nearest-neighbour distances of those points to the target's points (mm), before and
        after the refinement of the whole tree (NaN where there is no overlap).
    translation_mm, rotation_deg : float
        How far ICP moved the source sensor's IR camera centre (mm) and turned it (degrees); 0
        where the pose was left alone.
    fitness : float
        Open3D's fitness (share of source points with a correspondence), NaN if not run.
    message : str
        In words, for reports.
    """

    target: str
    source: str
    status: str
    overlap_points: int
    rms_before_mm: float
    median_before_mm: float
    rms_after_mm: float
    median_after_mm: float
    translation_mm: float
    rotation_deg: float
    fitness: float
    message: str


@dataclass(frozen=True, eq=False)
class IcpRefinement:
    """What ICP did to a fused cloud's poses.

    Attributes
    ----------
    pairs : tuple of PairRefinement
        In the order they were registered (outwards from the reference).
    T_ref_sensor : dict of str → ndarray (4, 4)
        The refined poses (sensor IR frame → reference IR frame, m).
    cloud : FusedCloud
        The cloud moved with them.
    helped : bool
        Whether ICP changed any pose: a pair's overlap median distance fell by ≥ 10 % and
        ≥ 1 mm.
    verdict : str
        The verdict in words, with the figures.
    """

    pairs: tuple
    T_ref_sensor: dict
    cloud: FusedCloud
    helped: bool
    verdict: str

    def rig(self, rig: Rig) -> Rig:
        """``rig`` with the refined poses (pose covariances dropped: ICP does not estimate them)."""
        sensors = [RigSensor(s.name, s.kinect, self.T_ref_sensor.get(s.name, s.T_ref_sensor), s.serial,
                             s.pose_covariance if s.name not in self.T_ref_sensor else None)
                   for s in rig.sensors]
        return Rig(tuple(sensors), rig.reference, rig.T_world_ref, f"{rig.name}-icp")


def _thinned(o3d, points: np.ndarray, voxel_m: float):
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points)))
    return pc.voxel_down_sample(voxel_m)


def _icp(points: np.ndarray, target, max_distance_m: float, max_iterations: int):
    """Open3D's point-to-plane ICP (Tukey kernel) of ``points`` (N, 3) onto ``target`` (a point
    cloud with normals): (the correction (4, 4), its correspondences' count)."""
    o3d = open3d()
    reg = o3d.pipelines.registration
    src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(points)))
    est = reg.TransformationEstimationPointToPlane(reg.TukeyLoss(k=ICP_KERNEL_M))
    res = reg.registration_icp(src, target, max_distance_m, np.eye(4), est,
                               reg.ICPConvergenceCriteria(max_iteration=max_iterations))
    return np.asarray(res.transformation), float(res.fitness) * len(points)


def _icp_source(placed: np.ndarray, within: np.ndarray, target, max_distance_m: float, voxel_m: float,
                max_iterations: int) -> tuple[np.ndarray, float]:
    """ICP of a source sensor's thinned points ``placed`` (N, 3, in the reference frame) onto
    ``target``: (the correction (4, 4), Open3D's fitness over all N points).

    ICP is given only the points ``within`` ``ICP_SOURCE_REACH`` correspondence distances of the
    target sensor's points (on the demo's car 39–45 % of the points; ICP 2.5–3.3 × faster). A point
    left out lies at least that far from every target point, so at least that less the
    thinning's voxel diagonal from the thinned target ICP searches: it has no correspondence
    (within ``max_distance_m``) unless the correction moves it by the difference — 13 cm at the
    defaults. The correspondences are then ICP's on every point, and so is its correction, to
    the rounding of its sums (1e-15 on the demo's pairs). Where the correction does move a left-out
    point that far, ICP runs again on every point."""
    dT, corr = _icp(placed[within], target, max_distance_m, max_iterations)
    out = placed[~within]
    margin = ICP_SOURCE_REACH * max_distance_m - np.sqrt(3.0) * voxel_m - max_distance_m
    if len(out) and float(np.max(np.linalg.norm(transform_points(dT, out) - out, axis=1))) >= margin:
        dT, corr = _icp(placed, target, max_distance_m, max_iterations)
    return dT, corr / len(placed)


def overlap_distances(source_points: np.ndarray, target_points, bound_m: float = np.inf) -> np.ndarray:
    """(N,) distance (m) from each source point (N, 3) to its nearest target point.

    ``target_points`` is an (M, 3) array or a ``scipy.spatial.cKDTree`` of one (to reuse).
    Distances beyond ``bound_m`` come back as ``bound_m`` (a bounded search is much faster for
    points far from the target)."""
    tree = target_points if isinstance(target_points, cKDTree) else cKDTree(np.asarray(target_points))
    # each query is independent: on every core, the same distances (SciPy's default is one thread)
    d = tree.query(np.asarray(source_points), distance_upper_bound=bound_m, workers=serial_work_threads())[0]
    return np.minimum(d, bound_m)


def _significant(before_mm: float, after_mm: float) -> bool:
    """A fall of the median overlap distance by at least 10 % and 1 mm."""
    return before_mm - after_mm >= max(SIGNIFICANT_GAIN * before_mm, SIGNIFICANT_GAIN_MM)


def _tree(pairs, names: Sequence[str], reference: str):
    """Order the pairs outwards from the reference: (target, source) tree edges, the loop
    edges, and each sensor's children."""
    edges = []
    for p in pairs:
        if not (isinstance(p, (tuple, list)) and len(p) == 2):
            raise FusionInputError(f"ICP pairs: expected pairs of sensor names such as ('K1', 'K0'), found {p!r}")
        a, b = p
        missing = [s for s in (a, b) if s not in names]
        if missing:
            raise FusionInputError(f"ICP pair {tuple(p)}: sensor(s) {missing} not in the fused cloud, whose "
                                   f"sensors are {list(names)}")
        if a == b:
            raise FusionInputError(f"ICP pair {tuple(p)}: a sensor cannot pair with itself")
        edges.append((a, b))
    placed, order, loops, children = {reference}, [], [], {s: [] for s in names}
    remaining = list(edges)
    while remaining:
        progress = False
        for e in list(remaining):
            a, b = e
            if a in placed and b in placed:
                loops.append(e)
            elif a in placed or b in placed:
                t, s = (a, b) if a in placed else (b, a)
                order.append((t, s))
                children[t].append(s)
                placed.add(s)
            else:
                continue
            remaining.remove(e)
            progress = True
        if not progress:
            raise FusionInputError(f"ICP pairs {remaining} are not connected to the reference sensor "
                                   f"{reference!r} through the other pairs; expected a chain or tree of "
                                   f"overlapping pairs from it")
    return order, loops, children


def _subtree(children: dict, root: str) -> list[str]:
    out, todo = [], [root]
    while todo:
        s = todo.pop()
        out.append(s)
        todo.extend(children[s])
    return out


def refine_poses_icp(cloud: FusedCloud, pairs, max_distance_m: float = ICP_MAX_DISTANCE_M,
                     voxel_m: float = ICP_VOXEL_M, min_points: int = ICP_MIN_POINTS,
                     max_iterations: int = ICP_MAX_ITERATIONS) -> IcpRefinement:
    """Refine the cloud's poses by point-to-plane ICP along a tree of overlapping pairs.

    Pairs are taken outwards from the reference sensor: for each, the sensor not yet placed
    (the source) is aligned to the placed one (the target), both thinned to ``voxel_m``
    voxels, target normals from 30 neighbours, correspondences within ``max_distance_m``, a
    Tukey kernel; the correction moves the source and every sensor placed through it. A pair
    whose overlap has fewer than ``min_points`` thinned points keeps its pose.

    Parameters
    ----------
    cloud : FusedCloud
        The fused scan with the rig's poses.
    pairs : sequence of (str, str)
        Overlapping sensors, e.g. ``(("K1", "K0"), ("K1", "K2"), ("K2", "K3"), ("K0", "K4"))``;
        either order within a pair. They must connect to the reference; a pair between two
        sensors already placed (a loop) is measured but moves nothing.
    max_distance_m, voxel_m : float
        Correspondence distance and thinning voxel (m).
    min_points : int
        Fewest overlapping thinned source points to run ICP on.
    max_iterations : int

    Returns
    -------
    IcpRefinement

    Raises
    ------
    FusionInputError
        If ``cloud`` is not a FusedCloud, or a pair is malformed, names a sensor the cloud does
        not have, or does not connect to the reference.
    """
    if not isinstance(cloud, FusedCloud):
        raise FusionInputError(f"refine_poses_icp expects a FusedCloud, found {type(cloud).__name__}")
    o3d = open3d()
    order, loops, children = _tree(list(pairs), cloud.sensor_names, cloud.reference)
    poses = {s: np.array(T) for s, T in cloud.T_ref_sensor.items()}
    own = {s: cloud.sensor_points(s) for s in cloud.sensor_names}     # each in its own IR frame
    trees = {s: cKDTree(own[s]) for s in cloud.sensor_names}
    thin = {s: np.asarray(_thinned(o3d, own[s], voxel_m).points) for s in cloud.sensor_names}

    def distances(points_ref, target, T_ref_target):
        """Distances (mm) of points (reference frame) to the target sensor's points at a pose;
        beyond 4 × ``max_distance_m`` they count as that (the overlap has left the surface)."""
        local = transform_points(invert_T(T_ref_target), points_ref)
        return overlap_distances(local, trees[target], 4.0 * max_distance_m) * 1e3

    # the overlap: the source's thinned points near the target's, fixed (in the source's own
    # frame) before anything moves, so that before and after compare the same points
    overlap, reach = {}, {}
    for t, s in order + loops:
        d = distances(transform_points(poses[s], thin[s]), t, poses[t])
        overlap[(t, s)] = thin[s][d < max_distance_m * 1e3]
        reach[(t, s)] = d < ICP_SOURCE_REACH * max_distance_m * 1e3
    runs = {}
    for t, s in order:
        n = len(overlap[(t, s)])
        if n < min_points:
            runs[(t, s)] = ("too few points", np.eye(4), float("nan"),
                            f"{s} to {t}: {n} overlapping points (< {min_points}): pose left as it was")
            continue
        tgt = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(transform_points(poses[t], thin[t])))
        tgt.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(ICP_NORMAL_NEIGHBOURS))
        placed = transform_points(poses[s], thin[s])
        dT, fitness = _icp_source(placed, reach[(t, s)], tgt, max_distance_m, voxel_m, max_iterations)
        # keep the correction only if it brings the overlap together significantly, and by a
        # fair share of how far it moves the overlap: on a flat overlap ICP slides along the
        # surface (which changes the distances little) and gladly trades a pose for a fraction
        # of a millimetre of agreement between two sensors' staircases of depth levels
        P0 = transform_points(poses[s], overlap[(t, s)])
        P1 = transform_points(dT, P0)
        med0, med1 = (float(np.median(distances(P, t, poses[t]))) for P in (P0, P1))
        shift = float(np.mean(np.linalg.norm(P1 - P0, axis=1))) * 1e3
        if not _significant(med0, med1):
            runs[(t, s)] = ("no gain", np.eye(4), fitness,
                            f"{s} to {t}: ICP would change the median distance {med0:.2f} → {med1:.2f} mm (less "
                            f"than {100 * SIGNIFICANT_GAIN:g} % and {SIGNIFICANT_GAIN_MM:g} mm): pose kept")
            continue
        if med0 - med1 < SUPPORTED_GAIN * shift:
            runs[(t, s)] = ("no gain", np.eye(4), fitness,
                            f"{s} to {t}: ICP would move the overlap by {shift:.1f} mm for a fall of the median "
                            f"distance of {med0 - med1:.2f} mm (< {SUPPORTED_GAIN:g} of the move: a slide along "
                            f"the surface the data do not hold): pose kept")
            continue
        for x in _subtree(children, s):
            poses[x] = dT @ poses[x]
        runs[(t, s)] = ("refined", dT, fitness, "")
    results = []
    for t, s in order + loops:
        pts = overlap[(t, s)]
        status, dT, fitness, msg = runs.get((t, s), ("loop", np.eye(4), float("nan"), ""))
        if len(pts):
            d0 = distances(transform_points(cloud.T_ref_sensor[s], pts), t, cloud.T_ref_sensor[t])
            d1 = distances(transform_points(poses[s], pts), t, poses[t])
            before = (float(np.sqrt(np.mean(d0 ** 2))), float(np.median(d0)))
            after = (float(np.sqrt(np.mean(d1 ** 2))), float(np.median(d1)))
        else:
            before = after = (float("nan"), float("nan"))
        c = np.asarray(cloud.T_ref_sensor[s])[:3, 3]
        applied = status == "refined"
        move = float(np.linalg.norm(dT[:3, :3] @ c + dT[:3, 3] - c) * 1e3) if applied else 0.0
        turn = rotation_angle_deg(dT[:3, :3], np.eye(3)) if applied else 0.0
        if applied:
            msg = (f"{s} to {t}: median distance {before[1]:.2f} → {after[1]:.2f} mm, RMS {before[0]:.2f} → "
                   f"{after[0]:.2f} mm over {len(pts)} points; moved {move:.1f} mm, turned {turn:.3f}°")
        elif status == "loop":
            msg = (f"{s}–{t} closes a loop: median distance {before[1]:.2f} → {after[1]:.2f} mm (not used to "
                   f"move a sensor)")
        results.append(PairRefinement(t, s, status, len(pts), before[0], before[1], after[0], after[1],
                                      move, turn, fitness, msg))
    refined = [r for r in results if r.status == "refined"]
    ran = [r for r in results if r.status in ("refined", "no gain")]
    helped = bool(refined)
    if refined:
        verdict = (f"ICP improved the registration of {len(refined)} of {len(ran)} pair(s) it could run on: "
                   + "; ".join(f"{r.source}–{r.target} median {r.median_before_mm:.2f} → {r.median_after_mm:.2f} mm"
                               for r in refined))
    elif ran:
        verdict = (f"ICP did not significantly improve the registration: on none of the {len(ran)} pair(s) it "
                   f"ran on did the overlap's median nearest-neighbour distance fall by {100 * SIGNIFICANT_GAIN:g} % "
                   f"and {SIGNIFICANT_GAIN_MM:g} mm; the poses are unchanged")
    else:
        verdict = "ICP could run on no pair: every overlap had too few points; the poses are unchanged"
    new_poses = {s: poses[s] for s in cloud.sensor_names}
    return IcpRefinement(tuple(results), new_poses, cloud.with_poses(new_poses), helped, verdict)
