"""Searching sensor layouts: given a vehicle, a sensor budget and the constraints, the layout with
the best coverage that meets them all.

Each sensor of a candidate stands on a contour around the vehicle — its footprint's bounding
rectangle grown by a standoff, with rounded corners — and looks at the vehicle: its optical axis
is the contour's inward normal turned by an aim offset. So a sensor is five numbers: where along
the contour (0–1), the standoff (m), the aim offset (degrees), the mounting height (m) and the
pitch (degrees), each inside the constraints' bounds. The search is an evolution strategy: a
first generation half spread evenly along the reachable contour and half random, then per
generation the best quarter kept and the rest replaced by mutated copies of tournament winners
(while no layout meets every constraint, half of them are the nearest layout with one sensor
nudged). It is deterministic for a seed: candidates are drawn by
one generator in the driver, and each evaluation (:func:`evaluate_candidate`) is a pure function
of the problem and the candidate, so evaluating a generation serially or on a Dask cluster gives
the same results, hence the same search.

Ranking: layouts that meet every constraint first, by coverage (share of the vehicle's surface
seen within range); then the others by how far they are off the constraints (the sum of each
violation's size: metres of overlap or range missed, 1 per unlinked sensor), then coverage; ties
by candidate index.

Alternatives: the search reports its best :data:`ALTERNATIVES` layouts that differ meaningfully
(:func:`distinct_alternatives`): taken in rank order from everything it evaluated, each differs
from every better one by :func:`layout_distance` — the sensors matched one to one, and at least one
sensor moved ≥ :data:`MIN_POSITION_M` or turned ≥ :data:`MIN_ANGLE_DEG`, or another calibration
tree (other pairs to calibrate).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from scipy.optimize import linear_sum_assignment

from calib.progress import ProgressCallback, notify, within
from calib.rig import Rig
from calib.transforms import rotation_angle_deg
from planner.analysis import (OVERLAP_WANTED_M, WORKING_RANGE_M, LayoutAnalysis, VehicleGeometry,
                              analyse_layout, vehicle_geometry)
from planner.errors import LayoutError
from scenes.layout_file import SensorMount, mounts_from_rig, rig_from_mounts

__all__ = ["SearchConstraints", "SearchProblem", "Candidate", "CandidateResult", "SearchResult",
           "layout_violations", "add_search_constraints", "evaluate_candidate", "check_floor_area",
           "serial_evaluator", "search_layouts",
           "evaluations",
           "first_generation",
           "mounts_on_contour",
           "ALTERNATIVES", "MIN_POSITION_M", "MIN_ANGLE_DEG", "SensorDifference", "LayoutDistance", "layout_distance",
           "Alternative", "distinct_alternatives"]

#: Surface sample spacing for the search's evaluations (m): coarser than an analysis's.
SEARCH_SPACING_M = 0.05
#: Largest elevation a mount may have (degrees; ``scenes.layout_file``: no yaw straight up or down).
MAX_PITCH_DEG = 89.0
#: Every sensor must see at least this much of the vehicle within range (m²) to earn its place.
MIN_SENSOR_AREA_M2 = 0.1


@dataclass(frozen=True)
class SearchConstraints:
    """What a layout must satisfy.

    Parameters
    ----------
    sensors : int
        The budget: how many Kinects (≥ 2: a network needs a pair).
    mount_height_m : (float, float)
        Lowest and highest mounting height of the IR camera above the floor (m).
    pitch_deg : (float, float)
        Range of the optical axis's elevation (degrees; (0, 0): parallel to the floor, §4.1).
    floor_area_m : (float, float, float, float)
        Where sensors may stand: x_min, x_max, y_min, y_max in the world (m).
    range_m : (float, float)
        Working range of depth z (m): no part of the vehicle nearer, coverage counted within.
    overlap_m : (float, float)
        Size wanted of the overlap of every calibrated pair (m).
    standoff_m : (float, float) or None
        Distance of the contour from the vehicle's footprint (m); None: from the near end of the
        range to two thirds of its far end.
    aim_deg : float
        Largest aim offset from the contour's inward normal (degrees).
    max_slots : int or None
        Most time slots the projectors may need (each costs 1–2 s per device to switch); None:
        any number.

    Every layout must also let the vehicle be measured (``planner.analysis``: both ends seen, and for a
    built-in vehicle both wheel arches of one side face-on).

    Raises
    ------
    LayoutError
        An empty or too small budget, or a bound whose low end exceeds its high end.
    """

    sensors: int
    mount_height_m: tuple = (1.0, 1.0)
    pitch_deg: tuple = (0.0, 0.0)
    floor_area_m: tuple = (-6.0, 6.0, -4.0, 0.0)
    range_m: tuple = WORKING_RANGE_M
    overlap_m: tuple = OVERLAP_WANTED_M
    standoff_m: tuple | None = None
    aim_deg: float = 70.0
    max_slots: int | None = None

    def __post_init__(self):
        if not isinstance(self.sensors, (int, np.integer)) or self.sensors < 2:
            raise LayoutError(f"sensor budget: expected at least 2 sensors (a network calibrates pairs), found "
                              f"{self.sensors!r}" + (": an empty budget places nothing" if self.sensors == 0 else ""))
        for name, lo_hi in (("mount_height_m", self.mount_height_m), ("pitch_deg", self.pitch_deg),
                            ("range_m", self.range_m), ("overlap_m", self.overlap_m)):
            if len(lo_hi) != 2 or not lo_hi[0] <= lo_hi[1]:
                raise LayoutError(f"{name}: expected (low, high) with low ≤ high, found {tuple(lo_hi)}")
        if not -MAX_PITCH_DEG < self.pitch_deg[0] <= self.pitch_deg[1] < MAX_PITCH_DEG:
            raise LayoutError(f"pitch_deg: expected elevations within ±{MAX_PITCH_DEG:g}° (a Kinect looking straight "
                              f"up or down has no yaw), found {tuple(self.pitch_deg)}")
        if not self.range_m[0] > 0:
            raise LayoutError(f"range_m: expected a positive near limit, found {self.range_m[0]}")
        x0, x1, y0, y1 = self.floor_area_m
        if not (x0 < x1 and y0 < y1):
            raise LayoutError(f"floor_area_m: expected x_min < x_max and y_min < y_max, found "
                              f"{tuple(self.floor_area_m)}")
        if self.mount_height_m[0] <= 0:
            raise LayoutError(f"mount_height_m: expected heights above the floor (> 0 m), found "
                              f"{self.mount_height_m}")
        if self.standoff_m is not None and not (0 < self.standoff_m[0] <= self.standoff_m[1]):
            raise LayoutError(f"standoff_m: expected 0 < low ≤ high, found {tuple(self.standoff_m)}")

    @property
    def standoff(self) -> tuple:
        """Contour distance bounds (low, high) from the footprint (m): ``standoff_m``, or by default
        the near end of the range to two thirds of its far end."""
        return self.standoff_m or (self.range_m[0], 2.0 * self.range_m[1] / 3.0)


_GEOMETRY: dict = {}


@dataclass(frozen=True)
class SearchProblem:
    """A vehicle and constraints; the geometry is built once per process (a Dask worker builds
    its own from the vehicle's name or mesh path)."""

    vehicle: str
    constraints: SearchConstraints
    spacing_m: float = SEARCH_SPACING_M
    mesh_units: str = "m"             # a mesh file's length unit (planner.analysis.vehicle_geometry)

    def geometry(self) -> VehicleGeometry:
        """The vehicle's sampled surface at ``spacing_m``, built once per process (the last one is kept).

        Raises
        ------
        LayoutError
            An unknown vehicle name, an unreadable mesh, or no surface that returns depth.
        """
        key = (self.vehicle, self.spacing_m, self.mesh_units)
        if key not in _GEOMETRY:
            _GEOMETRY.clear()
            _GEOMETRY[key] = vehicle_geometry(self.vehicle, self.spacing_m, mesh_units=self.mesh_units)
        return _GEOMETRY[key]


@dataclass(frozen=True)
class Candidate:
    """One layout: per sensor (contour position 0–1, standoff m, aim offset °, height m, pitch °)."""

    index: int
    genes: tuple

    def mounts(self, vg: VehicleGeometry) -> list[SensorMount]:
        """The candidate's sensor mounts around the vehicle ``vg``, named K0… along the contour."""
        return mounts_on_contour(vg, np.asarray(self.genes, dtype=np.float64))


@dataclass(frozen=True)
class CandidateResult:
    """What an evaluation found; small, so that it travels back from a worker."""

    index: int
    genes: tuple
    coverage: float
    violations: tuple
    tree_overlaps_m: tuple          # ((a, b, size_m), ...) of the calibrated pairs
    slots: tuple                    # empty unless the constraints bound the slots
    coverage_by_face: tuple         # ((face, share), ...)
    penalty: float = 0.0            # how far off the constraints, summed (0: meets them all)

    @property
    def feasible(self) -> bool:
        """True when the candidate breaks no constraint."""
        return not self.violations

    @property
    def rank_key(self) -> tuple:
        """Sort key, best first: feasible before infeasible, then smaller penalty, larger coverage,
        lower index."""
        return (not self.feasible, round(self.penalty, 9), -round(self.coverage, 12), self.index)


def _contour(vg: VehicleGeometry, s: float, d: float) -> tuple[np.ndarray, np.ndarray]:
    """Point (2,) at fraction ``s`` along the footprint's bounding rectangle grown by ``d``
    (rounded corners), from the middle of its +y side, and the inward unit normal there."""
    lo, hi = vg.footprint_xy.min(0), vg.footprint_xy.max(0)
    w, h = hi - lo
    c = (lo + hi) / 2
    arc = 0.5 * np.pi * d
    # segments in order: +y side (right half, from the middle going +x), corner, +x end, corner,
    # −y side, corner, −x end, corner, +y side (left half)
    segs = [("line", (c[0], hi[1] + d), (1, 0), w / 2), ("arc", (hi[0], hi[1]), 90.0, arc),
            ("line", (hi[0] + d, hi[1]), (0, -1), h), ("arc", (hi[0], lo[1]), 0.0, arc),
            ("line", (hi[0], lo[1] - d), (-1, 0), w), ("arc", (lo[0], lo[1]), -90.0, arc),
            ("line", (lo[0] - d, lo[1]), (0, 1), h), ("arc", (lo[0], hi[1]), -180.0, arc),
            ("line", (lo[0], hi[1] + d), (1, 0), w / 2)]
    total = sum(sg[3] for sg in segs)
    t = (s % 1.0) * total
    for i, (kind, a, b, length) in enumerate(segs):
        if t <= length or i == len(segs) - 1:
            if kind == "line":
                p = np.asarray(a, dtype=np.float64) + np.asarray(b, dtype=np.float64) * min(t, length)
                dirn = np.asarray(b, dtype=np.float64)
                inward = np.array([dirn[1], -dirn[0]])      # the contour runs clockwise
            else:
                ang = np.radians(b - 90.0 * min(t, length) / max(length, 1e-12))
                out = np.array([np.cos(ang), np.sin(ang)])
                p = np.asarray(a, dtype=np.float64) + d * out
                inward = -out
            return p, inward
        t -= length
    raise AssertionError("unreachable")


def mounts_on_contour(vg: VehicleGeometry, genes: np.ndarray) -> list[SensorMount]:
    """Mounts from genes (S, 5), named K0… in order along the contour."""
    order = np.argsort(genes[:, 0] % 1.0, kind="stable")
    out = []
    for i, g in enumerate(genes[order]):
        s, d, aim, h, pitch = (float(v) for v in g)
        p, inward = _contour(vg, s, d)
        a = np.radians(aim)
        fwd = np.array([np.cos(a) * inward[0] - np.sin(a) * inward[1], np.sin(a) * inward[0] + np.cos(a) * inward[1]])
        yaw = float(np.degrees(np.arctan2(-fwd[0], fwd[1])))
        out.append(SensorMount(f"K{i}", (float(p[0]), float(p[1]), h), yaw, pitch))
    return out


def layout_violations(an: LayoutAnalysis, c: SearchConstraints,
                      search_only: bool = False) -> list[tuple[str, float]]:
    """The constraints ``an``'s layout breaks, each as (message naming the sensors, how far it
    is off: metres, m², or 1 per unlinked sensor); empty: it meets all. ``search_only``: only
    those the analysis does not check itself (its ``problems``): floor area, mounting height,
    pitch, each sensor's area in range, time slots."""
    out, own = [], []
    x0, x1, y0, y1 = c.floor_area_m
    tol = 1e-9
    for n in an.rig.names:
        T = an.rig.T_world_sensor(n)
        p = T[:3, 3]
        off = max(x0 - p[0], p[0] - x1, y0 - p[1], p[1] - y1, 0.0)
        if off > tol:
            own.append((f"{n} at ({p[0]:.2f}, {p[1]:.2f}) m stands outside the floor area x {x0:g}…{x1:g}, "
                        f"y {y0:g}…{y1:g} m", off))
        off = max(c.mount_height_m[0] - p[2], p[2] - c.mount_height_m[1], 0.0)
        if off > tol:
            own.append((f"{n} is mounted at {p[2]:.2f} m, outside {c.mount_height_m[0]:g}–{c.mount_height_m[1]:g} m",
                        off))
        pitch = float(np.degrees(np.arcsin(np.clip(T[2, 2], -1, 1))))
        off = max(c.pitch_deg[0] - pitch, pitch - c.pitch_deg[1], 0.0)
        if off > 1e-6:
            own.append((f"{n} is pitched {pitch:.1f}°, outside {c.pitch_deg[0]:g}…{c.pitch_deg[1]:g}°", off / 10.0))
        r = an.sensors[n]
        if np.isfinite(r.z_min_m) and r.z_min_m < c.range_m[0]:
            out.append((f"{n} sees the {an.vehicle.name} at {r.z_min_m:.2f} m, nearer than {c.range_m[0]:g} m",
                        c.range_m[0] - r.z_min_m))
        if r.area_in_range_m2 < MIN_SENSOR_AREA_M2:
            own.append((f"{n} sees {r.area_in_range_m2:.2f} m² of the {an.vehicle.name} within "
                        f"{c.range_m[0]:g}–{c.range_m[1]:g} m (needs {MIN_SENSOR_AREA_M2:g} m² to earn its place)",
                        MIN_SENSOR_AREA_M2 - r.area_in_range_m2))
    for n in an.unlinked:
        out.append((f"{n} is linked to the reference {an.rig.reference} by no calibratable pair", 1.0))
    for v in an.in_view:
        # a sensor in another's view hides part of what it sees: worse the nearer it stands
        out.append((str(v), 0.5 + max(c.range_m[1] - v.z_m, 0.0) / c.range_m[1]))
    for p in an.measurement_problems:
        out.append((p, 0.5))
    if c.max_slots is not None and len(an.slots) > c.max_slots:
        own.append((f"its projectors need {len(an.slots)} time slots ({' then '.join(map(str, an.slots))}), more "
                    f"than {c.max_slots}", 0.2 * (len(an.slots) - c.max_slots)))
    for a, b in an.calibration_pairs:
        o = an.overlap(a, b)
        key, size = (o.a, o.b), o.size_m
        off = max(c.overlap_m[0] - size, size - c.overlap_m[1], 0.0)
        if off > 0:
            out.append((f"pair ({key[0]}, {key[1]}) overlaps by {size:.2f} m, outside {c.overlap_m[0]:g}–"
                        f"{c.overlap_m[1]:g} m", off))
    return own if search_only else own + out


def add_search_constraints(an: LayoutAnalysis, c: SearchConstraints) -> LayoutAnalysis:
    """``an`` with the search's own violations (:func:`layout_violations` ``search_only``: floor area,
    mounting height, pitch, each sensor's area, time slots) added to its ``problems``, so that its
    verdict is the search's; returns ``an``."""
    an.problems.extend(m for m, _ in layout_violations(an, c, search_only=True) if m not in an.problems)
    return an


def evaluate_candidate(problem: SearchProblem, cand: Candidate) -> CandidateResult:
    """Analyse one candidate layout and check it against the constraints (pure: the same
    problem and candidate give the same result in any process)."""
    vg = problem.geometry()
    c = problem.constraints
    mounts = cand.mounts(vg)
    rig = rig_from_mounts(mounts, mounts[len(mounts) // 2].name, name=f"candidate {cand.index}")
    try:
        # the slots only matter to a search that bounds them (the winner is analysed in full)
        an = analyse_layout(rig, vg, c.range_m, c.overlap_m, interference=c.max_slots is not None)
    except LayoutError as e:
        return CandidateResult(cand.index, cand.genes, 0.0, (str(e),), (), (), (), 10.0)
    tree = tuple((a, b, an.overlap(a, b).size_m) for a, b in an.calibration_pairs)
    v = layout_violations(an, c)
    return CandidateResult(cand.index, cand.genes, an.coverage, tuple(m for m, _ in v), tree,
                           tuple(tuple(s) for s in an.slots), tuple(an.coverage_by_face.items()),
                           float(sum(x for _, x in v)))


def serial_evaluator(problem: SearchProblem):
    """An evaluator that runs the candidates one after another in this process:
    ``evaluate(candidates, progress)``, ``progress`` (:class:`calib.progress.Progress`, stage
    ``evaluate``) counting the candidates evaluated."""
    def evaluate(cands, progress: ProgressCallback | None = None):
        out = []
        for i, c in enumerate(cands):
            out.append(evaluate_candidate(problem, c))
            notify(progress, "evaluate", i + 1, len(cands))
        return out
    return evaluate


@dataclass
class SearchResult:
    """The search's outcome: every evaluated candidate, ranked."""

    problem: SearchProblem
    ranked: list                      # CandidateResult, best first
    generations: list = field(default_factory=list)   # best coverage (feasible) per generation
    evaluated: int = 0
    seconds: float = 0.0

    @property
    def best(self) -> CandidateResult:
        """The best candidate found."""
        return self.ranked[0]

    @property
    def runner_up(self) -> CandidateResult | None:
        """The second-best candidate; None when only one was evaluated."""
        return self.ranked[1] if len(self.ranked) > 1 else None

    def why_runner_up_lost(self) -> str:
        """Why the runner-up ranks below the best, in words: the constraints it breaks, or the
        coverage (and the two faces it covers least of) it falls short by."""
        b, r = self.best, self.runner_up
        if r is None:
            return "there was no runner-up (one candidate)"
        if not b.feasible:
            return "no candidate met every constraint"
        if not r.feasible:
            return f"it breaks {len(r.violations)} constraint(s): " + "; ".join(r.violations)
        faces = dict(b.coverage_by_face)
        worse = sorted(((faces.get(f, 0.0) - s, f) for f, s in r.coverage_by_face), reverse=True)
        detail = ", ".join(f"{f} {100 * (faces.get(f, 0.0) - d):.1f} % against {100 * faces.get(f, 0.0):.1f} %"
                           for d, f in worse[:2] if d > 0)
        return (f"it meets every constraint but covers {100 * r.coverage:.2f} % of the surface against "
                f"{100 * b.coverage:.2f} %" + (f" (less of: {detail})" if detail else ""))

    def mounts(self, result: CandidateResult | None = None) -> list[SensorMount]:
        """The sensor mounts of ``result`` (default: the best candidate), named K0… along the contour.

        Raises
        ------
        LayoutError
            When the problem's vehicle geometry cannot be built (:meth:`SearchProblem.geometry`).
        """
        r = result or self.best
        return mounts_on_contour(self.problem.geometry(), np.asarray(r.genes, dtype=np.float64))


def _bounds(problem: SearchProblem) -> np.ndarray:
    c = problem.constraints
    return np.array([[0.0, 1.0], list(c.standoff), [-c.aim_deg, c.aim_deg], list(c.mount_height_m),
                     list(c.pitch_deg)], dtype=np.float64)


def _in_area(problem: SearchProblem, vg: VehicleGeometry, g: np.ndarray) -> bool:
    x0, x1, y0, y1 = problem.constraints.floor_area_m
    p, _ = _contour(vg, g[0], g[1])
    return x0 <= p[0] <= x1 and y0 <= p[1] <= y1


def check_floor_area(problem: SearchProblem) -> None:
    """Refuse a floor area that no sensor can stand on: the contour (module docstring), at every
    standoff of the constraints', misses it.

    Raises
    ------
    LayoutError
        Naming the area, the standoffs and where the vehicle stands.
    """
    vg = problem.geometry()
    lo, hi = problem.constraints.standoff
    if any(_reachable_arc(problem, vg, d, steps=360)[1] > 0 for d in np.linspace(lo, hi, 5)):
        return
    x0, x1, y0, y1 = problem.constraints.floor_area_m
    (fx0, fy0), (fx1, fy1) = vg.footprint_xy.min(0), vg.footprint_xy.max(0)
    raise LayoutError(f"floor_area_m: no sensor can stand in x {x0:g}…{x1:g}, y {y0:g}…{y1:g} m: expected an area "
                      f"that meets the contour {lo:g}–{hi:g} m around the {vg.name} (its footprint spans x "
                      f"{fx0:.2f}…{fx1:.2f}, y {fy0:.2f}…{fy1:.2f} m), found none of it inside")


def _random_sensor(problem, vg, B, rng, tries: int = 200) -> np.ndarray:
    g = rng.uniform(B[:, 0], B[:, 1])
    for _ in range(tries):
        if _in_area(problem, vg, g):
            break
        g = rng.uniform(B[:, 0], B[:, 1])
    return g


def _reachable_arc(problem, vg, d: float, steps: int = 720) -> tuple[float, float]:
    """The longest run of contour positions (start, length, as fractions) at standoff ``d``
    that lie inside the floor area; (0, 0) when none does."""
    s = (np.arange(steps) + 0.5) / steps
    ok = np.array([_in_area(problem, vg, np.array([v, d, 0, 0, 0])) for v in s])
    if not ok.any():
        return 0.0, 0.0
    if ok.all():
        return 0.0, 1.0
    start = int(np.argmin(ok))                # a position outside: runs do not wrap past it
    ok, s = np.roll(ok, -start), np.roll(s, -start)
    best, run, best_end = 0, 0, 0
    for i, v in enumerate(ok):
        run = run + 1 if v else 0
        if run > best:
            best, best_end = run, i
    return float(s[best_end - best + 1] - 0.5 / steps), best / steps


def _spread(problem, vg, B, n: int, rng) -> np.ndarray:
    d = rng.uniform(B[1, 0], B[1, 1])
    start, length = _reachable_arc(problem, vg, d)
    if length == 0:
        return np.array([_random_sensor(problem, vg, B, rng) for _ in range(n)])
    g = np.empty((n, 5))
    for i in range(n):
        g[i] = rng.uniform(B[:, 0], B[:, 1])
        g[i, 0] = (start + length * (i + 0.5 + rng.uniform(-0.25, 0.25)) / n) % 1.0
        g[i, 1] = d
        g[i, 2] = rng.uniform(-0.3, 0.3) * (B[2, 1] - B[2, 0]) / 2
    return g


def _nudge(problem, vg, genes: np.ndarray, B, rng) -> np.ndarray:
    """One sensor moved by a small step (a third of a mutation's)."""
    g = genes.copy()
    i = int(rng.integers(len(g)))
    step = np.array([0.025, 0.15, 8.0, 0.1, 3.0]) / 3.0
    new = g[i] + rng.standard_normal(5) * step
    new[0] %= 1.0
    new[1:] = np.clip(new[1:], B[1:, 0], B[1:, 1])
    if _in_area(problem, vg, new):
        g[i] = new
    return g


def _mutate(problem, vg, genes: np.ndarray, B, rng) -> np.ndarray:
    g = genes.copy()
    step = np.array([0.025, 0.15, 8.0, 0.1, 3.0])
    # move about two sensors a little, now and then one anywhere
    for i in range(len(g)):
        if rng.random() < 0.05:
            g[i] = _random_sensor(problem, vg, B, rng)
            continue
        if rng.random() > 2.0 / len(g):
            continue
        new = g[i] + rng.standard_normal(5) * step * rng.choice([0.3, 1.0])
        new[0] %= 1.0
        new[1:] = np.clip(new[1:], B[1:, 0], B[1:, 1])
        if _in_area(problem, vg, new):
            g[i] = new
    return g


def first_generation(problem: SearchProblem, population: int, rng: np.random.Generator) -> list[np.ndarray]:
    """The first generation's genes (population × (sensors, 5)): half spread evenly along the
    contour's reachable arc (a budget spread over the floor one has), half at random."""
    vg, B, n = problem.geometry(), _bounds(problem), problem.constraints.sensors
    pop = [_spread(problem, vg, B, n, rng) for _ in range(population // 2)]
    return pop + [np.array([_random_sensor(problem, vg, B, rng) for _ in range(n)])
                  for _ in range(population - len(pop))]


def evaluations(population: int, generations: int) -> int:
    """How many candidates :func:`search_layouts` evaluates (the elite is not evaluated again)."""
    return population + (generations - 1) * (population - max(1, population // 4))


def search_layouts(problem: SearchProblem, evaluate=None, population: int = 48, generations: int = 12,
                   seed: int = 0, progress: ProgressCallback | None = None) -> SearchResult:
    """Search layouts for ``problem`` (module docstring).

    Parameters
    ----------
    evaluate : callable or None
        ``evaluate(candidates, progress) -> results`` in the candidates' order, ``progress`` a
        :data:`calib.progress.ProgressCallback` counting the candidates evaluated
        (:func:`serial_evaluator`, or ``planner.dask_search.dask_evaluator``); None: serial.
    population, generations : int
        Candidates per generation and generations: :func:`evaluations` evaluations.
    seed : int
    progress : ProgressCallback or None
        A :class:`calib.progress.Progress` (stage ``search``) after each candidate evaluated, of
        :func:`evaluations` in all.
    """
    if population < 4 or generations < 1:
        raise LayoutError(f"search: expected a population ≥ 4 and ≥ 1 generation, found {population}, "
                             f"{generations}")
    evaluate = evaluate or serial_evaluator(problem)
    vg = problem.geometry()
    B = _bounds(problem)
    rng = np.random.default_rng(seed)
    t0 = time.perf_counter()
    index = 0

    def make(genes_list):
        nonlocal index
        out = []
        for g in genes_list:
            out.append(Candidate(index, tuple(tuple(float(v) for v in row) for row in g)))
            index += 1
        return out

    total = evaluations(population, generations)
    pop = first_generation(problem, population, rng)
    results = evaluate(make(pop), within(progress, 0, total, stage="search"))
    everything = list(results)
    history = []
    for gen in range(1, generations + 1):
        ranked = sorted(results, key=lambda r: r.rank_key)
        history.append(max((r.coverage for r in everything if r.feasible), default=float("nan")))
        if gen == generations:
            break
        elite = ranked[:max(1, population // 4)]
        children = []
        # while nothing meets the constraints, half the children repair the nearest layout: one
        # sensor moved a little (a violation is usually one pair or one sensor off)
        if not ranked[0].feasible:
            while len(children) < (population - len(elite)) // 2:
                children.append(_nudge(problem, vg, np.asarray(ranked[0].genes), B, rng))
        while len(children) < population - len(elite):
            i, j = rng.integers(0, len(ranked), 2)
            parent = ranked[min(i, j)]
            children.append(_mutate(problem, vg, np.asarray(parent.genes), B, rng))
        done = index  # candidates evaluated so far (the elite is not evaluated again)
        results = elite + evaluate(make(children), within(progress, done, total, stage="search"))
        everything.extend(results[len(elite):])
    ranked_all = sorted(everything, key=lambda r: r.rank_key)
    # the runner-up is another layout, not the winner's twin from an elite copy
    unique, seen = [], set()
    for r in ranked_all:
        if r.genes not in seen:
            seen.add(r.genes)
            unique.append(r)
    return SearchResult(problem, unique, history, len(everything), time.perf_counter() - t0)


#: How many layouts a search reports: the winner and the next best that differ meaningfully.
ALTERNATIVES = 3
#: An alternative differs from every better layout by a sensor moved at least this far (m) …
#: half a metre is the low end of the overlap wanted between neighbours (0.5–1 m): the sensor
#: sees another part of the vehicle, not the same part from a few centimetres away.
MIN_POSITION_M = 0.5
#: … or turned at least this much (degrees): a quarter of the Kinect's 57° field of view, which
#: moves the centre of its view by 2 · tan 15° ≈ 0.54 m at the 2 m it typically stands off — as far
#: as :data:`MIN_POSITION_M`.
MIN_ANGLE_DEG = 15.0


@dataclass(frozen=True)
class SensorDifference:
    """One matched pair of sensors: ``a`` of the first layout, ``b`` of the second; ``delta_m``
    (3,) = b's position − a's (world m); ``angle_deg`` the rotation between their orientations;
    ``yaw_deg`` / ``pitch_deg`` b's minus a's (yaw wrapped to ±180°)."""

    a: str
    b: str
    delta_m: tuple
    angle_deg: float
    yaw_deg: float
    pitch_deg: float

    @property
    def position_m(self) -> float:
        """How far the sensor moved (m)."""
        return float(np.linalg.norm(self.delta_m))

    def distinct(self, min_position_m: float = MIN_POSITION_M, min_angle_deg: float = MIN_ANGLE_DEG) -> bool:
        """Whether it moved or turned by at least a threshold (to 1 µm and 1 µ°: a turn of 15° read
        back from its rotation matrix is 14.999999999999922°)."""
        return self.position_m >= min_position_m - 1e-6 or self.angle_deg >= min_angle_deg - 1e-6

    def describe(self, first: str = "the first layout") -> str:
        """In words: "K2 0.80 m further along +x, turned 20.0° (yaw +20.0°)"; the name in the
        ``first`` layout in brackets where the two differ."""
        name = self.b if self.a == self.b else f"{self.b} ({first}'s {self.a})"
        parts = []
        d = np.asarray(self.delta_m)
        axes = [(abs(v), f"{abs(v):.2f} m further along {'+' if v > 0 else '−'}{ax}")
                for v, ax in zip(d, "xyz") if abs(v) >= 0.05]
        if axes:
            axes.sort(reverse=True)
            parts.append(", ".join(t for _, t in axes) if len(axes) == 1
                         else f"moved {self.position_m:.2f} m (" + ", ".join(t for _, t in axes) + ")")
        if self.angle_deg >= 1.0:
            turn = [f"{k} {v:+.1f}°" for k, v in (("yaw", self.yaw_deg), ("pitch", self.pitch_deg)) if abs(v) >= 0.5]
            parts.append(f"turned {self.angle_deg:.1f}°" + (f" ({', '.join(turn)})" if turn else ""))
        return f"{name} " + (", ".join(parts) or "in place")


@dataclass(frozen=True)
class LayoutDistance:
    """How two layouts differ (:func:`layout_distance`): the matched sensors, those left over
    (another number of sensors), and the calibrated pairs of each mapped onto the first layout's
    names (None where a tree was not given)."""

    pairs: tuple                      # SensorDifference, in the first layout's order
    unmatched_a: tuple = ()
    unmatched_b: tuple = ()
    tree_only_a: tuple | None = None  # calibrated pairs (a, b) only the first layout has (its names)
    tree_only_b: tuple | None = None  # … only the second has (mapped onto the first's names)

    def _largest(self, attr: str) -> float:
        """The largest ``attr`` of a matched sensor; inf when the sensor counts differ, 0 with none."""
        if self.unmatched_a or self.unmatched_b:
            return float("inf")
        return max((getattr(p, attr) for p in self.pairs), default=0.0)

    def _mean(self, attr: str) -> float:
        """The mean ``attr`` of the matched sensors; 0 with none."""
        return float(np.mean([getattr(p, attr) for p in self.pairs])) if self.pairs else 0.0

    @property
    def max_position_m(self) -> float:
        """The largest move of a matched sensor (m); inf when the sensor counts differ."""
        return self._largest("position_m")

    @property
    def mean_position_m(self) -> float:
        """The mean move of the matched sensors (m)."""
        return self._mean("position_m")

    @property
    def max_angle_deg(self) -> float:
        """The largest turn of a matched sensor (degrees); inf when the sensor counts differ."""
        return self._largest("angle_deg")

    @property
    def mean_angle_deg(self) -> float:
        """The mean turn of the matched sensors (degrees)."""
        return self._mean("angle_deg")

    @property
    def another_tree(self) -> bool:
        """Whether the two calibrate other pairs (False where a tree was not given)."""
        return bool(self.tree_only_a or self.tree_only_b)

    def distinct(self, min_position_m: float = MIN_POSITION_M, min_angle_deg: float = MIN_ANGLE_DEG) -> bool:
        """Whether the layouts differ meaningfully: another number of sensors, a sensor moved or
        turned by at least a threshold, or another calibration tree."""
        return (bool(self.unmatched_a or self.unmatched_b) or self.another_tree
                or any(p.distinct(min_position_m, min_angle_deg) for p in self.pairs))

    def describe(self, first: str = "the first layout", min_position_m: float = MIN_POSITION_M,
                 min_angle_deg: float = MIN_ANGLE_DEG) -> str:
        """How the second layout differs from the ``first``, in words: the sensors moved or turned by
        a threshold (else the one that moved most), another calibration tree, the sensors left
        over; then the largest and mean move and turn."""
        parts = []
        if self.unmatched_a or self.unmatched_b:
            n_a, n_b = len(self.pairs) + len(self.unmatched_a), len(self.pairs) + len(self.unmatched_b)
            parts.append(f"{n_b} sensors against {n_a}"
                         + (f" (no counterpart for {', '.join(self.unmatched_b)})" if self.unmatched_b else "")
                         + (f" (none for {first}'s {', '.join(self.unmatched_a)})" if self.unmatched_a else ""))
        big = [p for p in self.pairs if p.distinct(min_position_m, min_angle_deg)]
        if not big and self.pairs:
            big = [max(self.pairs, key=lambda p: (p.position_m / min_position_m + p.angle_deg / min_angle_deg))]
        parts += [p.describe(first) for p in big]
        if self.another_tree:
            only_b = ", ".join(f"({a}, {b})" for a, b in self.tree_only_b)
            only_a = ", ".join(f"({a}, {b})" for a, b in self.tree_only_a)
            parts.append("another calibration tree: " + (f"{only_b} calibrated instead of {only_a}" if only_a and only_b
                                                         else f"{only_a} no longer calibrated" if only_a
                                                         else f"{only_b} calibrated too"))
        if self.pairs:
            parts.append(f"largest move {max(p.position_m for p in self.pairs):.2f} m (mean "
                         f"{self.mean_position_m:.2f} m), largest turn {max(p.angle_deg for p in self.pairs):.1f}° "
                         f"(mean {self.mean_angle_deg:.1f}°)")
        return "; ".join(parts)

    def summary(self) -> dict:
        """The figures as plain numbers (JSON)."""
        return {"max_position_m": self.max_position_m if np.isfinite(self.max_position_m) else None,
                "mean_position_m": self.mean_position_m,
                "max_angle_deg": self.max_angle_deg if np.isfinite(self.max_angle_deg) else None,
                "mean_angle_deg": self.mean_angle_deg, "another_tree": self.another_tree,
                "sensors": [{"a": p.a, "b": p.b, "delta_m": list(p.delta_m), "position_m": p.position_m,
                             "angle_deg": p.angle_deg} for p in self.pairs],
                "unmatched": list(self.unmatched_a) + list(self.unmatched_b),
                "tree_only_a": None if self.tree_only_a is None else [list(p) for p in self.tree_only_a],
                "tree_only_b": None if self.tree_only_b is None else [list(p) for p in self.tree_only_b]}


def layout_distance(a, b, tree_a=None, tree_b=None) -> LayoutDistance:
    """How layout ``b`` differs from layout ``a``.

    The sensors are matched one to one by an assignment (``scipy.optimize.linear_sum_assignment``)
    that minimises the sum over the matched pairs of (move / :data:`MIN_POSITION_M` + turn /
    :data:`MIN_ANGLE_DEG`) — names play no part, so the same layout with its sensors renamed or
    listed in another order is at distance 0. A move is the distance between the IR cameras'
    positions (m), a turn the angle of the rotation between their orientations (degrees).

    Parameters
    ----------
    a, b : sequence of SensorMount, or Rig
        The two layouts (any numbers of sensors: the extra ones are left unmatched).
    tree_a, tree_b : sequence of (str, str) or None
        Their calibrated pairs (e.g. ``LayoutAnalysis.calibration_pairs``, or a candidate's
        ``tree_overlaps_m``); both given, the pairs are compared through the matching.
    """
    ma = mounts_from_rig(a) if isinstance(a, Rig) else list(a)
    mb = mounts_from_rig(b) if isinstance(b, Rig) else list(b)
    Ta = [m.T_world_sensor for m in ma]
    Tb = [m.T_world_sensor for m in mb]
    move = np.array([[np.linalg.norm(tb[:3, 3] - ta[:3, 3]) for tb in Tb] for ta in Ta]).reshape(len(Ta), len(Tb))
    turn = np.array([[rotation_angle_deg(ta, tb) for tb in Tb] for ta in Ta]).reshape(len(Ta), len(Tb))
    rows, cols = linear_sum_assignment(move / MIN_POSITION_M + turn / MIN_ANGLE_DEG)
    pairs = []
    for i, j in sorted(zip(rows, cols)):
        dyaw = (mb[j].yaw_deg - ma[i].yaw_deg + 180.0) % 360.0 - 180.0
        pairs.append(SensorDifference(ma[i].name, mb[j].name, tuple(float(v) for v in Tb[j][:3, 3] - Ta[i][:3, 3]),
                                      float(turn[i, j]), float(dyaw), float(mb[j].pitch_deg - ma[i].pitch_deg)))
    only_a = only_b = None
    if tree_a is not None and tree_b is not None:
        to_a = {p.b: p.a for p in pairs}
        ea = {frozenset(e[:2]) for e in tree_a}
        eb = {frozenset(to_a.get(n, f"{n}?") for n in e[:2]) for e in tree_b}
        order = {m.name: k for k, m in enumerate(ma)}

        def sort(edges):
            return tuple(sorted((tuple(sorted(e, key=lambda n: order.get(n, len(order)))) for e in edges),
                                key=lambda e: [order.get(n, len(order)) for n in e]))
        only_a, only_b = sort(ea - eb), sort(eb - ea)
    return LayoutDistance(tuple(pairs), tuple(m.name for k, m in enumerate(ma) if k not in set(rows)),
                          tuple(m.name for k, m in enumerate(mb) if k not in set(cols)), only_a, only_b)


@dataclass(frozen=True)
class Alternative:
    """One of the layouts a search reports: ``rank`` 1 (the winner), 2, 3 …; its candidate, mounts
    and how it differs from the winner (None for the winner)."""

    rank: int
    result: CandidateResult
    mounts: tuple
    from_winner: LayoutDistance | None = None


def distinct_alternatives(result: SearchResult, count: int = ALTERNATIVES, min_position_m: float = MIN_POSITION_M,
                          min_angle_deg: float = MIN_ANGLE_DEG) -> list[Alternative]:
    """The best ``count`` layouts of ``result`` that differ meaningfully: the winner, then in rank
    order (feasible first, by coverage) each candidate whose :func:`layout_distance` from every one
    already taken is :meth:`LayoutDistance.distinct` (a sensor moved ≥ ``min_position_m`` or turned ≥
    ``min_angle_deg``, or another calibration tree). Fewer when fewer such exist among everything
    the search evaluated."""
    taken: list[Alternative] = []
    for r in result.ranked:
        mounts = tuple(result.mounts(r))
        dists = [layout_distance(t.mounts, mounts, t.result.tree_overlaps_m, r.tree_overlaps_m) for t in taken]
        if all(d.distinct(min_position_m, min_angle_deg) for d in dists):
            taken.append(Alternative(len(taken) + 1, r, mounts, dists[0] if dists else None))
            if len(taken) == count:
                break
    return taken
