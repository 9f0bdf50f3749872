"""Scene → Mitsuba, and the ray queries the renderer is built on.

Frames: Mitsuba's own camera frame (x left, y up, z forward) never enters. The renderer makes
its rays itself in the OpenCV optical frame (x right, y down, z forward) from each camera's lens
model and hands Mitsuba world-space rays only, so there is no conversion to get wrong;
tests/sim/test_geometry.py pins it with a projected point and with board corners.

Mitsuba (its LLVM variant on the CPU, CUDA on a GPU: sim.mitsuba_backend) does all the
geometry: camera rays, and shadow rays toward the projector and the lamps. Lighting is done by
``sim.kernels`` on the hits. Each camera pixel's rays are made from the exact lens model
(``CameraModel.rays``), so lens distortion is in the geometry itself and no image is ever warped.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.camera import CameraModel
from calib.errors import ArgumentError
from scenes.geometry import Box, Rectangle, TriangleMesh
from scenes.scene import Scene
from sim.mitsuba_backend import SCENE_LOCK, mitsuba, require_vectorized
from sim.errors import SceneError

BANDS = ("nir", "rgb")
#: In the IR, a ray passes a surface that transmits at least this much of the 830 nm light: what
#: lies behind then comes back with ≥ 0.7² ≈ half its light and outweighs the pane's own faint
#: scatter (clear glass, clear lamp lenses). A surface that transmits less (tinted glass, 0.55:
#: 30 % back from behind) stops the ray, and returns only its diffuse part.
IR_PASS_TRANSMISSION = 0.7


@dataclass
class Hits:
    """First hits of a bundle of rays (N rays).

    Attributes
    ----------
    t : (N,) float64
        Distance along the (unit) ray in metres; inf where nothing was hit.
    p : (N, 3) float64
        Hit points in the world (NaN where nothing was hit).
    n : (N, 3) float64
        Unit surface normals in the world, turned to face the ray's origin.
    obj : (N,) int64
        Index of the hit object in ``scene.objects``; −1 where nothing was hit.
    """

    t: np.ndarray
    p: np.ndarray
    n: np.ndarray
    obj: np.ndarray

    @property
    def valid(self) -> np.ndarray:
        """(N,) bool: True for the rays that hit something."""
        return self.obj >= 0


def _shape_dict(mi, obj, key):
    T = obj.T_world_obj
    shape = obj.shape
    if isinstance(shape, Rectangle):
        S = np.diag([shape.width_m / 2, shape.height_m / 2, 1.0, 1.0])
        return {"type": "rectangle", "to_world": mi.ScalarTransform4f(T @ S)}
    if isinstance(shape, Box):
        sx, sy, sz = shape.size_m
        S = np.diag([sx / 2, sy / 2, sz / 2, 1.0])
        return {"type": "cube", "to_world": mi.ScalarTransform4f(T @ S)}
    if isinstance(shape, TriangleMesh):
        v = shape.vertices @ T[:3, :3].T + T[:3, 3]
        mesh = mi.Mesh(key, vertex_count=len(v), face_count=len(shape.faces), has_vertex_normals=False)
        params = mi.traverse(mesh)
        params["vertex_positions"] = mi.Float(v.astype(np.float32).ravel())
        params["faces"] = mi.UInt32(shape.faces.astype(np.uint32).ravel())
        params.update()
        return mesh
    raise SceneError(f"object '{obj.name}': unsupported shape type {type(shape).__name__}")


class MitsubaScene:
    """A :class:`scenes.scene.Scene` loaded into Mitsuba for one band.

    In the ``nir`` band, objects that pass most 830 nm light (``nir_transmission`` ≥
    :data:`IR_PASS_TRANSMISSION`: clear glass) are left out, so IR rays go through them, as on
    the real sensor; a tinted pane that absorbs more stays, and stops the ray.
    """

    def __init__(self, scene: Scene, band: str = "nir"):
        if band not in BANDS:
            raise ArgumentError(f"band must be one of {BANDS}, found {band!r}")
        with SCENE_LOCK:
            self._load(scene, band)

    def __del__(self):
        # freed under the lock, like it was loaded: a shape leaving the registry while another
        # thread traces is the same race
        with SCENE_LOCK:
            self.__dict__.pop("_mi_scene", None)

    def _load(self, scene: Scene, band: str) -> None:
        mi = mitsuba()
        require_vectorized("sim.raycast.MitsubaScene")
        self.mi = mi
        self.scene = scene
        self.band = band
        d = {"type": "scene"}
        keys = {}
        for i, obj in enumerate(scene.objects):
            if band == "nir" and obj.material.nir_transmission >= IR_PASS_TRANSMISSION:
                continue
            key = f"o{i}"
            d[key] = _shape_dict(mi, obj, key)
            keys[key] = i
        self.empty = len(keys) == 0
        # no object passes the IR: both bands hold the same shapes (:meth:`in_band`)
        self.bands_alike = all(obj.material.nir_transmission < IR_PASS_TRANSMISSION for obj in scene.objects)
        self._mi_scene = mi.load_dict(d)
        import drjit as dr
        self._dr = dr
        ids = {}
        for sh in self._mi_scene.shapes():
            ids[int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(sh)).numpy()[0])] = keys[sh.id()]
        size = (max(ids) + 1) if ids else 1
        self._id_to_obj = np.full(size + 1, -1, dtype=np.int64)
        for k, v in ids.items():
            self._id_to_obj[k] = v
        # the same table on the device, for the kernels in sim.kernels
        self.id_table = mi.Int32(self._id_to_obj.astype(np.int32))
        self.id_table_size = len(self._id_to_obj)
        self._tables = None

    def in_band(self, band: str) -> "MitsubaScene":
        """This scene for ``band``, sharing the loaded shapes where both bands hold the same
        ones (:attr:`bands_alike`: no clear glass): the same Mitsuba scene, so the same hits,
        without loading it again (≈ 3 ms a board scene, twice a rendered view)."""
        if band not in BANDS:
            raise ArgumentError(f"band must be one of {BANDS}, found {band!r}")
        if band == self.band:
            return self
        if not self.bands_alike:
            return MitsubaScene(self.scene, band)
        twin = object.__new__(MitsubaScene)
        twin.__dict__.update(self.__dict__)
        twin.band, twin._tables = band, None
        return twin

    @property
    def tables(self):
        """Per-object material parameters on the device (built on first use)."""
        if self._tables is None:
            from sim.kernels import MaterialTables
            self._tables = MaterialTables(self.scene, self.band)
        return self._tables

    def cast(self, origin: np.ndarray, dirs: np.ndarray) -> Hits:
        """First hits of rays from ``origin`` (3,) — or one origin per ray, (N, 3) — along unit
        ``dirs`` (N, 3); N may be 0 (no hits: Dr.Jit aborts the process on a cast of no rays)."""
        n = len(dirs)
        if self.empty or n == 0:
            return Hits(np.full(n, np.inf), np.full((n, 3), np.nan), np.zeros((n, 3)), np.full(n, -1, np.int64))
        with SCENE_LOCK:
            return self._cast(origin, dirs)

    def _cast(self, origin: np.ndarray, dirs: np.ndarray) -> Hits:
        mi, dr = self.mi, self._dr
        n = len(dirs)
        d32 = np.ascontiguousarray(dirs, dtype=np.float32)
        o = np.asarray(origin, dtype=np.float64)
        if o.ndim == 2:
            o32 = np.ascontiguousarray(o, dtype=np.float32)
            po = mi.Point3f(o32[:, 0], o32[:, 1], o32[:, 2])
        else:
            o = o.reshape(3)
            po = mi.Point3f(*[float(v) for v in o])
        ray = mi.Ray3f(po, mi.Vector3f(d32[:, 0], d32[:, 1], d32[:, 2]))
        si = self._mi_scene.ray_intersect(ray, mi.RayFlags.Minimal, True)
        sid = dr.reinterpret_array(mi.UInt32, si.shape)
        # one kernel for the three: read one by one, each read traced the rays again
        dr.eval(si.t, sid, si.n)
        t32 = si.t.numpy()
        sid = sid.numpy()
        nn = si.n.numpy()
        if nn.shape == (3, n):
            nn = nn.T
        valid = t32 < 1e30
        obj = np.where(valid, self._id_to_obj[np.minimum(sid, len(self._id_to_obj) - 1)], -1)
        valid &= obj >= 0
        t = np.where(valid, t32.astype(np.float64), np.inf)
        # float64 hit points from the float32 distance (Mitsuba's own point is float32 too)
        p = o + d32.astype(np.float64) * np.where(valid, t, np.nan)[:, None]
        nn = nn.astype(np.float64)
        # face the normal toward the viewer (all our surfaces are seen from both sides)
        flip = np.einsum("ij,ij->i", nn, d32) > 0
        nn[flip] *= -1
        return Hits(t, p, nn, obj.astype(np.int64))


_RAY_CACHE: dict = {}


def subpixel_offsets(samples_per_axis: int) -> np.ndarray:
    """Stratified sample offsets (S², 2) within a pixel, in pixels, centred on 0."""
    k = int(samples_per_axis)
    g = (np.arange(k) + 0.5) / k - 0.5
    gx, gy = np.meshgrid(g, g)
    return np.stack([gx.ravel(), gy.ravel()], 1)


def _camera_key(camera: CameraModel):
    return (camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy, tuple(camera.dist))


def _normalized_map(camera: CameraModel) -> np.ndarray:
    """Undistorted normalised coordinates (H, W, 2) float64 of every pixel centre (exact lens
    model, Newton); NaN where the model folds. Cached per camera."""
    key = ("map",) + _camera_key(camera)
    hit = _RAY_CACHE.get(key)
    if hit is None:
        hit = camera.normalized_from_pixels(camera.pixel_grid())
        hit.setflags(write=False)
        if len(_RAY_CACHE) > 64:
            _RAY_CACHE.clear()
        _RAY_CACHE[key] = hit
    return hit


def _unit(xy: np.ndarray) -> np.ndarray:
    d = np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], axis=-1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _interpolate_map(nm: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Bilinear interpolation (and linear extrapolation half a pixel past the border) of the
    pixel-centre map (H, W, 2) at pixel positions (..., 2). The map is smooth: the rays it gives
    are within 0.002 px of the exact lens model (at worst at the border, where it extrapolates;
    tests/sim/test_raycast.py), far below anything a pixel can show."""
    h, w = nm.shape[:2]
    x0 = np.clip(np.floor(uv[..., 0]).astype(np.int64), 0, w - 2)
    y0 = np.clip(np.floor(uv[..., 1]).astype(np.int64), 0, h - 2)
    fx = (uv[..., 0] - x0)[..., None]
    fy = (uv[..., 1] - y0)[..., None]
    return ((nm[y0, x0] * (1 - fx) + nm[y0, x0 + 1] * fx) * (1 - fy)
            + (nm[y0 + 1, x0] * (1 - fx) + nm[y0 + 1, x0 + 1] * fx) * fy)


def camera_rays(camera: CameraModel, samples_per_axis: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Unit ray directions (S, H·W, 3) float32 in the camera frame for every pixel, S =
    samples², through the exact (distorted) lens model, and a mask (S, H·W) of the rays the
    lens model defines (where it folds, far outside the image, the ray is (0, 0, 1) and False).
    The centre rays are exact; sub-pixel rays are interpolated between them. Cached per camera."""
    key = ("rays", samples_per_axis) + _camera_key(camera)
    hit = _RAY_CACHE.get(key)
    if hit is not None:
        return hit
    nm = _normalized_map(camera)
    if samples_per_axis == 1:
        xy = nm.reshape(1, -1, 2)
    else:
        grid = camera.pixel_grid().reshape(-1, 2)
        xy = np.stack([_interpolate_map(nm, grid + o) for o in subpixel_offsets(samples_per_axis)])
    ok = np.all(np.isfinite(xy), axis=-1)
    rays = np.where(ok[..., None], _unit(np.nan_to_num(xy)), [0.0, 0.0, 1.0]).astype(np.float32)
    rays.setflags(write=False)
    ok.setflags(write=False)
    if len(_RAY_CACHE) > 64:
        _RAY_CACHE.clear()
    _RAY_CACHE[key] = (rays, ok)
    return rays, ok


_DEVICE: dict = {}


def camera_rays_device(camera: CameraModel):
    """The centre rays of :func:`camera_rays` as a Mitsuba ``Vector3f`` (H·W), kept on the
    device so a frame does not upload them again, with their mask (H·W,). Cached per camera."""
    rays, ok = camera_rays(camera, 1)
    key = ("centre",) + _camera_key(camera)
    hit = _DEVICE.get(key)
    if hit is None:
        mi = mitsuba()
        flat = rays[0]
        hit = mi.Vector3f(*(np.ascontiguousarray(flat[:, c]) for c in range(3)))
        if len(_DEVICE) > 64:
            _DEVICE.clear()
        _DEVICE[key] = hit
    return hit, ok[0]


def subpixel_rays_device(camera: CameraModel, pixels: np.ndarray, samples_per_axis: int):
    """Stratified sub-pixel rays for some pixels, on the device: a ``Vector3f`` of S·M rays
    (sample-major) for flat pixel indices ``pixels`` (M,), interpolated between the exact
    centre rays inside one Dr.Jit kernel, and their mask (S·M,)."""
    mi = mitsuba()
    import drjit as dr
    key = ("map_dev",) + _camera_key(camera)
    hit = _DEVICE.get(key)
    h, w = camera.height, camera.width
    if hit is None:
        nm = _normalized_map(camera)
        ok_map = np.all(np.isfinite(nm), axis=-1)
        clean = np.nan_to_num(nm).reshape(-1, 2)
        # whether the four centre rays of the cell whose top-left centre is (x0, y0) are all
        # defined, at index y0·w + x0 (x0 < w − 1, y0 < h − 1): one look-up per sub-pixel ray
        cell_ok = np.zeros((h, w), dtype=bool)
        cell_ok[:-1, :-1] = ok_map[:-1, :-1] & ok_map[:-1, 1:] & ok_map[1:, :-1] & ok_map[1:, 1:]
        hit = (mi.Float(np.ascontiguousarray(clean[:, 0])), mi.Float(np.ascontiguousarray(clean[:, 1])),
               cell_ok.ravel())
        _DEVICE[key] = hit
    mx, my, cell_ok = hit
    offs = subpixel_offsets(samples_per_axis)
    pix = np.asarray(pixels, dtype=np.int64)
    col, row = (pix % w).astype(np.int32), (pix // w).astype(np.int32)
    # sample-major: ray s·M + m is pixel m at offset s (summed in float64, then rounded)
    px = (col[None, :] + offs[:, :1]).astype(np.float32).ravel()
    py = (row[None, :] + offs[:, 1:]).astype(np.float32).ravel()
    u, v = mi.Float(px), mi.Float(py)
    x0 = dr.clip(mi.Int32(dr.floor(u)), 0, w - 2)
    y0 = dr.clip(mi.Int32(dr.floor(v)), 0, h - 2)
    fx, fy = u - mi.Float(x0), v - mi.Float(y0)
    i00 = mi.UInt32(y0 * w + x0)

    def bil(a):
        g = lambda off: dr.gather(mi.Float, a, i00 + off)  # noqa: E731
        return (g(0) * (1 - fx) + g(1) * fx) * (1 - fy) + (g(w) * (1 - fx) + g(w + 1) * fx) * fy

    d = dr.normalize(mi.Vector3f(bil(mx), bil(my), 1.0))
    # a sub-pixel ray is defined where the centre rays around it are: the cell it falls in
    # (offsets within ±½ px, so its left column is the pixel's or the one before)
    dx = np.floor(offs[:, :1]).astype(np.int32)
    dy = np.floor(offs[:, 1:]).astype(np.int32)
    x0n = np.clip(col[None, :] + dx, 0, w - 2)
    y0n = np.clip(row[None, :] + dy, 0, h - 2)
    ok = cell_ok[(y0n * w + x0n).ravel()]
    return d, ok
