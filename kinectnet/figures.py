"""The pictures of the experiment's report (PNG, matplotlib's Agg backend: no display needed).

* :func:`rig_from_above` — the rig seen from above: each sensor's field of view within the working
  range, their overlaps (darker where wedges overlap), the pairs calibrated, the time slots, the
  vehicle's outline;
* :func:`reprojection_errors` — per sensor, the IR and colour cameras' RMS reprojection error
  beside the paper's Table 1;
* :func:`fused_views` — a fused cloud from six directions, as the paper's Fig. 9;
* :func:`measurement_view` — the side view of the measurement: floor, top, ends, tyre circles.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from calib.rig import Rig
from planner.figures import SLOT_COLOURS, fov_wedge, pyplot, save_png

__all__ = ["rig_from_above", "reprojection_errors", "fused_views", "measurement_view"]

def rig_from_above(rig: Rig, path, *, pairs=(), slots=(), range_m=(0.8, 3.0), outline_xy=None,
                   title: str | None = None) -> Path:
    """The rig from above (world x, y; metres).

    Parameters
    ----------
    rig : Rig
    path : str or Path
        PNG to write.
    pairs : sequence of (str, str)
        Overlapping pairs (drawn as lines between the sensors).
    slots : sequence of sequence of str
        Time slots; a sensor's wedge takes its slot's colour.
    range_m : (float, float)
        The working range drawn (z in each sensor's frame).
    outline_xy : ndarray (K, 2) or None
        The vehicle's footprint as a closed polygon in world x, y.
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 6))
    slot_of = {s: i for i, slot in enumerate(slots) for s in slot}
    for name in rig.names:
        colour = SLOT_COLOURS[slot_of.get(name, 0) % len(SLOT_COLOURS)]
        wedge = fov_wedge(rig, name, *range_m)
        ax.fill(wedge[:, 0], wedge[:, 1], color=colour, alpha=0.18, lw=0)
        ax.plot(*np.vstack([wedge, wedge[:1]]).T, color=colour, lw=0.6)
        T = rig.T_world_sensor(name)
        p, z = T[:3, 3], T[:3, 2]
        ax.plot(p[0], p[1], "s", color=colour, ms=8)
        ax.annotate("", xy=(p[0] + 0.4 * z[0], p[1] + 0.4 * z[1]), xytext=(p[0], p[1]),
                    arrowprops=dict(arrowstyle="->", color=colour))
        ax.text(p[0], p[1] - 0.25, name, ha="center", va="top", fontsize=9)
    for a, b in pairs:
        pa, pb = rig.T_world_sensor(a)[:3, 3], rig.T_world_sensor(b)[:3, 3]
        ax.plot([pa[0], pb[0]], [pa[1], pb[1]], "k--", lw=0.8)
    if outline_xy is not None and len(outline_xy):
        o = np.vstack([outline_xy, outline_xy[:1]])
        ax.plot(o[:, 0], o[:, 1], "k-", lw=1.5, label="vehicle")
    handles = [plt.Line2D([], [], color=SLOT_COLOURS[i % len(SLOT_COLOURS)], marker="s", lw=0,
                          label=f"slot {i + 1}: {', '.join(s)}") for i, s in enumerate(slots)]
    if pairs:
        handles.append(plt.Line2D([], [], color="k", ls="--", label="pair calibrated"))
    if handles:
        ax.legend(handles=handles, loc="upper right", fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel("world x (m)")
    ax.set_ylabel("world y (m)")
    ax.set_title(title or f"rig '{rig.name}' from above: fields of view {range_m[0]:g}–{range_m[1]:g} m "
                 "(overlaps darker)")
    ax.grid(alpha=0.3)
    return save_png(fig, path)


def reprojection_errors(rms_px: dict, path, paper_rms_px: dict | None = None) -> Path:
    """Bars of each sensor's RMS reprojection error (px) of its IR and colour cameras.

    Parameters
    ----------
    rms_px : dict
        ``{sensor: {"ir": float, "rgb": float}}``.
    paper_rms_px : dict, optional
        The same shape: the paper's Table 1 figures, drawn as markers beside the bars.
    """
    plt = pyplot()
    names = list(rms_px)
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for k, (cam, colour) in enumerate((("ir", "tab:red"), ("rgb", "tab:blue"))):
        v = [rms_px[s].get(cam, np.nan) for s in names]
        ax.bar(x + (k - 0.5) * 0.38, v, 0.36, color=colour, alpha=0.75, label=f"{cam.upper()} (this run)")
        if paper_rms_px:
            pv = [paper_rms_px.get(s, {}).get(cam, np.nan) for s in names]
            ax.plot(x + (k - 0.5) * 0.38, pv, "k_", ms=18, mew=2, label=None if k else "paper, Table 1")
    ax.set_xticks(x, names)
    ax.set_ylabel("RMS reprojection error (px)")
    ax.set_title("internal calibration: reprojection error per sensor")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    return save_png(fig, path)


# Six directions as Fig. 9: (name, view direction in the vehicle frame (x forward, y left, z up)).
_VIEWS = (("near side", (0, 1, 0)), ("from above", (0, 0, -1)), ("front", (-1, 0, 0)),
          ("rear", (1, 0, 0)), ("front three-quarter", (-1, 1, -0.5)), ("rear three-quarter", (1, 1, -0.5)))


def _view_basis(d) -> np.ndarray:
    """Rows: image right, image up, view direction (orthonormal), for an orthographic view."""
    d = np.asarray(d, float)
    d /= np.linalg.norm(d)
    # seen from above, the image's up is across the vehicle, so its length runs left to right
    up = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    right = np.cross(d, up)
    right /= np.linalg.norm(right)
    return np.stack([right, np.cross(right, d), d])


#: Pixels across the longer side of a fused view's raster (:func:`fused_views`; about the axes'
#: own width in the saved PNG, so that a point stays one pixel).
VIEW_RASTER_PX = 420


def _nearest_point_raster(q: np.ndarray, colours: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                          px: int = VIEW_RASTER_PX) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """An orthographic view's points as an image: each pixel the colour of its nearest point.

    Parameters
    ----------
    q : ndarray (N, 3)
        Points in the view's basis: image right, image up (m), depth along the view direction.
    colours : ndarray (N, 3) float in [0, 1]
    lo, hi : ndarray (2,)
        The corners of the area shown (m).
    px : int
        Pixels across the area's longer side.

    Returns
    -------
    image : ndarray (H, W, 4) float
        RGBA, row 0 at ``lo[1]``; transparent where no point falls.
    extent : (left, right, bottom, top) in metres, for ``imshow(origin="lower")``.
    """
    scale = px / max(float(np.max(hi - lo)), 1e-9)
    w, h = (max(int(np.ceil(float(hi[i] - lo[i]) * scale)), 1) for i in (0, 1))
    ix = np.floor((q[:, 0] - lo[0]) * scale).astype(np.int64)
    iy = np.floor((q[:, 1] - lo[1]) * scale).astype(np.int64)
    inside = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
    flat, depth, col = iy[inside] * w + ix[inside], q[inside, 2], colours[inside]
    order = np.lexsort((depth, flat))                 # by pixel, the nearest first
    first = order[np.r_[True, np.diff(flat[order]) != 0]] if order.size else order
    img = np.zeros((h * w, 4))
    img[flat[first], :3] = col[first]
    img[flat[first], 3] = 1.0
    return img.reshape(h, w, 4), (float(lo[0]), float(lo[0] + w / scale), float(lo[1]), float(lo[1] + h / scale))


def fused_views(points_vehicle: np.ndarray, colours: np.ndarray, path, title: str = "",
                max_points: int = 60000, seed: int = 0) -> Path:
    """A coloured cloud from six directions (orthographic, the nearest point in front), as Fig. 9.

    Each view is drawn as an image (:func:`_nearest_point_raster`), not as a marker per point:
    the same picture as a scatter of one-pixel markers in painter's order, for a fraction of its
    cost (a scatter of 60 000 points took 1.4 s a figure).

    Parameters
    ----------
    points_vehicle : ndarray (N, 3)
        Points in a vehicle-aligned frame: x along the length, y across (towards the far side),
        z up (m).
    colours : ndarray (N, 3) uint8
    path : str or Path
    max_points : int
        Points drawn per view (a random subset of larger clouds).
    """
    plt = pyplot()
    p = np.asarray(points_vehicle, float)
    c = np.asarray(colours, float) / 255.0
    if len(p) > max_points:
        keep = np.random.default_rng(seed).choice(len(p), max_points, replace=False)
        p, c = p[keep], c[keep]
    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5))
    for ax, (name, d) in zip(axes.ravel(), _VIEWS):
        B = _view_basis(d)
        q = p @ B.T
        # frame the bulk of the points: the merged data is unfiltered (as the paper's), and a
        # few stray points far behind the vehicle would shrink it to a corner
        lo, hi = np.percentile(q[:, :2], 0.5, axis=0), np.percentile(q[:, :2], 99.5, axis=0)
        pad = 0.05 * (hi - lo).max()
        lo, hi = lo - pad, hi + pad
        img, extent = _nearest_point_raster(q, c, lo, hi)
        ax.imshow(img, origin="lower", extent=extent, interpolation="nearest")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_facecolor("0.92")
    fig.suptitle(title)
    return save_png(fig, path)


def measurement_view(points_xz: np.ndarray, path, *, height_m: float, length_ends_m: tuple[float, float],
                     wheel_centres_xz=(), wheel_radii_m=(), title: str = "") -> Path:
    """The measurement seen from the side: the points in (length axis, height above the floor),
    the measured top, the two ends and the fitted tyre circles (m)."""
    plt = pyplot()
    q = np.asarray(points_xz, float)
    if len(q) > 80000:
        q = q[np.random.default_rng(0).choice(len(q), 80000, replace=False)]
    fig, ax = plt.subplots(figsize=(10, 3.8))
    ax.scatter(q[:, 0], q[:, 1], s=0.3, c="0.45", marker=".", linewidths=0)
    ax.axhline(0.0, color="k", lw=1, label="floor")
    ax.axhline(height_m, color="tab:red", lw=1, label=f"height {1000 * height_m:.0f} mm")
    for x in length_ends_m:
        ax.axvline(x, color="tab:blue", lw=1)
    ax.plot([], [], color="tab:blue", label=f"length {1000 * (length_ends_m[1] - length_ends_m[0]):.0f} mm")
    t = np.linspace(0, 2 * np.pi, 100)
    for (cx, cz), r in zip(wheel_centres_xz, wheel_radii_m):
        ax.plot(cx + r * np.cos(t), cz + r * np.sin(t), color="tab:green", lw=1.2)
        ax.plot(cx, cz, "+", color="tab:green", ms=10)
    if len(wheel_centres_xz) == 2:
        (x0, _), (x1, _) = wheel_centres_xz
        ax.plot([], [], color="tab:green", label=f"wheelbase {1000 * abs(x1 - x0):.0f} mm")
    ax.set_aspect("equal")
    ax.set_xlabel("along the vehicle (m)")
    ax.set_ylabel("above the floor (m)")
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(title)
    return save_png(fig, path)
