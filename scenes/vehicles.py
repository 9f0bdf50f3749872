"""Procedural vehicles with exact dimensions: the paper's car and van (Table 3), and loaded meshes.

Vehicle frame: origin on the floor under the centre of the wheelbase, x forward (along the
length), y to the left, z up; ``T_world_vehicle`` places it in the world. With the identity the
vehicle stands on the world floor (z = 0), its length along world x, its near (right) side at
y = −width/2 (−0.875 m for the car, −0.95 m for the van: where the paper's rig looks).

The body is a side profile (bumpers, bonnet, windshield, roof, rear window, boot, wheel arches)
swept across the width, with its long edges rounded by quarter circles of ``edge_radius``. The
profile's roof is flat at exactly ``height``, its bumper faces are vertical at exactly the two
ends, so the body's measured height and length are the spec's, to rounding. Tyres are closed
cylinders (axis across the vehicle) touching the floor, centred at x = ±wheelbase/2. Windows are
thin single-sheet panels a few millimetres proud of the body, in glass that passes the IR;
headlamps and rear lamps are clear (front) and red (rear) lens panels on the bumper faces, just
below the bonnet and the boot, in the same way.

What the IR finds behind them (paper §4.4: windshield, side windows and lamps return no depth).
A real window lets the projector's light into a dark cabin, and a lamp lens onto a mirror
reflector that sends it along the lamp's axis; neither comes back. The body here is a closed
solid (its height, length and wheelbase are exact and tested), so the cabin cannot be carved out
of it; instead a thin panel just inside each pane, half-way between pane and paint and a seal's
width larger than the pane, stands for the cabin (``<name>_cabin``, CABIN: ≈ 0.5 % back) and one
inside each lens for the reflector (``<name>_lamp_reflectors``). In colour the panes hide them but
for the rim, which reads as the black seal around a window and the bezel around a lamp.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from calib.errors import ModelError
from calib.transforms import check_T
from scenes.geometry import SceneObject, TriangleMesh, floor
from scenes.scene import Scene
from scenes.materials import (CABIN, CAR_PAINT, GLASS, LAMP_LENS, LAMP_REFLECTOR, REAR_LAMP_LENS, RUBBER,
                              TINTED_GLASS, VAN_PAINT, Material)

__all__ = ["VehicleSpec", "CAR", "VAN", "VEHICLES", "VehicleTruth", "MeshDimensions", "build_vehicle",
           "vehicle_truth", "load_vehicle_mesh", "body_profile", "scan_scene"]

# How far windows stand off the body surface (m): enough that a ray tracer in float32 never
# confuses the pane with the paint under it, small against any measured dimension.
GLASS_OFFSET_M = 0.004
# How much larger than its pane the cabin panel is (m): a window's black seal; it also catches
# the rays that cross the pane near its edge at a slant, which would otherwise reach the paint.
SEAL_M = 0.01
# Lamps: lens size (m, capped for small bodies), their gap to the body's edges and to the top of
# the bumper face (m).
LAMP_WIDTH_M = 0.35
LAMP_HEIGHT_M = 0.11
LAMP_GAP_M = 0.03
# Clearance between a tyre and its wheel arch (m).
ARCH_GAP_M = 0.04
TYRE_SEGMENTS = 48           # a multiple of 4: the tyre has a vertex exactly on the floor
EDGE_STEPS = 4               # quarter-circle steps of the rounded long edges


@dataclass(frozen=True)
class VehicleSpec:
    """A vehicle's dimensions (metres) and proportions.

    Parameters
    ----------
    name : str
        Prefix of its scene objects' names.
    length, width, height : float
        Overall length (bumper to bumper, along x), width (body, along y, without mirrors) and
        height of the roof above the floor.
    wheelbase : float
        Distance between the front and rear axles.
    wheel_radius, tyre_width : float
        Tyre outer radius and tread width.
    ground_clearance : float
        Height of the body's underside above the floor (< wheel_radius).
    front_overhang : float
        Front axle to front bumper; the rear overhang is length − wheelbase − front_overhang.
    bonnet, windshield, roof, rear_window : float
        Horizontal runs of the bonnet, the windshield, the flat roof and the rear window, as
        fractions of the length, from the front; the boot takes the rest (≥ 0).
    belt : float
        Height of the bonnet's rear end and of the boot lid (the side windows' lower edge), as a
        fraction of ``height``.
    nose : float
        Height of the front bumper face's top edge as a fraction of ``height``.
    tail : float
        Height of the rear face's top edge as a fraction of ``height`` (≤ belt for a saloon's
        boot; ≈ the roof for a van's near-vertical back).
    edge_radius : float
        Radius of the rounded long edges of the body (m).
    side_windows : int
        Windows per side, split by pillars.
    pillar : float
        Width of the pillars between side windows (m).
    window_margin : float
        Frame of paint around each window (m).
    paint, rear_glass : Material
        Body paint; the rear window's glass (the van's is tinted).
    """

    name: str
    length: float
    width: float
    height: float
    wheelbase: float
    wheel_radius: float
    tyre_width: float
    ground_clearance: float
    front_overhang: float
    bonnet: float
    windshield: float
    roof: float
    rear_window: float
    belt: float
    nose: float
    tail: float
    edge_radius: float = 0.06
    side_windows: int = 2
    pillar: float = 0.08
    window_margin: float = 0.04
    paint: Material = field(default=CAR_PAINT)
    rear_glass: Material = field(default=GLASS)

    def __post_init__(self):
        def bad(param, value, expected):
            raise ModelError(f"vehicle '{self.name}': {param} must be {expected}, found {value}")

        for p in ("length", "width", "height", "wheelbase", "wheel_radius", "tyre_width",
                  "ground_clearance", "front_overhang", "edge_radius", "pillar", "window_margin"):
            v = getattr(self, p)
            if not np.isfinite(v) or v <= 0:
                bad(p, v, "a finite length > 0 m")
        L, W, H, r = self.length, self.width, self.height, self.wheel_radius
        R = r + ARCH_GAP_M
        if self.wheelbase >= L:
            bad("wheelbase", self.wheelbase, f"< length ({L} m)")
        if self.ground_clearance >= r:
            bad("ground_clearance", self.ground_clearance, f"< wheel_radius ({r} m)")
        if self.wheelbase <= 2 * R + 0.1:
            bad("wheelbase", self.wheelbase, f"> 2·(wheel_radius + {ARCH_GAP_M}) + 0.1 = {2 * R + 0.1:.3f} m "
                "(the wheel arches must not meet)")
        if self.front_overhang <= R + 0.05:
            bad("front_overhang", self.front_overhang, f"> wheel_radius + {ARCH_GAP_M + 0.05} = {R + 0.05:.3f} m")
        rear = L - self.wheelbase - self.front_overhang
        if rear <= R + 0.05:
            bad("front_overhang", self.front_overhang,
                f"< length − wheelbase − (wheel_radius + {ARCH_GAP_M + 0.05}) = {L - self.wheelbase - R - 0.05:.3f} m "
                f"(the rear overhang, {rear:.3f} m, must hold the rear arch)")
        if self.tyre_width >= W / 2 - self.edge_radius:
            bad("tyre_width", self.tyre_width, f"< width/2 − edge_radius = {W / 2 - self.edge_radius:.3f} m")
        for p in ("bonnet", "windshield", "roof", "rear_window"):
            v = getattr(self, p)
            if not 0 < v < 1:
                bad(p, v, "a fraction of the length in (0, 1)")
        runs = self.bonnet + self.windshield + self.roof + self.rear_window
        if runs > 1:
            bad("bonnet + windshield + roof + rear_window", round(runs, 6), "≤ 1 (fractions of the length)")
        for p in ("belt", "nose", "tail"):
            v = getattr(self, p)
            if not 0 < v < 1:
                bad(p, v, "a fraction of the height in (0, 1)")
        if self.belt * H <= 2 * r + ARCH_GAP_M:
            bad("belt", self.belt, f"> (2·wheel_radius + {ARCH_GAP_M}) / height = {(2 * r + ARCH_GAP_M) / H:.3f} "
                "(the wheel arches must stay below the bonnet)")
        if self.nose > self.belt:
            bad("nose", self.nose, f"≤ belt ({self.belt})")
        if self.edge_radius >= min(W / 4, (1 - self.belt) * H / 4):
            bad("edge_radius", self.edge_radius, f"< {min(W / 4, (1 - self.belt) * H / 4):.3f} m")
        if int(self.side_windows) != self.side_windows or self.side_windows < 1:
            bad("side_windows", self.side_windows, "an integer ≥ 1")
        if 2 * (self.window_margin + self.edge_radius) >= (1 - self.belt) * H:
            bad("window_margin", self.window_margin, f"< (1 − belt)·height/2 − edge_radius = "
                f"{(1 - self.belt) * H / 2 - self.edge_radius:.3f} m")

    @property
    def rear_overhang(self) -> float:
        """Length behind the rear axle, metres (length − wheelbase − front overhang)."""
        return self.length - self.wheelbase - self.front_overhang


# The paper's Table 3: height, length, wheelbase exactly; the rest is a plausible compact
# hatchback/saloon and a panel van (widths ≈ 1.75 and 1.90 m, 195/65 R15 and 205/65 R16 tyres).
CAR = VehicleSpec(
    "car", length=4.300, width=1.750, height=1.460, wheelbase=2.550, wheel_radius=0.317,
    tyre_width=0.195, ground_clearance=0.150, front_overhang=0.900,
    bonnet=0.24, windshield=0.15, roof=0.30, rear_window=0.17, belt=0.62, nose=0.45, tail=0.58,
    edge_radius=0.07, side_windows=2, paint=CAR_PAINT, rear_glass=GLASS)
VAN = VehicleSpec(
    "van", length=5.093, width=1.900, height=1.748, wheelbase=3.030, wheel_radius=0.336,
    tyre_width=0.205, ground_clearance=0.170, front_overhang=1.000,
    bonnet=0.10, windshield=0.12, roof=0.74, rear_window=0.03, belt=0.52, nose=0.40, tail=0.93,
    edge_radius=0.08, side_windows=3, paint=VAN_PAINT, rear_glass=TINTED_GLASS)
#: The built-in vehicles by name (``--vehicle car``).
VEHICLES = {"car": CAR, "van": VAN}


@dataclass(frozen=True)
class VehicleTruth:
    """What a measurement of the vehicle should find (for tests and reports).

    wheel_centres_world : (4, 3) — front left, front right, rear left, rear right, metres.
    """

    name: str
    height_m: float
    length_m: float
    width_m: float
    wheelbase_m: float
    wheel_centres_world: np.ndarray

    @property
    def height_mm(self) -> float:
        """Height in millimetres."""
        return self.height_m * 1000

    @property
    def length_mm(self) -> float:
        """Length in millimetres."""
        return self.length_m * 1000

    @property
    def width_mm(self) -> float:
        """Width in millimetres."""
        return self.width_m * 1000

    @property
    def wheelbase_mm(self) -> float:
        """Wheelbase in millimetres."""
        return self.wheelbase_m * 1000


@dataclass(frozen=True)
class MeshDimensions:
    """Axis-aligned extents of a mesh in its own frame (x = length, y = width, z = height), m."""

    length_m: float
    width_m: float
    height_m: float


# ---------------------------------------------------------------- profile and its geometry


def _profile_keypoints(s: VehicleSpec) -> np.ndarray:
    """The upper outline (K, 2) in (x, z), from the front bottom corner over the roof to the rear
    bottom corner. Extremes are segments (vertical bumper faces, flat roof), never lone vertices,
    so corner cutting keeps them exactly."""
    L, H = s.length, s.height
    xf = s.wheelbase / 2 + s.front_overhang   # front bumper x
    xr = xf - L
    z0 = s.ground_clearance
    zb, zn, zt = s.belt * H, s.nose * H, s.tail * H
    x1 = xf - s.bonnet * L             # bonnet's rear end (windshield base)
    x2 = x1 - s.windshield * L         # windshield top (roof front)
    x3 = x2 - s.roof * L               # roof rear
    x4 = x3 - s.rear_window * L        # rear window base (boot lid front)
    nose_run = min(0.25 * s.bonnet * L, 0.15)   # the bumper-to-bonnet rounding
    pts = [(xf, z0), (xf, zn), (xf - nose_run, zn + 0.6 * (zb - zn)), (x1, zb), (x2, H), (x3, H)]
    if zt < zb:  # a boot: rear window down to the belt, boot lid, rear face
        pts += [(x4, zb), (xr + min(0.3 * (x4 - xr), 0.10), zt), (xr, zt)]
    else:        # a van's back: vertical below a short slope from the roof; the extra point at
        # the belt (collinear) keeps corner cutting off the back's window area
        pts += [(xr, zt), (xr, zb)]
    pts += [(xr, z0)]
    return np.array(pts, dtype=np.float64)


def _chaikin_open(p: np.ndarray, iterations: int = 1) -> np.ndarray:
    """Corner cutting of an open polyline, ending points kept. Each edge keeps its middle half,
    so a vertical or horizontal edge at an extreme stays at that extreme."""
    for _ in range(iterations):
        q = [p[0]]
        for a, b in zip(p[:-1], p[1:]):
            q += [0.75 * a + 0.25 * b, 0.25 * a + 0.75 * b]
        q.append(p[-1])
        p = np.array(q)
    return p


def body_profile(spec: VehicleSpec) -> np.ndarray:
    """The body's side profile, a closed counter-clockwise polygon (N, 2) in (x, z) (x right,
    z up, seen from −y), metres: upper outline smoothed, underside at ``ground_clearance`` with
    two wheel arches of radius wheel_radius + 4 cm around the axles."""
    upper = _chaikin_open(_profile_keypoints(spec), 1)
    # The roof's and bumper faces' points are exact copies of the spec's values, not sums that
    # might round: snap them.
    H = spec.height
    upper[np.isclose(upper[:, 1], H, atol=1e-12), 1] = H
    xf = spec.wheelbase / 2 + spec.front_overhang
    xr = xf - spec.length
    upper[np.isclose(upper[:, 0], xf, atol=1e-12), 0] = xf
    upper[np.isclose(upper[:, 0], xr, atol=1e-12), 0] = xr
    z0, r = spec.ground_clearance, spec.wheel_radius
    R = r + ARCH_GAP_M
    s = np.arcsin((r - z0) / R)
    n_arc = 24
    theta = np.linspace(np.pi + s, -s, n_arc)
    bottom = []
    for xa in (-spec.wheelbase / 2, spec.wheelbase / 2):   # rear arch first: bottom runs to +x
        arc = np.stack([xa + R * np.cos(theta), r + R * np.sin(theta)], 1)
        arc[0, 1] = arc[-1, 1] = z0
        bottom.append(arc)
    # Closed CCW: underside rear → front, then the upper outline front → rear.
    return np.concatenate([bottom[0], bottom[1], upper])


def _polygon_area(p: np.ndarray) -> float:
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _ear_clip(p: np.ndarray) -> np.ndarray:
    """Triangles (n−2, 3) of a simple counter-clockwise polygon (n, 2), counter-clockwise."""
    idx = list(range(len(p)))
    tris = []

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    guard = 0
    while len(idx) > 3:
        guard += 1
        if guard > 10 * len(p) ** 2:
            raise ModelError(f"vehicle profile of {len(p)} points is not a simple polygon (cannot triangulate)")
        n = len(idx)
        for k in range(n):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % n]
            a, b, c = p[i0], p[i1], p[i2]
            if cross(a, b, c) <= 1e-15:
                continue
            inside = False
            for j in idx:
                if j in (i0, i1, i2):
                    continue
                q = p[j]
                if cross(a, b, q) >= 0 and cross(b, c, q) >= 0 and cross(c, a, q) >= 0:
                    inside = True
                    break
            if not inside:
                tris.append((i0, i1, i2))
                del idx[k]
                break
        else:
            raise ModelError(f"vehicle profile of {len(p)} points is not a simple polygon (no ear left)")
    tris.append(tuple(idx))
    return np.array(tris, dtype=np.int64)


def _inset(p: np.ndarray, d: float) -> np.ndarray:
    """The CCW polygon p moved inwards by d along each vertex's bisector (mitred offset)."""
    e_prev = p - np.roll(p, 1, axis=0)
    e_next = np.roll(p, -1, axis=0) - p
    def inward(e):
        e = e / np.linalg.norm(e, axis=1, keepdims=True)
        return np.stack([-e[:, 1], e[:, 0]], 1)       # left of the direction: inside for CCW
    n1, n2 = inward(e_prev), inward(e_next)
    m = n1 + n2
    m /= np.linalg.norm(m, axis=1, keepdims=True)
    cos_half = np.clip(np.einsum("ij,ij->i", m, n1), 0.35, 1.0)   # caps the mitre at sharp corners
    return p + m * (d / cos_half)[:, None]


def _body_mesh(spec: VehicleSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed body mesh (vertices, faces with outward normals) and its profile."""
    prof = body_profile(spec)
    n = len(prof)
    W, c = spec.width, spec.edge_radius
    # Rings across the width: quarter circles at both sides, full profile in between.
    ang = np.linspace(0, np.pi / 2, EDGE_STEPS + 1)
    side = [(W / 2 - c + c * np.sin(a), c * (1 - np.cos(a))) for a in ang]   # (|y|, inset)
    rings = [(-y, d) for y, d in side[::-1]] + [(y, d) for y, d in side]
    verts = []
    for y, d in rings:
        q = _inset(prof, d) if d > 0 else prof
        verts.append(np.stack([q[:, 0], np.full(n, y), q[:, 1]], 1))
    V = np.concatenate(verts)
    faces = []
    i = np.arange(n)
    j = (i + 1) % n
    for k in range(len(rings) - 1):
        a, b, cc, dd = k * n + i, k * n + j, (k + 1) * n + j, (k + 1) * n + i
        faces += [np.stack([a, cc, b], 1), np.stack([a, dd, cc], 1)]
    cap = _ear_clip(_inset(prof, c))
    faces.append(cap)                                           # y = −W/2: CCW seen from −y
    faces.append(cap[:, ::-1] + (len(rings) - 1) * n)           # y = +W/2
    return V, np.concatenate(faces).astype(np.int64), prof


def _tyre_mesh(radius: float, width: float, segments: int = TYRE_SEGMENTS) -> tuple[np.ndarray, np.ndarray]:
    """Closed cylinder, axis along y, centred on the origin, outward normals."""
    t = 2 * np.pi * np.arange(segments) / segments
    x, z = radius * np.cos(t), radius * np.sin(t)
    # exact extremes: cos/sin of multiples of π/2 are not exactly 0/±1 in floating point
    q = segments // 4
    x[q], x[3 * q], z[0], z[2 * q] = 0.0, 0.0, 0.0, 0.0
    x[0], x[2 * q], z[q], z[3 * q] = radius, -radius, radius, -radius
    ring_l = np.stack([x, np.full(segments, width / 2), z], 1)
    ring_r = np.stack([x, np.full(segments, -width / 2), z], 1)
    V = np.concatenate([ring_r, ring_l, [[0, -width / 2, 0], [0, width / 2, 0]]])
    i = np.arange(segments)
    j = (i + 1) % segments
    cr, cl = 2 * segments, 2 * segments + 1
    # angle t increases from +x towards +z: seen from −y that is counter-clockwise
    F = [np.stack([i, segments + j, j], 1), np.stack([i, segments + i, segments + j], 1),
         np.stack([np.full(segments, cr), i, j], 1),
         np.stack([np.full(segments, cl), segments + j, segments + i], 1)]
    return V, np.concatenate(F)


def _panel(poly3: np.ndarray) -> TriangleMesh:
    """A flat convex polygon (k, 3) as a fan of triangles (a single sheet)."""
    k = len(poly3)
    f = np.stack([np.zeros(k - 2, int), np.arange(1, k - 1), np.arange(2, k)], 1)
    return TriangleMesh(poly3, f)


def _clip_x(poly: np.ndarray, x: float, keep_above: bool) -> np.ndarray:
    """Sutherland–Hodgman clip of a convex polygon (k, 2) by the half-plane x ≥ (or ≤) x."""
    out = []
    k = len(poly)
    def inside(p):
        return p[0] >= x if keep_above else p[0] <= x
    for m in range(k):
        a, b = poly[m], poly[(m + 1) % k]
        if inside(a):
            out.append(a)
        if inside(a) != inside(b):
            t = (x - a[0]) / (b[0] - a[0])
            out.append(a + t * (b - a))
    return np.array(out)


def _clip_halfplane(poly: np.ndarray, p: np.ndarray, q: np.ndarray, d: float) -> np.ndarray:
    """Sutherland–Hodgman clip of a convex polygon (k, 2) to the left of the directed line
    p → q moved left by d (the inside of a counter-clockwise outline, shrunk by d)."""
    e = (q - p) / np.linalg.norm(q - p)
    nl = np.array([-e[1], e[0]])
    s = (poly - p) @ nl - d
    out = []
    k = len(poly)
    for m in range(k):
        a, b, sa, sb = poly[m], poly[(m + 1) % k], s[m], s[(m + 1) % k]
        if sa >= 0:
            out.append(a)
        if (sa >= 0) != (sb >= 0):
            out.append(a + sa / (sa - sb) * (b - a))
    return np.array(out)


def _line_x_at(p0, p1, z):
    """x on the line through (x, z) points p0, p1 at height z."""
    return p0[0] + (z - p0[1]) * (p1[0] - p0[0]) / (p1[1] - p0[1])


def _windows(spec: VehicleSpec) -> list[tuple[str, np.ndarray, np.ndarray, Material]]:
    """Each pane: (name, polygon (k, 3) in the vehicle frame, outward unit normal (3,), glass)."""
    kp = _profile_keypoints(spec)
    H, W, c, mg = spec.height, spec.width, spec.edge_radius, spec.window_margin
    zb = spec.belt * H
    # keypoints: 3 = windshield base, 4 = roof front, 5 = roof rear, 6 = rear window base (or
    # the van's back top)
    ws0, ws1, rf1, rw0 = kp[3], kp[4], kp[5], kp[6]
    out = []
    ymax = W / 2 - c - mg

    def sloped(p_lo, p_hi, name, material, t0=0.28, t1=0.72):
        # a panel over the middle of a sloped segment: corner cutting kept its [1/4, 3/4] exact
        d = p_hi - p_lo
        nrm = np.array([d[1], -d[0]]) / np.linalg.norm(d)       # outward of the CCW profile
        if name.endswith("windshield"):
            nrm = -nrm if nrm[0] < 0 else nrm                    # faces forward (+x)
        else:
            nrm = -nrm if nrm[0] > 0 else nrm                    # faces backward (−x)
        a = p_lo + t0 * d + GLASS_OFFSET_M * nrm
        b = p_lo + t1 * d + GLASS_OFFSET_M * nrm
        poly = np.array([[a[0], -ymax, a[1]], [a[0], ymax, a[1]], [b[0], ymax, b[1]], [b[0], -ymax, b[1]]])
        out.append((name, poly, np.array([nrm[0], 0.0, nrm[1]]), material))

    sloped(ws0, ws1, f"{spec.name}_windshield", GLASS)
    if spec.tail < spec.belt:
        sloped(rw0, rf1, f"{spec.name}_rear_window", spec.rear_glass)
    else:
        # the van's back: a pane on the rear face, between the belt and the roof
        xr = kp[-1, 0] - GLASS_OFFSET_M
        z_t = spec.tail * H
        z_lo, z_hi = zb + mg, z_t - 0.25 * (z_t - zb) - mg   # below the corner cut at the top
        poly = np.array([[xr, -ymax, z_lo], [xr, -ymax, z_hi], [xr, ymax, z_hi], [xr, ymax, z_lo]])
        out.append((f"{spec.name}_rear_window", poly, np.array([-1.0, 0.0, 0.0]), spec.rear_glass))
    # Side windows: the greenhouse between belt and roof inside the pillars, split by pillars.
    z_lo, z_hi = zb + mg, H - c - mg
    back_lo, back_hi = (rw0, rf1) if spec.tail < spec.belt else (kp[-1] + [0.25, 0], kp[-2] + [0.25, 0])
    def shift(p0, p1):
        # horizontal distance that keeps (margin + edge radius) perpendicular to a sloped line
        d = p1 - p0
        return (mg + c) * np.linalg.norm(d) / abs(d[1])
    sf, sb = shift(ws0, ws1), shift(back_lo, back_hi)
    quad = np.array([
        [_line_x_at(ws0, ws1, z_lo) - sf, z_lo], [_line_x_at(ws0, ws1, z_hi) - sf, z_hi],
        [_line_x_at(back_lo, back_hi, z_hi) + sb, z_hi], [_line_x_at(back_lo, back_hi, z_lo) + sb, z_lo]])
    # ... and inside the smoothed greenhouse (corner cuts at the roof), by (margin + edge radius)
    upper = _chaikin_open(kp, 1)
    for p, q in zip(upper[:-1], upper[1:]):
        if min(p[1], q[1]) >= z_lo:
            quad = _clip_halfplane(quad, p, q, mg + c)
    x_front, x_back = quad[:, 0].max(), quad[:, 0].min()
    nwin = int(spec.side_windows)
    span = (x_front - x_back - (nwin - 1) * spec.pillar) / nwin
    for side, ys in (("right", -1), ("left", 1)):
        y = ys * (W / 2 + GLASS_OFFSET_M)
        for w in range(nwin):
            hi = x_front - w * (span + spec.pillar)
            lo = hi - span
            p2 = _clip_x(_clip_x(quad, lo, True), hi, False)
            p3 = np.stack([p2[:, 0], np.full(len(p2), y), p2[:, 1]], 1)
            out.append((f"{spec.name}_window_{side}_{w}", p3, np.array([0.0, float(ys), 0.0]), GLASS))
    return out


def _bumper_face_top(spec: VehicleSpec, front: bool) -> float:
    """Height (m) where the vertical bumper face at the front (or rear) end of the smoothed
    outline ends."""
    upper = _chaikin_open(_profile_keypoints(spec), 1)
    x_end = spec.wheelbase / 2 + spec.front_overhang - (0 if front else spec.length)
    on = np.isclose(upper[:, 0], x_end, atol=1e-9)
    return float(upper[on, 1].max())


def _lamps(spec: VehicleSpec) -> list[tuple[str, np.ndarray, np.ndarray, Material]]:
    """Headlamps and rear lamps, as :func:`_windows`: lens panels on the vertical bumper faces,
    near the body's sides, their top ``LAMP_GAP_M`` below the face's top (and below the belt,
    under a van's rear window)."""
    W, c, z0 = spec.width, spec.edge_radius, spec.ground_clearance
    xf = spec.wheelbase / 2 + spec.front_overhang
    out = []
    for front in (True, False):
        top = min(_bumper_face_top(spec, front), spec.belt * spec.height) - LAMP_GAP_M
        h = min(LAMP_HEIGHT_M, 0.5 * (top - z0))
        y_out = W / 2 - c - LAMP_GAP_M
        w = min(LAMP_WIDTH_M, 0.3 * y_out)
        sx = 1.0 if front else -1.0
        x = (xf if front else xf - spec.length) + sx * GLASS_OFFSET_M
        kind, material = ("headlamp", LAMP_LENS) if front else ("rear_lamp", REAR_LAMP_LENS)
        for side, sy in (("left", 1.0), ("right", -1.0)):
            ys = np.array([y_out - w, y_out]) * sy
            poly = np.array([[x, ys[0], top - h], [x, ys[1], top - h], [x, ys[1], top], [x, ys[0], top]])
            out.append((f"{spec.name}_{kind}_{side}", poly, np.array([sx, 0.0, 0.0]), material))
    return out


def _grown(poly3: np.ndarray, normal: np.ndarray, d: float) -> np.ndarray:
    """A flat convex polygon (k, 3) with normal (3,) grown outwards in its plane by d (m)."""
    u = np.cross(normal, [0.0, 0.0, 1.0] if abs(normal[2]) < 0.9 else [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    o = poly3.mean(0)
    p2 = np.stack([(poly3 - o) @ u, (poly3 - o) @ v], 1)
    flip = _polygon_area(p2) < 0
    q = _inset(p2[::-1] if flip else p2, -d)
    q = q[::-1] if flip else q
    return o + q[:, :1] * u + q[:, 1:] * v


def _behind(panes, name: str, material: Material, grow_m: float, T: np.ndarray) -> SceneObject:
    """One object of panels half-way between each pane and the body, ``grow_m`` larger: what
    the IR finds behind the panes (the module docstring)."""
    verts, faces = [], []
    for _, poly, n, _ in panes:
        q = _grown(poly, n, grow_m) - 0.5 * GLASS_OFFSET_M * n
        k = len(q)
        faces.append(np.stack([np.zeros(k - 2, int), np.arange(1, k - 1), np.arange(2, k)], 1) + sum(map(len, verts)))
        verts.append(q)
    return SceneObject(name, TriangleMesh(np.concatenate(verts), np.concatenate(faces)), material, T)


# ---------------------------------------------------------------- public API


def _check_pose(T_world_vehicle) -> np.ndarray:
    return np.eye(4) if T_world_vehicle is None else check_T(T_world_vehicle, "T_world_vehicle")


def _wheel_centres(spec: VehicleSpec) -> np.ndarray:
    """(4, 3) in the vehicle frame: front left, front right, rear left, rear right."""
    yt = spec.width / 2 - spec.edge_radius / 2 - spec.tyre_width / 2
    xa = spec.wheelbase / 2
    r = spec.wheel_radius
    return np.array([[xa, yt, r], [xa, -yt, r], [-xa, yt, r], [-xa, -yt, r]], dtype=np.float64)


def build_vehicle(spec: VehicleSpec, T_world_vehicle: np.ndarray | None = None) -> list[SceneObject]:
    """The vehicle as triangle-mesh scene objects.

    Parameters
    ----------
    spec : VehicleSpec
    T_world_vehicle : ndarray (4, 4) or None
        Places the vehicle frame (origin on the floor under the wheelbase's centre, x forward,
        z up) in the world; None: the identity.

    Returns
    -------
    list of SceneObject
        ``<name>_body`` (closed, outward normals, ``spec.paint``), ``<name>_tyre_{fl,fr,rl,rr}``
        (RUBBER), ``<name>_windshield``, ``<name>_window_{left,right}_<i>`` (GLASS),
        ``<name>_rear_window`` (``spec.rear_glass``), ``<name>_headlamp_{left,right}``
        (LAMP_LENS), ``<name>_rear_lamp_{left,right}`` (REAR_LAMP_LENS), and what the IR finds
        behind them: ``<name>_cabin`` (CABIN) and ``<name>_lamp_reflectors`` (LAMP_REFLECTOR)
        (module docstring). Every mesh is in the vehicle frame and carries ``T_world_vehicle``.
    """
    T = _check_pose(T_world_vehicle)
    V, F, _ = _body_mesh(spec)
    objs = [SceneObject(f"{spec.name}_body", TriangleMesh(V, F), spec.paint, T)]
    tv, tf = _tyre_mesh(spec.wheel_radius, spec.tyre_width)
    for tag, ctr in zip(("fl", "fr", "rl", "rr"), _wheel_centres(spec)):
        objs.append(SceneObject(f"{spec.name}_tyre_{tag}", TriangleMesh(tv + ctr, tf), RUBBER, T))
    windows, lamps = _windows(spec), _lamps(spec)
    for name, poly, _, mat in windows + lamps:
        objs.append(SceneObject(name, _panel(poly), mat, T))
    objs.append(_behind(windows, f"{spec.name}_cabin", CABIN, SEAL_M, T))
    objs.append(_behind(lamps, f"{spec.name}_lamp_reflectors", LAMP_REFLECTOR, 0.5 * SEAL_M, T))
    return objs


def vehicle_truth(spec: VehicleSpec, T_world_vehicle: np.ndarray | None = None) -> VehicleTruth:
    """The true dimensions (the spec's: height above the floor, bumper-to-bumper length, width,
    wheelbase) and the world positions of the four wheel centres (front left, front right,
    rear left, rear right)."""
    T = _check_pose(T_world_vehicle)
    c = _wheel_centres(spec) @ T[:3, :3].T + T[:3, 3]
    return VehicleTruth(spec.name, spec.height, spec.length, spec.width, spec.wheelbase, c)


#: A vehicle's length (its longest side), metres: outside this a mesh's units are not metres.
VEHICLE_LENGTH_RANGE_M = (0.3, 40.0)
#: A mesh file's length unit → metres (``load_vehicle_mesh(units=…)``).
MESH_UNITS_M = {"m": 1.0, "cm": 0.01, "mm": 0.001}


def _check_vehicle_units(path: Path, ext: np.ndarray, length_range_m=VEHICLE_LENGTH_RANGE_M) -> None:
    """Refuse a mesh whose size says it is not in metres (a car in millimetres is 4300 m long,
    and sampling it at centimetres would take hundreds of GiB)."""
    size = float(np.max(ext))
    lo, hi = length_range_m
    if not np.isfinite(size) or not lo <= size <= hi:
        dims = " × ".join(f"{e:.4g}" for e in ext)
        hint = ("; if it is in millimetres, scale it by 0.001" if size > hi * 10 else
                "; if it is in centimetres, scale it by 0.01" if size > hi else "")
        raise ModelError(f"vehicle mesh file '{path}' is {dims} units (x, y, z): expected metres, a vehicle "
                         f"{lo:g}–{hi:g} m long{hint}")


def load_vehicle_mesh(path, material: Material = CAR_PAINT, T: np.ndarray | None = None,
                      name: str | None = None, units: str = "m",
                      length_range_m: tuple | None = VEHICLE_LENGTH_RANGE_M) -> tuple[SceneObject, MeshDimensions]:
    """Load a vehicle mesh (OBJ, PLY, GLB, STL… anything trimesh reads) as one scene object.

    Parameters
    ----------
    path : str or Path
        The file; its units are taken as metres, its frame as the vehicle frame (x length,
        z up).
    material : Material
    T : ndarray (4, 4) or None
        T_world_vehicle for the object; None: the identity.
    name : str or None
        Object name; None: the file's stem.
    units : str
        The file's length unit, a key of :data:`MESH_UNITS_M` ("m", "cm", "mm"): its vertices
        are scaled to metres.
    length_range_m : (float, float) or None
        The longest side (m, after scaling) must lie in it; None: the caller checks it.

    Returns
    -------
    (SceneObject, MeshDimensions)
        The object and its axis-aligned extents in its own frame (length along x, width y,
        height z), metres.

    Raises
    ------
    ModelError
        The file is missing, cannot be read as a mesh, holds no triangles, or is not in metres
        (its longest side outside :data:`VEHICLE_LENGTH_RANGE_M`; the message names the file).
    """
    import trimesh

    p = Path(path)
    if not p.is_file():
        raise ModelError(f"vehicle mesh file '{p}' does not exist (expected an OBJ/PLY/GLB mesh)")
    try:
        mesh = trimesh.load(str(p), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many kinds for unreadable files
        raise ModelError(f"vehicle mesh file '{p}' cannot be read as a mesh: {exc}") from exc
    if units not in MESH_UNITS_M:
        raise ModelError(f"vehicle mesh file '{p}': expected units one of {list(MESH_UNITS_M)}, found {units!r}")
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))))
    verts = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64) * MESH_UNITS_M[units]
    if faces.ndim != 2 or len(faces) == 0 or len(verts) == 0:
        raise ModelError(f"vehicle mesh file '{p}' holds no triangles (expected a triangle mesh, "
                         f"found {len(verts)} vertices and {len(faces)} faces)")
    ext = verts.max(0) - verts.min(0)
    if length_range_m is not None:
        _check_vehicle_units(p, ext, length_range_m)
    obj = SceneObject(name or p.stem, TriangleMesh(verts, faces), material, _check_pose(T))
    return obj, MeshDimensions(float(ext[0]), float(ext[1]), float(ext[2]))


def scan_scene(vehicle, T_world_vehicle: np.ndarray | None = None, floor_size_m: float = 30.0) -> Scene:
    """The scene of a vehicle scan (paper §4.4, Fig. 8): the vehicle on a concrete floor, room
    light only (no lamps: the projectors do the work).

    Parameters
    ----------
    vehicle : VehicleSpec or sequence of SceneObject
        A built-in or user spec (built with :func:`build_vehicle`), or objects already built
        (e.g. from :func:`load_vehicle_mesh`).
    T_world_vehicle : ndarray (4, 4) or None
        Where a spec's vehicle stands; None: the identity (the paper's layout, ``scenes.paper_rig``).
        Ignored for objects already built.
    floor_size_m : float
        Side of the square floor (m), large enough to hold the vehicle and the rig.
    """
    objs = build_vehicle(vehicle, T_world_vehicle) if isinstance(vehicle, VehicleSpec) else list(vehicle)
    return Scene((floor(floor_size_m),) + tuple(objs), ())
