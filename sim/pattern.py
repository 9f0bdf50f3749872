"""The Kinect's projected dot pattern and the projector that casts it.

A diffractive element spreads the 830 nm laser into a fixed pseudo-random pattern of dots,
repeated as a 3×3 grid of tiles, each with a much brighter dot at its centre (the zero order).
We draw the pattern as a texture in the projector's image plane: one base tile of random dots
with a minimum spacing (deterministic from a seed), copied 3×3, plus the bright centre dots.

Each dot is a Gaussian whose width includes the IR camera's pixel footprint (the projector and
the camera sit 7.5 cm apart, so a dot covers the same angle for both: its size in camera pixels
does not change with depth). Sampling the texture once per camera pixel therefore returns the
pixel's integral of the pattern, without aliasing.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np


@dataclass(frozen=True, eq=False)
class DotPattern:
    """A projector texture (float32, (H, W), peak dot ≈ 1) with its pinhole projection.

    Parameters
    ----------
    image : ndarray (H, W) float32
        Radiant intensity per texture pixel, relative.
    focal_px : float
        Projector focal length in texture pixels; the principal point is the texture centre.
    seed : int
        The seed the pattern was drawn from.
    """

    image: np.ndarray
    focal_px: float
    seed: int
    tile_px: tuple[int, int] = (500, 375)
    centre_dots_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    @property
    def size(self) -> tuple[int, int]:
        """Texture size (width, height) in texture pixels."""
        return (self.image.shape[1], self.image.shape[0])

    @property
    def principal_point(self) -> tuple[float, float]:
        """The texture centre (x, y) in texture pixels, the projector's principal point."""
        return ((self.image.shape[1] - 1) / 2.0, (self.image.shape[0] - 1) / 2.0)

    def fov_deg(self) -> tuple[float, float]:
        """The projector's full field of view (horizontal, vertical) in degrees."""
        w, h = self.size
        return (float(np.degrees(2 * np.arctan(w / 2 / self.focal_px))),
                float(np.degrees(2 * np.arctan(h / 2 / self.focal_px))))

    def sample(self, points_proj: np.ndarray) -> np.ndarray:
        """Pattern intensity (N,) toward points (N, 3) in the projector frame (z forward);
        0 outside the projector's field or behind it."""
        p = np.asarray(points_proj, dtype=np.float64)
        z = p[:, 2]
        cx, cy = self.principal_point
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(z > 1e-9, self.focal_px * p[:, 0] / z + cx, -1e6)
            v = np.where(z > 1e-9, self.focal_px * p[:, 1] / z + cy, -1e6)
        n = len(u)
        if n == 0:
            return np.zeros(0)
        cols = 1024  # cv2.remap wants both map sides < 32767
        m = -(-n // cols) * cols
        mu = np.full(m, -1e6, dtype=np.float32)
        mv = np.full(m, -1e6, dtype=np.float32)
        mu[:n] = np.nan_to_num(u, nan=-1e6)
        mv[:n] = np.nan_to_num(v, nan=-1e6)
        out = cv2.remap(self.image, mu.reshape(-1, cols), mv.reshape(-1, cols), cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        return out.reshape(-1)[:n].astype(np.float64)


def _poisson_like_points(rng: np.random.Generator, width: int, height: int, n: int, min_dist: float) -> np.ndarray:
    """``n`` random points in [0, width) × [0, height) at least ``min_dist`` apart (dart throwing
    on a grid; stops short of ``n`` only if the area is full)."""
    cell = min_dist / np.sqrt(2)
    gw, gh = int(np.ceil(width / cell)), int(np.ceil(height / cell))
    grid = -np.ones((gh, gw), dtype=np.int64)
    pts = []
    # Candidates in batches: vectorised draws, sequential acceptance (only ~n·2 tests).
    tries = 0
    while len(pts) < n and tries < 40:
        cand = rng.random((n * 2, 2)) * [width, height]
        tries += 1
        for x, y in cand:
            gx, gy = int(x / cell), int(y / cell)
            x0, x1 = max(gx - 2, 0), min(gx + 3, gw)
            y0, y1 = max(gy - 2, 0), min(gy + 3, gh)
            nb = grid[y0:y1, x0:x1]
            nb = nb[nb >= 0]
            if nb.size:
                q = np.asarray([pts[i] for i in nb])
                if np.min(np.sum((q - (x, y)) ** 2, axis=1)) < min_dist * min_dist:
                    continue
            grid[gy, gx] = len(pts)
            pts.append((x, y))
            if len(pts) >= n:
                break
    return np.asarray(pts, dtype=np.float64)


#: Dots splatted at once (:func:`_splat_gaussians`): the pattern's 50 400 dots at once made
#: temporaries of 8.5 M taps (≈ 70 MB each) whose first touch cost most of a second per process.
SPLAT_CHUNK = 2048


def _splat_gaussians(image: np.ndarray, xy: np.ndarray, amp: np.ndarray, sigma: float,
                     chunk: int | None = SPLAT_CHUNK) -> None:
    """Add Gaussians of std ``sigma`` px at sub-pixel positions ``xy`` (N, 2) into ``image``,
    ``chunk`` dots at a time (None: all at once). The taps are added one after another in the
    dots' order whatever the chunk, so the image is the same bit for bit."""
    r = int(np.ceil(3.5 * sigma))
    offs = np.arange(-r, r + 1)
    ox, oy = np.meshgrid(offs, offs)
    ox, oy = ox.ravel(), oy.ravel()
    h, wd = image.shape
    step = max(len(xy), 1) if chunk is None else max(int(chunk), 1)
    for s in range(0, len(xy), step):
        p, a = xy[s:s + step], amp[s:s + step]
        ix = np.floor(p[:, 0]).astype(np.int64)[:, None] + ox
        iy = np.floor(p[:, 1]).astype(np.int64)[:, None] + oy
        w = np.exp(-((ix - p[:, :1]) ** 2 + (iy - p[:, 1:2]) ** 2) / (2 * sigma * sigma)) * a[:, None]
        ok = (ix >= 0) & (ix < wd) & (iy >= 0) & (iy < h)
        np.add.at(image, (iy[ok], ix[ok]), w[ok])


def make_dot_pattern(seed: int = 0, tile_px: tuple[int, int] = (500, 375), focal_px: float = 1160.0,
                     dots_per_tile: int = 5600, min_dist_px: float = 3.0, dot_sigma_px: float = 1.5,
                     zero_order_gain: float = 6.0, haze: float = 0.0) -> DotPattern:
    """Draw the 3×3-tiled pattern.

    Parameters
    ----------
    seed : int
        Same seed, same pattern, bit for bit.
    tile_px : (int, int)
        Tile size in texture pixels; 3×3 tiles make the texture (1500 × 1125 by default).
    focal_px : float
        Projector focal length in texture pixels: 1160 gives a 65° × 52° field, a little wider
        than the IR camera's 57° × 45° (≈ 2 texture pixels per camera pixel).
    dots_per_tile : int
        ≈ 0.11 dots per camera pixel, about ten in a 9×9 correlation window.
    min_dist_px : float
        Dots never overlap closer than this (texture px).
    dot_sigma_px : float
        Gaussian dot width in texture pixels, including the camera pixel's footprint (≈ 0.75
        camera px).
    zero_order_gain : float
        Brightness of each tile's centre dot relative to the brightest ordinary dot.
    haze : float
        A diffractive element also scatters part of the laser into a faint even glow under the
        dots, so a projector-lit board still shows its squares after the paper's 3×3 median
        filter (Fig. 3): without it the median of a window holding one dot is dark on white and
        black squares alike. Relative to the brightest ordinary dot. 0 by default for now: at
        0.1 it lowers the correlation's contrast enough to move depth edges by a pixel (the
        planar-target and occlusion tests notice), to be settled with external calibration.
    """
    rng = np.random.default_rng(seed)
    tw, th = tile_px
    base = _poisson_like_points(rng, tw, th, dots_per_tile, min_dist_px)
    amp = rng.uniform(0.55, 1.0, len(base))
    pts, amps, centres = [], [], []
    for ty in range(3):
        for tx in range(3):
            pts.append(base + [tx * tw, ty * th])
            amps.append(amp)
            c = np.array([tx * tw + tw / 2.0, ty * th + th / 2.0])
            centres.append(c)
    pts = np.concatenate(pts)
    amps = np.concatenate(amps)
    img = np.full((3 * th, 3 * tw), float(haze), dtype=np.float64)
    _splat_gaussians(img, pts, amps, dot_sigma_px)
    centres = np.asarray(centres)
    _splat_gaussians(img, centres, np.full(len(centres), zero_order_gain), dot_sigma_px)
    return DotPattern(img.astype(np.float32), float(focal_px), int(seed), (tw, th), centres)
