"""The layout planner's pictures (PNG, matplotlib's Agg backend), drawn from a
:class:`planner.analysis.LayoutAnalysis`.

* :func:`layout_from_above` — the rig from above: each sensor's field of view within the working
  range coloured by its time slot, the vehicle's roof faded and its sides and ends as bands along
  the outline, coloured by how many sensors see them, the pairs calibrated with their overlap
  sizes, the board placements, and in red what fails: sensors not linked to the reference, pairs
  that cannot be calibrated, sensors standing in another's view;
* :func:`coverage_views` — each face of the vehicle (its sides, ends and top) seen square on,
  coloured by how many sensors see it, with the face's coverage;
* :func:`sensor_coverage_views` — per sensor, the vehicle in its own IR image, coloured by depth
  on that sensor's own scale (grey: seen but outside the working range);
* :func:`noise_map` — every face something sees (sides, ends, top) coloured by the predicted
  depth noise σ(z) of the best sensor.

Two palettes that never share a colour: how many sensors see a part is a sequential blue
(:data:`COUNT_COLOURS`, light grey for none), the time slots are qualitative hues with no blue
(:data:`SLOT_COLOURS`), and red (:data:`PROBLEM_COLOUR`) is kept for what the layout misses.
Each ``*_figure`` function returns the matplotlib figure (its panels' axes carry the face or
sensor as their label), the function without the suffix writes it as PNG.

Surface samples are drawn as dots sized to the sample spacing (``an.vehicle.spacing_m``), so the
surface reads as filled at any spacing without the dots hiding one another.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from calib.atomic import atomic_write_bytes
from calib.rig import Rig
from calib.transforms import invert_T, transform_points
from planner.analysis import FACES, WHEEL_NAMES

__all__ = ["layout_from_above", "coverage_views", "sensor_coverage_views", "noise_map",
           "layout_from_above_figure", "coverage_views_figure", "sensor_coverage_views_figure", "noise_map_figure",
           "noise_map_faces",
           "COUNT_COLOURS", "UNSEEN_COLOUR", "SLOT_COLOURS", "PLACEMENT_COLOURS", "PROBLEM_COLOUR", "pyplot",
           "save_png", "fov_wedge"]

#: Colours of the time slots (slot i gets SLOT_COLOURS[i % len]): qualitative, with no blue (the
#: coverage's) and no red (the problems').
SLOT_COLOURS = ("tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:olive")
#: What the layout misses (a sensor not linked, a pair that cannot be calibrated, a sensor in
#: another's view) is drawn in this colour and nothing else is.
PROBLEM_COLOUR = "red"


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display needed), imported on first use."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def save_png(fig, path) -> Path:
    """Write the figure as PNG atomically (a reader never sees half a file)."""
    import io
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    pyplot().close(fig)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, buf.getvalue())
    return path


def fov_wedge(rig: Rig, name: str, near_m: float, far_m: float, n: int = 24) -> np.ndarray:
    """The sensor's horizontal field of view between ``near_m`` and ``far_m`` (z in its IR frame),
    on the plane of its optical axis, as a closed (x, y) world polygon (M, 2)."""
    k = rig.kinect(name).ir
    T = rig.T_world_sensor(name)
    u = np.linspace(0.0, k.width - 1.0, n)
    px = np.stack([u, np.full(n, k.cy)], 1)
    far = k.backproject(px, np.full(n, far_m), undistort=True)
    near = k.backproject(px[::-1], np.full(n, near_m), undistort=True)
    pts = transform_points(T, np.concatenate([far, near]))
    return pts[:, :2]


#: The faces drawn square on, each in a panel of its own (the wheels and the underside are not).
PANEL_FACES = ("side −y", "side +y", "end +x", "end −x", "top")

#: Colours of a surface sample seen in range by 0, 1, 2 and 3 or more sensors: a sequential blue
#: (matplotlib's "Blues"), light grey for none.
COUNT_COLOURS = ("0.86", "#9ecae1", "#4292c6", "#08306b")
#: Colour of what no sensor sees (in range) where the colour stands for a value (depth, noise).
UNSEEN_COLOUR = "0.82"
#: Colour of what a sensor sees outside the working range (in its own image).
OUT_OF_RANGE_COLOUR = "0.55"

# Orthographic views of the faces, as seen from outside the vehicle: (face, world axes drawn
# across and up, whether the across axis runs right to left, axis labels).
_FACE_VIEWS = {
    "side −y": ((0, 2), False, ("world x (m)", "z above the floor (m)")),
    "side +y": ((0, 2), True, ("world x (m), right to left", "z above the floor (m)")),
    "end +x": ((1, 2), False, ("world y (m)", "z above the floor (m)")),
    "end −x": ((1, 2), True, ("world y (m), right to left", "z above the floor (m)")),
    "top": ((0, 1), False, ("world x (m)", "world y (m)")),
}


# --------------------------------------------------------------------------- helpers


def _count_cmap():
    """Discrete colour map and norm of the sensor count: 0, 1, 2, 3+."""
    from matplotlib.colors import BoundaryNorm, ListedColormap
    cmap = ListedColormap(COUNT_COLOURS)
    return cmap, BoundaryNorm([-0.5, 0.5, 1.5, 2.5, 3.5], cmap.N)


def _count_colourbar(fig, ax, **kw):
    """A colour bar of the sensor count (0, 1, 2, 3+) beside ``ax`` (one axes or several)."""
    from matplotlib.cm import ScalarMappable
    cmap, norm = _count_cmap()
    cb = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax, ticks=[0, 1, 2, 3], **kw)
    cb.ax.set_yticklabels(["0 (unseen)", "1", "2", "3+"])
    cb.set_label("sensors that see it in range")
    return cb


def _points_per_unit(ax) -> float:
    """Typographic points per data unit along x of ``ax`` once its aspect is applied."""
    ax.apply_aspect()
    width_pt = ax.get_position().width * ax.figure.get_figwidth() * 72.0
    x0, x1 = ax.get_xlim()
    return width_pt / max(abs(x1 - x0), 1e-12)


def _dot_size(ax, spacing: float, lo: float = 0.15, hi: float = 25.0):
    """Scatter marker size (pt²) of a dot about ``spacing`` data units across (scalar or array)."""
    d = np.asarray(spacing, dtype=np.float64) * _points_per_unit(ax)
    return np.clip(d * d, lo, hi)


def _frame(ax, xy: np.ndarray, pad: float = 0.1) -> None:
    """Limits around the points ``xy`` (M, 2) with ``pad`` of their span on each side, equal aspect."""
    lo, hi = np.nanmin(xy, axis=0), np.nanmax(xy, axis=0)
    p = pad * max(float(np.max(hi - lo)), 1e-3)
    ax.set_xlim(lo[0] - p, hi[0] + p)
    ax.set_ylim(lo[1] - p, hi[1] + p)
    ax.set_aspect("equal")


def _face_panel(ax, an, face: str, values: np.ndarray, mask_extra=None, **scatter_kw):
    """Draw one face square on: the samples of ``face``, far first (painter's order), coloured by
    ``values``; returns the mask of the samples drawn (empty: a note instead)."""
    vg = an.vehicle
    (i, j), flipped, (xl, yl) = _FACE_VIEWS[face]
    m = vg.face == FACES.index(face)
    if mask_extra is not None:
        m &= mask_extra
    ax.set_xlabel(xl, fontsize=8)
    ax.set_ylabel(yl, fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.25)
    ax.set_label(face)
    if not m.any():
        ax.text(0.5, 0.5, "no samples on this face", transform=ax.transAxes, ha="center", va="center")
        return m
    p = vg.points[m]
    _frame(ax, p[:, [i, j]], pad=0.05)
    if flipped:
        ax.invert_xaxis()
    # depth along the view direction (towards the viewer, outside the face): far first
    k = ({0, 1, 2} - {i, j}).pop()
    towards = p[:, k] * (-1.0 if face in ("side −y", "end −x") else 1.0)
    order = np.argsort(towards)
    v = np.asarray(values)[m][order]
    ax.scatter(p[order, i], p[order, j], c=v, s=_dot_size(ax, 1.6 * vg.spacing_m, hi=36.0), marker="s", linewidths=0,
               **scatter_kw)
    return m


# --------------------------------------------------------------------------- the figures


def layout_from_above(an, path, title: str | None = None) -> Path:
    """The rig around the vehicle from above (world x, y; metres), written as PNG.

    Each sensor's horizontal field of view between the working range's near and far depth is a
    wedge in its time slot's colour; the sensor is a square with an arrow along its optical axis
    (its horizontal part) and its name. The vehicle's outline (convex footprint); its roof's
    samples faded, and its sides and ends as bands along the outline, each part of a band in the
    colour of how many sensors see most of that stretch of the face in range, labelled with the
    face's coverage (:func:`_face_bands`), so the roof never hides the sides. The pairs calibrated
    are dashed lines labelled with their overlap size; each calibrated pair's recommended board
    placements (``an.board_placements``: held in the empty bay) are short bars, numbered, one
    colour per pair. In red (:data:`PROBLEM_COLOUR`): a sensor no calibratable chain links to the
    reference ("not linked"), a pair with such a sensor that overlaps but cannot be calibrated,
    with why ("not calibratable: …"), and an arrow from a sensor to one standing in its view ("in K1's
    view").

    Parameters
    ----------
    an : planner.analysis.LayoutAnalysis
        From :func:`planner.analysis.analyse_layout`.
    path : str or Path
        PNG to write.
    title : str, optional
        Defaults to the rig, the vehicle and the coverage.

    Returns
    -------
    Path
        ``path``.
    """
    return save_png(layout_from_above_figure(an, title), path)


def _why_short(bp) -> str:
    """A pair's board failure (:class:`planner.overlap.BoardPositions`) in a few words."""
    if bp.tried == 0:
        return "no board faces both"
    first = f"{bp.reasons[0][0]}, " if bp.reasons else ""
    return f"{first}board fits {len(bp.centres)} of {bp.tried}"


def _face_bands(ax, an, width_m: float = 0.16, gap_m: float = 0.03, bin_m: float = 0.1) -> None:
    """The sides and ends of the vehicle as bands just outside its outline from above: the face cut
    into stretches ``bin_m`` long along it, each stretch in the count colour of the area-weighted
    median of min(sensors, 3) over its samples (what most of that stretch, bottom to top, gets),
    and the face's coverage written at the band's end."""
    from matplotlib.collections import PolyCollection
    vg = an.vehicle
    cmap, norm = _count_cmap()
    lo, hi = vg.footprint_xy.min(0), vg.footprint_xy.max(0)
    c = np.minimum(an.count, 3)
    polys, values = [], []
    for face, axis, side in (("side −y", 0, -1), ("side +y", 0, +1), ("end +x", 1, +1), ("end −x", 1, -1)):
        m = vg.face == FACES.index(face)
        if not m.any():
            continue
        along, w, v = vg.points[m, axis], vg.area_m2[m], c[m]
        edges = np.arange(along.min(), along.max() + bin_m, bin_m)
        k = np.clip(np.digitize(along, edges) - 1, 0, len(edges) - 1)
        inner = (hi if side > 0 else lo)[1 - axis] + side * gap_m
        outer = inner + side * width_m
        for b in np.unique(k):
            sel = k == b
            o = np.argsort(v[sel], kind="stable")
            cw = np.cumsum(w[sel][o])
            med = v[sel][o][min(np.searchsorted(cw, 0.5 * cw[-1]), len(cw) - 1)]
            a0, a1 = edges[b], min(edges[b] + bin_m, along.max())
            quad = [(a0, inner), (a1, inner), (a1, outer), (a0, outer)]
            polys.append([(q[0], q[1]) if axis == 0 else (q[1], q[0]) for q in quad])
            values.append(med)
        share = an.coverage_by_face.get(face, 0.0)
        text_at = outer + side * 0.06
        mid = 0.5 * (along.min() + along.max())
        xy = (mid, text_at) if axis == 0 else (text_at, mid)
        ax.text(*xy, f"{face} {100 * share:.0f} %", fontsize=7, ha="center", va="center", zorder=6,
                rotation=0 if axis == 0 else 90, color="0.15",
                bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.8))
    if polys:
        ax.add_collection(PolyCollection(polys, array=np.asarray(values, dtype=float), cmap=cmap, norm=norm,
                                         edgecolors="none", zorder=3))


def layout_from_above_figure(an, title: str | None = None):
    """The figure of :func:`layout_from_above` (a matplotlib Figure, one axes labelled "above"
    and the count's colour bar)."""
    plt = pyplot()
    from matplotlib.patches import Patch
    rig, vg = an.rig, an.vehicle
    near, far = an.range_m
    slot_of = {s: i for i, slot in enumerate(an.slots) for s in slot}
    unlinked = set(an.unlinked)
    fig, ax = plt.subplots(figsize=(10, 7.5))
    ax.set_label("above")
    extent = [vg.footprint_xy]
    wedges = {}
    for name in rig.names:
        wedges[name] = w = fov_wedge(rig, name, near, far)
        extent.append(w)
        T = rig.T_world_sensor(name)
        z = T[:2, 2] / max(np.linalg.norm(T[:2, 2]), 1e-9)
        extent.append(np.stack([T[:2, 3], T[:2, 3] - 0.5 * z]))     # room for the labels behind it
    _frame(ax, np.concatenate(extent), pad=0.06)
    _count_colourbar(fig, ax, shrink=0.6, pad=0.02, aspect=25)

    def slot_colour(name):
        return SLOT_COLOURS[slot_of.get(name, 0) % len(SLOT_COLOURS)]

    for name in rig.names:
        w = wedges[name]
        ax.fill(w[:, 0], w[:, 1], color=slot_colour(name), alpha=0.13, lw=0, zorder=1)
        ax.plot(*np.vstack([w, w[:1]]).T, color=slot_colour(name), lw=0.7, zorder=1)

    o = np.vstack([vg.footprint_xy, vg.footprint_xy[:1]])
    ax.plot(o[:, 0], o[:, 1], "k-", lw=1.4, zorder=3)
    cmap, norm = _count_cmap()
    # from above only the roof (and the oblique glass and bonnet): faded, so that what lies on top
    # (placements, labels) reads; the sides and ends are the bands along the outline
    roof = np.isin(vg.face, [FACES.index("top"), FACES.index("other")])
    idx = np.nonzero(roof)[0]
    idx = idx[np.argsort(np.minimum(an.count[idx], 3), kind="stable")]     # unseen first, seen on top
    ax.scatter(vg.points[idx, 0], vg.points[idx, 1], c=np.minimum(an.count[idx], 3), cmap=cmap, norm=norm,
               s=_dot_size(ax, vg.spacing_m, hi=6.0), marker=".", linewidths=0, alpha=0.45, zorder=2)
    _face_bands(ax, an)

    pos = {n: rig.T_world_sensor(n)[:2, 3] for n in rig.names}
    for a, b in an.calibration_pairs:
        pa, pb = pos[a], pos[b]
        ax.plot([pa[0], pb[0]], [pa[1], pb[1]], "k--", lw=0.9, zorder=4)
        mid = 0.5 * (pa + pb)
        ax.text(mid[0], mid[1], f"{an.overlap(a, b).size_m:.2f} m", ha="center", va="center", fontsize=8, zorder=6,
                bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="0.4", lw=0.5, alpha=0.9))
    bad_pairs = [(k, bp) for k, bp in an.boards.items() if not bp.calibratable and (set(k) & unlinked)]
    for (a, b), bp in bad_pairs:
        pa, pb = pos[a], pos[b]
        ax.plot([pa[0], pb[0]], [pa[1], pb[1]], ls="--", color=PROBLEM_COLOUR, lw=1.4, zorder=4)
        mid = 0.5 * (pa + pb)
        ax.text(mid[0], mid[1], f"not calibratable:\n{_why_short(bp)}", ha="center", va="center", fontsize=7,
                color=PROBLEM_COLOUR, zorder=6,
                bbox=dict(boxstyle="round,pad=0.2", fc="white", ec=PROBLEM_COLOUR, lw=0.6, alpha=0.9))
    in_view_of: dict = {}
    for iv in an.in_view:
        pa, pb = pos[iv.viewer], pos[iv.sensor]
        ax.annotate("", xy=(pb[0], pb[1]), xytext=(pa[0], pa[1]), zorder=6,
                    arrowprops=dict(arrowstyle="-|>", color=PROBLEM_COLOUR, lw=1.0, ls=":", shrinkA=6, shrinkB=7))
        in_view_of.setdefault(iv.sensor, []).append(f"{iv.viewer}'s")

    handles_placements = _draw_placements(ax, an, plt)

    for name in rig.names:
        bad = name in unlinked
        colour = PROBLEM_COLOUR if bad else slot_colour(name)
        T = rig.T_world_sensor(name)
        p, z = T[:2, 3], T[:2, 2]
        ax.plot(p[0], p[1], "s", color=colour, mec="k", mew=0.6, ms=11 if bad else 9, zorder=7)
        ax.annotate("", xy=(p[0] + 0.5 * z[0], p[1] + 0.5 * z[1]), xytext=(p[0], p[1]), zorder=7,
                    arrowprops=dict(arrowstyle="-|>", color=colour, lw=1.5))
        zn = np.linalg.norm(z)
        back = -z / zn if zn > 0.2 else np.array([0.0, -1.0])      # label behind the sensor
        # the name, and in red below it what is wrong with the sensor, away from the sensor
        va = "top" if back[1] < -0.5 else "bottom" if back[1] > 0.5 else "center"
        ha = "right" if back[0] < -0.5 else "left" if back[0] > 0.5 else "center"
        at = p + 0.2 * back
        ax.text(at[0], at[1], name, ha=ha, va=va, fontsize=9, fontweight="bold", zorder=7,
                color=PROBLEM_COLOUR if bad else "k")
        lonely = bad and not any(name in k for k in an.neighbour_pairs)
        notes = (["not linked: overlaps nobody" if lonely else "not linked"] if bad else []) + (
            [f"in {' and '.join(in_view_of[name])} view"] if name in in_view_of else [])
        if notes:
            lines = "\n".join(notes)
            ax.annotate(lines, at, xytext=(0, -12 if va != "bottom" else 12), textcoords="offset points",
                        ha=ha, va="top" if va != "bottom" else "bottom", fontsize=7, color=PROBLEM_COLOUR,
                        zorder=7, bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.85))

    handles = [Patch(fc=SLOT_COLOURS[i % len(SLOT_COLOURS)], alpha=0.5, ec=SLOT_COLOURS[i % len(SLOT_COLOURS)],
                     label=f"slot {i + 1}: {', '.join(s)}") for i, s in enumerate(an.slots)]
    handles += handles_placements
    handles.append(plt.Line2D([], [], color="k", lw=1.4, label=f"{vg.name} outline; sides and ends as bands"))
    if an.calibration_pairs:
        handles.append(plt.Line2D([], [], color="k", ls="--", lw=0.9, label="pair calibrated (overlap size)"))
    if unlinked:
        handles.append(plt.Line2D([], [], color=PROBLEM_COLOUR, marker="s", mec="k", lw=0,
                                  label="not linked to the reference"))
    if bad_pairs:
        handles.append(plt.Line2D([], [], color=PROBLEM_COLOUR, ls="--", lw=1.4, label="overlaps, not calibratable"))
    if an.in_view:
        handles.append(plt.Line2D([], [], color=PROBLEM_COLOUR, ls=":", lw=1.0, marker=">", markersize=4,
                                  label="stands in that sensor's view"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.0, -0.09), ncol=3, fontsize=8, frameon=False,
              title=f"fields of view {near:g}–{far:g} m, by time slot", title_fontsize=8, alignment="left")
    ax.set_xlabel("world x (m)")
    ax.set_ylabel("world y (m)")
    ax.grid(alpha=0.3)
    ax.set_title(title or f"{rig.name} around the {vg.name}: coverage {100 * an.coverage:.1f} %")
    return fig


def _wheel_shares(an) -> dict:
    """Wheel (:data:`planner.analysis.WHEEL_NAMES`) → the share of its samples' area of the
    wheels face seen in range, each sample given to the nearest wheel centre; empty without
    wheel positions (a mesh file)."""
    vg = an.vehicle
    if vg.wheel_centres_m is None:
        return {}
    m = vg.face == FACES.index("wheels")
    p, a, ok = vg.points[m], vg.area_m2[m], an.count[m] > 0
    nearest = np.argmin(np.linalg.norm(p[:, None, :2] - np.asarray(vg.wheel_centres_m)[None, :, :2], axis=2), axis=1)
    return {w: float(a[(nearest == i) & ok].sum() / a[nearest == i].sum()) if np.any(nearest == i) else 0.0
            for i, w in enumerate(WHEEL_NAMES)}


def _faces_apart_note(ax, an) -> None:
    """The faces no panel draws (the wheels, the underside), their areas and shares, as text in
    ``ax``."""
    vg = an.vehicle
    area, seen = vg.face_area_m2(), an.face_seen_m2()
    lines = [f"of the reachable surface, {vg.reachable_area_m2:.1f} m²:", f"{100 * an.coverage:.1f} % seen", ""]
    if area.get("wheels"):
        share = seen["wheels"] / area["wheels"]
        lines.append(f"wheels (tyres, arch interiors): {area['wheels']:.2f} m², {100 * share:.1f} % seen")
        lines += [f"    {w}: {100 * v:.0f} % seen" for w, v in _wheel_shares(an).items()]
    if area.get("underside"):
        lines.append(f"underside, facing the floor: {area['underside']:.2f} m², unreachable")
    ax.axis("off")
    ax.text(0.02, 0.95, "\n".join(lines), va="top", ha="left", fontsize=10, transform=ax.transAxes)


#: Colours of the board placements, one per calibrated pair (apart from the slots' and the coverage's).
PLACEMENT_COLOURS = ("black", "darkgoldenrod", "darkviolet", "teal", "saddlebrown", "deeppink")


def _draw_placements(ax, an, plt) -> list:
    """Each calibrated pair's recommended board placements (``an.board_placements``) from above: the
    sheet's width as a short bar at its centre with a tick toward its printed side, numbered in the
    order to hold them (one label per spot: "2,6" for two heights there), one colour per pair;
    returns the legend's handles."""
    handles = []
    for i, (pair, pls) in enumerate(an.board_placements.items()):
        colour = PLACEMENT_COLOURS[i % len(PLACEMENT_COLOURS)]
        spots: dict = {}                      # one label per spot: placements at several heights
        for k, p in enumerate(pls):
            c = np.asarray(p.centre_m[:2])
            f = p.facing_world[:2]
            fn = np.linalg.norm(f)
            f = f / fn if fn > 1e-6 else np.array([0.0, -1.0])
            across = np.array([-f[1], f[0]]) * 0.21                   # half the A3 sheet's width
            ax.plot([c[0] - across[0], c[0] + across[0]], [c[1] - across[1], c[1] + across[1]], color=colour,
                    lw=1.6, zorder=5, solid_capstyle="butt")
            ax.plot([c[0], c[0] + 0.12 * f[0]], [c[1], c[1] + 0.12 * f[1]], color=colour, lw=0.9, zorder=5)
            key = (round(float(c[0]), 1), round(float(c[1]), 1))
            spots.setdefault(key, (c - 0.1 * f, []))[1].append(str(k + 1))
        for at, numbers in spots.values():
            ax.text(at[0], at[1], ",".join(numbers), color=colour, fontsize=5, ha="center", va="center", zorder=5)
        if pls:
            handles.append(plt.Line2D([], [], color=colour, lw=1.6,
                                      label=f"board placements ({pair[0]}, {pair[1]}), empty bay"))
    return handles


def coverage_views(an, path) -> Path:
    """The vehicle's faces seen square on, coloured by how many sensors see each part in range,
    written as PNG.

    Panels: ``side −y``, ``side +y``, ``end +x``, ``end −x`` and ``top`` (the faces of
    :data:`planner.analysis.FACES`, by surface normal), each seen from outside the vehicle (the far
    side and the rear end mirrored so), each drawing only that face's samples (the wheels are a
    face of their own, never drawn over a side or an end) far first, titled with its share of area
    covered (``an.coverage_by_face``); the wheels and the underside, which no panel draws, in words.

    Parameters
    ----------
    an : planner.analysis.LayoutAnalysis
    path : str or Path
        PNG to write.

    Returns
    -------
    Path
    """
    return save_png(coverage_views_figure(an), path)


def coverage_views_figure(an):
    """The figure of :func:`coverage_views`; each face's axes is labelled with the face."""
    plt = pyplot()
    fig, axes = plt.subplots(3, 2, figsize=(12, 9.5))
    faces = PANEL_FACES
    layout = {"side −y": axes[0, 0], "side +y": axes[0, 1], "end +x": axes[1, 0], "end −x": axes[1, 1],
              "top": axes[2, 0]}
    _faces_apart_note(axes[2, 1], an)
    cmap, norm = _count_cmap()
    # the colour bar takes its room from every panel, the note's too (else it lies over the note)
    _count_colourbar(fig, list(axes.ravel()), shrink=0.6, pad=0.03)
    c = np.minimum(an.count, 3)
    for face in faces:
        ax = layout[face]
        _face_panel(ax, an, face, c, cmap=cmap, norm=norm)
        share = an.coverage_by_face.get(face)
        ax.set_title(f"{face}: " + (f"{100 * share:.1f} % covered" if share is not None else "no surface"),
                     fontsize=10)
    fig.suptitle(f"{an.rig.name} around the {an.vehicle.name}: coverage by face, {an.range_m[0]:g}–"
                 f"{an.range_m[1]:g} m (total {100 * an.coverage:.1f} %)")
    return fig


def sensor_coverage_views(an, path) -> Path:
    """Per sensor, the vehicle's surface in that sensor's IR image (pixels, v downwards), written
    as PNG.

    What it sees in range is coloured by depth z (its frame, m) on a perceptually uniform map
    (viridis: near yellow, far purple) spanning that sensor's own in-range depths (2nd to 98th
    percentile, :func:`_depth_norm`; the colour bar's pointed ends mark the clipped few), each
    panel with its colour bar, so near and far read apart even where a sensor sees the vehicle
    over a few centimetres of the working range; what it sees outside the working range is grey.
    Each panel is titled with the sensor, its median depth and the share of its readings in range
    (``an.sensors``).

    Parameters
    ----------
    an : planner.analysis.LayoutAnalysis
    path : str or Path
        PNG to write.

    Returns
    -------
    Path
    """
    return save_png(sensor_coverage_views_figure(an), path)


#: A sensor's depth colour scale spans at least this much (m), so that a sensor seeing a flat
#: wall square on shows one colour rather than nothing stretched over the map.
MIN_DEPTH_SPAN_M = 0.05
#: A sensor's depth colour scale spans these percentiles of its in-range depths (by sample): the
#: few samples beyond (a wheel arch's rim, a far corner) are drawn in the end colours, and the
#: colour bar's pointed ends say so.
DEPTH_PERCENTILES = (2.0, 98.0)


def _depth_norm(z: np.ndarray, near: float, far: float):
    """A sensor's depth scale: its in-range depths ``z`` (m) from the :data:`DEPTH_PERCENTILES`,
    rounded out to 1 cm, at least :data:`MIN_DEPTH_SPAN_M`, inside ``near``–``far``; returns
    (Normalize, the colour bar's ``extend``: which ends clip)."""
    from matplotlib.colors import Normalize
    if not len(z):
        return Normalize(near, far), "neither"
    lo, hi = np.percentile(z, DEPTH_PERCENTILES)
    lo, hi = np.floor(lo * 100.0) / 100.0, np.ceil(hi * 100.0) / 100.0
    if hi - lo < MIN_DEPTH_SPAN_M:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - 0.5 * MIN_DEPTH_SPAN_M, mid + 0.5 * MIN_DEPTH_SPAN_M
    lo, hi = max(lo, near), min(hi, far)
    below, above = bool(np.any(z < lo)), bool(np.any(z > hi))
    return Normalize(lo, hi), {(True, True): "both", (True, False): "min", (False, True): "max"}.get(
        (below, above), "neither")


def sensor_coverage_views_figure(an):
    """The figure of :func:`sensor_coverage_views`; each sensor's axes is labelled with its name."""
    plt = pyplot()
    from matplotlib.cm import ScalarMappable
    rig, vg = an.rig, an.vehicle
    names = list(rig.names)
    ncol = min(3, max(len(names), 1))
    nrow = max(1, -(-len(names) // ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.4 * ncol, 3.9 * nrow), squeeze=False)
    fig.subplots_adjust(wspace=0.45)
    near, far = an.range_m
    cmap = plt.get_cmap("viridis_r")
    used = axes.ravel()[:len(names)]
    for ax in axes.ravel()[len(names):]:
        ax.set_visible(False)
    for ax, name in zip(used, names):
        ax.set_label(name)
        k = rig.kinect(name).ir
        v = an.views[name]
        ax.set_xlim(0, k.width)
        ax.set_ylim(k.height, 0)
        ax.set_aspect("equal")
        ax.set_facecolor("0.97")
        ax.tick_params(labelsize=7)
        r = an.sensors.get(name)
        if r is not None and np.isfinite(r.z_median_m):
            head = f"{name}: median z {r.z_median_m:.2f} m, {100 * r.in_range_share:.0f} % in range"
        else:
            head = f"{name}: sees nothing of the {vg.name}"
        ax.set_title(head, fontsize=9)
        if not v.seen.any():
            ax.text(k.width / 2, k.height / 2, "nothing seen", ha="center", va="center", color="0.4")
            continue
        idx = np.nonzero(v.seen)[0]
        pc = transform_points(invert_T(rig.T_world_sensor(name)), vg.points[idx])
        uv = k.project(pc)
        z = pc[:, 2]
        order = np.argsort(-z)                               # far first, near on top
        idx, uv, z = idx[order], uv[order], z[order]
        # a sample covers about fx·spacing/z pixels of the image
        s = _dot_size(ax, 1.6 * k.fx * vg.spacing_m / np.maximum(z, 1e-3), lo=0.3, hi=40.0)
        inr = v.in_range[idx]
        norm, extend = _depth_norm(z[inr], near, far)
        if (~inr).any():
            ax.scatter(uv[~inr, 0], uv[~inr, 1], c=OUT_OF_RANGE_COLOUR, s=s[~inr], marker="s", linewidths=0)
        if inr.any():
            ax.scatter(uv[inr, 0], uv[inr, 1], c=z[inr], cmap=cmap, norm=norm, s=s[inr], marker="s", linewidths=0)
            cb = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax, fraction=0.04, pad=0.02,
                              extend=extend)
            cb.ax.tick_params(labelsize=7)
            cb.set_label("depth z (m)", fontsize=7)
    fig.legend(handles=[plt.Line2D([], [], marker="s", lw=0, color=OUT_OF_RANGE_COLOUR,
                                   label=f"seen outside {near:g}–{far:g} m")],
               loc="lower center", fontsize=9, frameon=False)
    fig.suptitle(f"{rig.name} around the {vg.name}: what each sensor sees (IR image, px), depth on each sensor's "
                 f"own scale within {near:g}–{far:g} m")
    return fig


def noise_map(an, path) -> Path:
    """Every face something sees in range (``side −y``, ``side +y``, the ends, ``top``) coloured by
    the predicted depth noise σ(z) (mm) of the best sensor that sees each part in range, unseen
    parts grey; the faces nothing sees are named in the title (none seen at all: the near side
    and the ends, grey). Written as PNG.

    Parameters
    ----------
    an : planner.analysis.LayoutAnalysis
    path : str or Path
        PNG to write.

    Returns
    -------
    Path
    """
    return save_png(noise_map_figure(an), path)


def noise_map_faces(an) -> list[str]:
    """The faces :func:`noise_map` draws: those of the sides, ends and top that some sensor sees
    in range (none: the near side and the ends)."""
    vg = an.vehicle
    seen = an.count > 0
    faces = [f for f in PANEL_FACES
             if np.any(seen & (vg.face == FACES.index(f)))]
    return faces or ["side −y", "end +x", "end −x"]


def noise_map_figure(an):
    """The figure of :func:`noise_map`; each face's axes is labelled with the face."""
    plt = pyplot()
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    vg = an.vehicle
    sig_mm = np.asarray(an.sigma_z_m, dtype=np.float64) * 1e3
    seen = np.isfinite(sig_mm)
    faces = noise_map_faces(an)
    # the long faces (sides, top) a row each, the ends side by side in one row
    rows = [[f] for f in faces if f.startswith("side")]
    ends = [f for f in faces if f.startswith("end")]
    if ends:
        rows.append(ends)
    if "top" in faces:
        rows.append(["top"])
    fig = plt.figure(figsize=(13, 3.3 * len(rows) + 0.9))
    gs = fig.add_gridspec(len(rows), 2, hspace=0.5)
    axes = {}
    for r, row in enumerate(rows):
        if len(row) == 1 and not row[0].startswith("end"):
            axes[row[0]] = fig.add_subplot(gs[r, :])
        else:
            for c, f in enumerate(row):
                axes[f] = fig.add_subplot(gs[r, c])
    if seen.any():
        lo, hi = np.percentile(sig_mm[seen], [1, 99])
        if hi - lo < 1e-6:
            lo, hi = lo - 0.5, hi + 0.5
    else:
        lo, hi = 0.0, 1.0
    norm = Normalize(lo, hi)
    cmap = plt.get_cmap("magma_r").with_extremes(bad=UNSEEN_COLOUR)
    cb = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=list(axes.values()), shrink=0.75, pad=0.02,
                      extend="both")
    cb.set_label("σ(z) of the best sensor (mm)")
    for face, ax in axes.items():
        ax.set_label(face)
        m = vg.face == FACES.index(face)
        ms = m & seen
        med = f", median σ(z) {np.median(sig_mm[ms]):.1f} mm" if ms.any() else ", unseen"
        share = an.coverage_by_face.get(face, 0.0)
        _face_panel(ax, an, face, sig_mm, cmap=cmap, norm=norm, plotnonfinite=True)
        ax.set_title(f"{face}{med} ({100 * share:.1f} % seen)", fontsize=10)
    fig.legend(handles=[plt.Line2D([], [], marker="s", lw=0, color=UNSEEN_COLOUR, label="unseen in range")],
               loc="lower center", fontsize=9, frameon=False)
    apart = [f for f in PANEL_FACES
             if f not in axes and np.any(vg.face == FACES.index(f))]
    fig.suptitle(f"{an.rig.name} around the {vg.name}: predicted depth noise σ(z), {an.range_m[0]:g}–"
                 f"{an.range_m[1]:g} m" + (f"\nnot seen in range, not drawn: {', '.join(apart)}" if apart else ""))
    return fig
