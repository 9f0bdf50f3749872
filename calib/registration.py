"""Colour–depth registration within one Kinect (paper §3.1.3, Eqs. 2–8), on arrays only.

The pipeline, for one raw depth image and the colour image taken with it:

1. Eq. 2: undo the (5, 4) px offset between the raw depth image and the IR image
   (:meth:`calib.kinect.KinectModel.undo_depth_offset`), so depth pixel (x, y) is IR pixel (x, y).
2. Raw → z (m, along the IR optical axis) with the Kinect's depth model.
3. Eqs. 3–5 with the lens distortion removed: each depth pixel is back-projected along its own
   undistorted ray (see :func:`depth_points` for why this *is* the paper's "undistort the
   depth image, then Eqs. 3–5", without resampling the depth).
4. Eq. 6: into the RGB camera frame with ``T_rgb_ir``; Eqs. 7–8 plus the RGB lens distortion:
   the pixel of each point in the colour image as delivered; bilinear colour sampling there.
5. Not in the paper: a z-buffer in the RGB image, so a point the IR camera sees but the RGB
   camera does not (hidden behind nearer geometry, 2.5 cm of parallax) gets no colour instead
   of the colour of whatever hides it.

The result is a :class:`ColouredCloud` in the IR camera frame (the Kinect's sensor frame), and
:func:`write_ply` stores it.
"""
from __future__ import annotations

import io
from dataclasses import dataclass

import numpy as np

from calib.atomic import atomic_write_bytes
from calib.checks import check_points, check_raw_depth
from calib.errors import ImageInputError
from calib.kinect import KinectModel
from calib.transforms import transform_points

__all__ = ["ColouredCloud", "depth_points", "colour_points", "registered_cloud", "write_ply",
           "DEFAULT_OCCLUSION_FLOOR_M", "DEFAULT_OCCLUSION_STEPS"]

DEFAULT_OCCLUSION_FLOOR_M = 0.01
"""Smallest occlusion tolerance (m) of the automatic setting (``occlusion_tolerance_m=None``)."""
DEFAULT_OCCLUSION_STEPS = 4.0
"""Automatic occlusion tolerance in depth quantisation steps at the point's depth."""


# --- input checks -------------------------------------------------------------------------
def _check_kinect(kinect) -> None:
    if not isinstance(kinect, KinectModel):
        raise ImageInputError(f"expected a calib.kinect.KinectModel, found {type(kinect).__name__}")


def _check_rgb(rgb_image, kinect: KinectModel) -> np.ndarray:
    cam = kinect.rgb
    expected = f"an RGB image ({cam.height}, {cam.width}, 3) (uint8, or float) in R, G, B order"
    if not isinstance(rgb_image, np.ndarray):
        raise ImageInputError(f"expected {expected}, found {type(rgb_image).__name__}")
    if rgb_image.dtype.kind not in "uif":
        raise ImageInputError(f"expected {expected}, found dtype {rgb_image.dtype}")
    if rgb_image.shape != (cam.height, cam.width, 3):
        what = " (a Bayer or grey image? demosaic it first)" if rgb_image.ndim == 2 else ""
        raise ImageInputError(f"expected {expected}, found shape {rgb_image.shape}{what}; the RGB "
                              f"camera model is {cam.width}×{cam.height}")
    return rgb_image


# --- Eqs. 2–5 -----------------------------------------------------------------------------
def depth_points(raw_o: np.ndarray, kinect: KinectModel, undistort: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """3D points in the IR camera frame from one raw depth image (paper Eqs. 2–5).

    Eq. 2 removes the (5, 4) px offset (``kinect.undo_depth_offset``), the depth model turns
    raw values into z (m, along the IR optical axis), and every pixel with data is
    back-projected through the IR intrinsics.

    Why a per-pixel undistorted ray is the paper's "undistort the depth image with OpenCV, then
    Eqs. 3–5". OpenCV's undistortion builds the image depth_ud by ``remap``: the undistorted
    pixel (x', y') takes the value of the distorted image at D(x', y'), where D maps an ideal
    (pinhole) pixel to where the lens puts it. Both pixels lie on the same ray, and z — depth
    along the optical axis, the same axis in both images — is a property of the surface point on
    that ray, not of the pixel grid, so the remap moves depth values without changing them.
    Eqs. 3–5 at (x', y') then give z · ((x' − cx)/fx, (y' − cy)/fy, 1): z times the undistorted
    normalised coordinates of the ray. Going the other way round — taking each depth pixel
    (u, v) where it was measured, and (x', y') = D⁻¹(u, v) (``CameraModel.backproject`` with
    ``undistort=True``, Newton's method on the exact model) — gives that same point for every
    measured pixel, with no resampling: no interpolation of depth across depth edges (which
    makes flying points between surfaces), no nearest-pixel position error of up to ½ px, and
    no pixels lost at the image border, where the undistorted grid has no source.

    Parameters
    ----------
    raw_o : ndarray (H, W) uint16
        Raw depth as the sensor outputs it, with its (5, 4) px offset; 2047 = no data.
        (H, W) must be the IR camera's size.
    kinect : KinectModel
        Intrinsics, distortion, depth model and depth offset of this sensor.
    undistort : bool
        Back-project along undistorted rays (the paper's pipeline). False ignores the lens
        distortion (Eqs. 3–5 on the distorted image), as software with default intrinsics does.

    Returns
    -------
    points_ir : ndarray (N, 3) float64
        Points in the IR camera frame (m), one per depth pixel with data.
    pixels : ndarray (N, 2) float64
        Their pixel (u, v) = (column, row) in the IR image (after Eq. 2), row-major order.

    Raises
    ------
    ImageInputError
        If ``raw_o`` is not an integer image of the IR camera's size with values 0..2047.
    """
    _check_kinect(kinect)
    raw = kinect.undo_depth_offset(check_raw_depth(raw_o, (kinect.ir.height, kinect.ir.width)))
    z = kinect.depth.z_from_raw(raw)
    with np.errstate(invalid="ignore"):
        v, u = np.nonzero(np.isfinite(z) & (z > 0))
    pixels = np.stack([u, v], axis=1).astype(np.float64)
    points = kinect.ir.backproject(pixels, z[v, u], undistort=undistort)
    # far outside a strong lens model the inverse distortion can fail (NaN): no point there
    ok = np.isfinite(points).all(axis=1)
    return points[ok], pixels[ok]


# --- Eqs. 6–8 -----------------------------------------------------------------------------
def _bilinear(image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear samples (N, C) float64 of ``image`` (H, W, C) at pixel positions ``uv`` (N, 2),
    which must lie within [−0.5, W − 0.5] × [−0.5, H − 0.5]; the outer half pixel repeats the
    border pixels."""
    h, w = image.shape[:2]
    x = np.clip(uv[:, 0], 0.0, w - 1.0)
    y = np.clip(uv[:, 1], 0.0, h - 1.0)
    x0 = np.minimum(np.floor(x).astype(np.intp), w - 2)
    y0 = np.minimum(np.floor(y).astype(np.intp), h - 2)
    ax = (x - x0)[:, None]
    ay = (y - y0)[:, None]
    img = image.astype(np.float64, copy=False)
    top = img[y0, x0] * (1 - ax) + img[y0, x0 + 1] * ax
    bottom = img[y0 + 1, x0] * (1 - ax) + img[y0 + 1, x0 + 1] * ax
    return top * (1 - ay) + bottom * ay


def _visible_in_rgb(uv: np.ndarray, z_rgb: np.ndarray, tol_m: np.ndarray, width: int, height: int) -> np.ndarray:
    """Z-buffer test: True where a point is the nearest surface the RGB camera sees at its pixel
    (within ``tol_m``). Each point is splatted into the four pixels around its sub-pixel
    position (see :func:`colour_points`)."""
    n = len(z_rgb)
    if n == 0:
        return np.zeros(0, dtype=bool)
    x0 = np.floor(uv[:, 0]).astype(np.intp)
    y0 = np.floor(uv[:, 1]).astype(np.intp)
    xs = np.clip(np.concatenate([x0, x0 + 1, x0, x0 + 1]), 0, width - 1)
    ys = np.clip(np.concatenate([y0, y0, y0 + 1, y0 + 1]), 0, height - 1)
    idx = ys * width + xs
    # nearest z per pixel: an unbuffered minimum into each pixel (exact, whatever the order;
    # a sort by (pixel, z) keeping each pixel's first gave the same buffer in 80 times the time)
    zbuf = np.full(width * height, np.inf)
    np.minimum.at(zbuf, idx, np.tile(z_rgb, 4))
    xn = np.clip(np.rint(uv[:, 0]).astype(np.intp), 0, width - 1)
    yn = np.clip(np.rint(uv[:, 1]).astype(np.intp), 0, height - 1)
    return z_rgb <= zbuf[yn * width + xn] + tol_m


def colour_points(points_ir: np.ndarray, rgb_image: np.ndarray, kinect: KinectModel, occlusion: bool = True,
                  occlusion_tolerance_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The colour of each point from the RGB image (paper Eqs. 6–8), with an occlusion test.

    Eq. 6 maps the points into the RGB camera frame with ``kinect.T_rgb_ir``; Eqs. 7–8 and the
    RGB lens distortion give their pixels in the colour image as delivered, where the colour is
    sampled bilinearly. The paper samples the *undistorted* colour image at the undistorted
    position (Eqs. 7–8 alone); the undistorted image is by definition the delivered image
    resampled at the distorted position, so sampling the delivered image there is the same
    colour, interpolated once instead of twice (``remap``, then the sample).

    Occlusion (the paper does not test it). The RGB camera sits ≈ 2.5 cm from the IR camera, so
    it cannot see some surfaces the IR camera measured, and Eqs. 6–8 would paint them with the
    colour of whatever hides them. A z-buffer in the RGB image holds, per pixel, the nearest
    Z_RGB of all the points; a point is coloured only if its own Z_RGB is within a tolerance of
    that nearest depth at its (rounded) pixel. Splatting: each point is written into the four
    pixels around its sub-pixel position (its bilinear neighbours), not just the nearest one.
    Neighbouring depth pixels land ≈ f_RGB / f_IR ≈ 0.9 px apart in the colour image (more on
    surfaces seen obliquely), so one pixel per point would leave pixels that no occluding point
    reaches, and hidden points would show through those holes; the 2×2 footprint closes them,
    at the cost of treating up to one more RGB pixel beside a near edge as hidden (points lose
    their colour there rather than get a wrong one). The tolerance separates "the same surface"
    from "something in front": neighbours on one surface differ by depth noise, the 1/8-px
    disparity quantisation step q(z) ≈ z²/(8·f·b) (2.9 mm at 1 m, 26 mm at 3 m) and the slope
    over a pixel, so a fixed value would be too tight far away or too loose up close. The
    automatic value (``occlusion_tolerance_m=None``) is max(1 cm, 4 q(z)) at each point's depth:
    11 mm at 1 m, 0.1 m at 3 m; an occluder must stand farther in front than that to hide a
    point.

    Parameters
    ----------
    points_ir : ndarray (N, 3)
        Points in the IR camera frame (m), e.g. from :func:`depth_points`.
    rgb_image : ndarray (H, W, 3)
        The colour image (R, G, B), uint8 or float, of the RGB camera's size.
    kinect : KinectModel
        The sensor's calibration (RGB intrinsics and distortion, ``T_rgb_ir``, depth model).
    occlusion : bool
        Apply the z-buffer test.
    occlusion_tolerance_m : float or None
        Fixed tolerance (m), or None for the depth-dependent automatic value above.

    Returns
    -------
    colours : ndarray (N, 3) float64
        Bilinear colour in the image's units; NaN where ``has_colour`` is False.
    has_colour : ndarray (N,) bool
        True where the point projects into the colour image, in front of the RGB camera, and
        (with ``occlusion``) is not hidden from it.

    Raises
    ------
    ImageInputError
        For points that are not (N, 3) or an RGB image that is not (H, W, 3) of the RGB
        camera's size.
    """
    _check_kinect(kinect)
    p_ir = check_points(points_ir)
    img = _check_rgb(rgb_image, kinect)
    if occlusion_tolerance_m is not None and not (np.isfinite(occlusion_tolerance_m) and occlusion_tolerance_m >= 0):
        raise ImageInputError(f"occlusion_tolerance_m must be a finite length ≥ 0 (m) or None, found "
                              f"{occlusion_tolerance_m!r}")
    cam = kinect.rgb
    n = len(p_ir)
    colours = np.full((n, 3), np.nan)
    p_rgb = transform_points(kinect.T_rgb_ir, p_ir)                       # Eq. 6
    uv = cam.project(p_rgb, distort=True)                                 # Eqs. 7–8 + distortion
    has = np.isfinite(p_ir).all(axis=1) & cam.contains(uv) & (p_rgb[:, 2] > 0)
    sel = np.nonzero(has)[0]
    if occlusion and sel.size:
        z = p_rgb[sel, 2]
        if occlusion_tolerance_m is None:
            tol = np.maximum(DEFAULT_OCCLUSION_FLOOR_M,
                             DEFAULT_OCCLUSION_STEPS * kinect.depth.quantization_step_m(p_ir[sel, 2]))
        else:
            tol = np.full(sel.size, float(occlusion_tolerance_m))
        vis = _visible_in_rgb(uv[sel], z, tol, cam.width, cam.height)
        has[sel[~vis]] = False
        sel = sel[vis]
    if sel.size:
        colours[sel] = _bilinear(img, uv[sel])
    return colours, has


# --- the coloured cloud -------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ColouredCloud:
    """A registered (coloured) point cloud of one Kinect, in its IR camera frame.

    Attributes
    ----------
    points_ir : ndarray (N, 3) float64
        Points (m) in the IR camera frame, one per depth pixel with data.
    colours : ndarray (N, 3) uint8
        R, G, B; meaningful only where ``has_colour`` (0 elsewhere: read the mask).
    has_colour : ndarray (N,) bool
        The point was seen by the RGB camera (inside its image, not hidden).
    pixels : ndarray (N, 2) float64
        The IR (= Eq. 2-corrected depth) pixel (u, v) each point came from.
    """

    points_ir: np.ndarray
    colours: np.ndarray
    has_colour: np.ndarray
    pixels: np.ndarray

    def __len__(self) -> int:
        return len(self.points_ir)

    @property
    def valid(self) -> np.ndarray:
        """Alias of :attr:`has_colour`."""
        return self.has_colour

    def coloured(self) -> "ColouredCloud":
        """Only the points that have a colour."""
        m = self.has_colour
        return ColouredCloud(self.points_ir[m], self.colours[m], self.has_colour[m], self.pixels[m])


def registered_cloud(raw_o: np.ndarray, rgb_image: np.ndarray, kinect: KinectModel, undistort: bool = True,
                     occlusion: bool = True, occlusion_tolerance_m: float | None = None) -> ColouredCloud:
    """Colour–depth registration of one frame: the coloured point cloud in the IR frame.

    :func:`depth_points` (Eqs. 2–5) then :func:`colour_points` (Eqs. 6–8, z-buffer). Every
    depth pixel with data gives a point; those the RGB camera does not see keep
    ``has_colour`` False.

    Parameters
    ----------
    raw_o : ndarray (H, W) uint16
        Raw depth as delivered, with the (5, 4) px offset; the IR camera's size.
    rgb_image : ndarray (H', W', 3)
        Colour image (R, G, B) of the RGB camera's size, taken with the depth image; uint8
        (colours kept as they are), other integers (scaled to 8 bits by their range) or float
        in 0..1.
    kinect : KinectModel
    undistort, occlusion, occlusion_tolerance_m
        See :func:`depth_points` and :func:`colour_points`.

    Returns
    -------
    ColouredCloud

    Raises
    ------
    ImageInputError
        For inputs of the wrong shape, type or size (the message says which and what was
        expected).
    """
    _check_kinect(kinect)
    _check_rgb(rgb_image, kinect)
    points, pixels = depth_points(raw_o, kinect, undistort)
    colours, has = colour_points(points, rgb_image, kinect, occlusion, occlusion_tolerance_m)
    if rgb_image.dtype == np.uint8:
        c8 = np.where(has[:, None], np.clip(np.rint(np.nan_to_num(colours)), 0, 255), 0).astype(np.uint8)
    else:
        # other integer depths are scaled to 8 bits by their range; floats are taken as 0..1
        scale = 255.0 / np.iinfo(rgb_image.dtype).max if rgb_image.dtype.kind in "ui" else 255.0
        c8 = np.where(has[:, None], np.clip(np.rint(np.nan_to_num(colours) * scale), 0, 255), 0).astype(np.uint8)
    return ColouredCloud(points, c8, has, pixels)


def write_ply(path, cloud: ColouredCloud, binary: bool = True, include_uncoloured: bool = False,
              extra_properties: dict | None = None, comment: str | None = None):
    """Write a coloured cloud as PLY (``x y z`` float32 in metres, ``red green blue`` uchar),
    atomically (temporary file, then rename).

    Parameters
    ----------
    path : str or os.PathLike
        Target file; its folder must exist.
    cloud : ColouredCloud
    binary : bool
        ``binary_little_endian`` (True) or ``ascii``.
    include_uncoloured : bool
        Also write the points without colour; they then carry an extra ``uchar has_colour``
        property (0 for them, 1 otherwise) so that their colour 0, 0, 0 is never read as black.
        By default only coloured points are written.
    extra_properties : dict of str → ndarray (N,) unsigned integer, optional
        More per-point properties, written after the colour (and ``has_colour``) in the dict's
        order: ``uint8`` as ``uchar``, ``uint16`` as ``ushort`` (e.g. the sensor of each point of
        a fused cloud). Names must be plain identifiers not already used.
    comment : str or None
        The header's comment line; None: "kinectnet registered cloud, IR camera frame, metres".

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    OutputError
        If the file cannot be written (the old file, if any, is left as it was).
    """
    if not isinstance(cloud, ColouredCloud):
        raise ImageInputError(f"write_ply expects a ColouredCloud, found {type(cloud).__name__}")
    m = np.ones(len(cloud), bool) if include_uncoloured else cloud.has_colour
    pts = np.asarray(cloud.points_ir[m], dtype=np.float32)
    col = np.asarray(cloud.colours[m], dtype=np.uint8)
    flag = cloud.has_colour[m].astype(np.uint8)
    fields = [("x", "f4", "float"), ("y", "f4", "float"), ("z", "f4", "float"),
              ("red", "u1", "uchar"), ("green", "u1", "uchar"), ("blue", "u1", "uchar")]
    if include_uncoloured:
        fields.append(("has_colour", "u1", "uchar"))
    extra = {}
    for name, values in (extra_properties or {}).items():
        v = np.asarray(values)
        ply_type = {np.dtype(np.uint8): "uchar", np.dtype(np.uint16): "ushort"}.get(v.dtype)
        if not str(name).isidentifier() or name in {f[0] for f in fields} or ply_type is None \
                or v.shape != (len(cloud),):
            raise ImageInputError(f"write_ply: extra property {name!r} must be a new identifier with "
                                  f"({len(cloud)},) uint8 or uint16 values, found shape {v.shape}, dtype {v.dtype}")
        extra[name] = v[m]
        fields.append((name, "u1" if ply_type == "uchar" else "u2", ply_type))
    fmt = "binary_little_endian" if binary else "ascii"
    comment = "kinectnet registered cloud, IR camera frame, metres" if comment is None else comment
    header = ["ply", f"format {fmt} 1.0", f"comment {' '.join(str(comment).split())}",
              f"element vertex {len(pts)}"]
    header += [f"property {ply} {name}" for name, _, ply in fields]
    header.append("end_header")
    head = ("\n".join(header) + "\n").encode("ascii")
    if binary:
        rec = np.empty(len(pts), dtype=[(name, "<" + t) for name, t, _ in fields])
        rec["x"], rec["y"], rec["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
        rec["red"], rec["green"], rec["blue"] = col[:, 0], col[:, 1], col[:, 2]
        if include_uncoloured:
            rec["has_colour"] = flag
        for name, v in extra.items():
            rec[name] = v
        body = rec.tobytes()
    else:
        table = np.column_stack([pts.astype(np.float64), col] + ([flag] if include_uncoloured else [])
                                + list(extra.values()))
        buf = io.StringIO()
        # ASCII is for reading by eye and small clouds; binary is the fast path
        np.savetxt(buf, table, fmt=["%.7g"] * 3 + ["%d"] * (table.shape[1] - 3))
        body = buf.getvalue().encode("ascii")
    return atomic_write_bytes(path, head + body)

