"""Direct lighting as Dr.Jit kernels on Mitsuba's ray queries.

One call renders one bundle of camera rays: Mitsuba finds the first hits, then — fused into the
same Dr.Jit kernel (LLVM on the CPU's cores, or CUDA), with no per-pixel Python — each hit's albedo (material or
printed checker), a shadow ray toward every light, the projectors' dot patterns looked up as
bilinear textures, and the cosθ/r² fall-off. Only the results come back to numpy.

Radiometry in image units: a Lambertian surface of albedo ρ lit by a source of intensity I at
distance r, at angle θ from its normal, returns ρ·I·cosθ / r² (the Lambertian 1/π and the
camera's gain are folded into I), plus a normalised Blinn–Phong lobe for glossy materials. A
projector is a point source whose intensity varies with direction as its pattern; shadows are
shadow rays, never a rule.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.transforms import invert_T
from scenes.geometry import CheckerTexture
from scenes.scene import Scene
from sim.errors import TextureTypeError
from sim.mitsuba_backend import SCENE_LOCK, mitsuba
from sim.pattern import DotPattern


@dataclass(frozen=True, eq=False)
class Projector:
    """One Kinect's IR projector as a light: its pose, its pattern and its power.

    ``power`` is the value (image units) a white surface facing the projector at 1 m returns
    where a dot of relative intensity 1 falls.
    """

    T_world_proj: np.ndarray
    pattern: DotPattern
    power: float = 350.0
    name: str = "projector"


_TEXTURES: dict = {}


def _pattern_texture(pattern: DotPattern):
    mi = mitsuba()
    import drjit as dr
    key = id(pattern)
    hit = _TEXTURES.get(key)
    if hit is None or hit[0] is not pattern:
        # use_accel=False: on a GPU the texture units place a lookup within a texel in steps of
        # 1/256, which would coarsen the dots' bilinear profile (and so the depth); the CPU
        # interpolates exactly either way, and renders the same bits
        tex = mi.Texture2f(mi.TensorXf(pattern.image[..., None]), use_accel=False, filter_mode=dr.FilterMode.Linear,
                           wrap_mode=dr.WrapMode.Clamp)
        _TEXTURES[key] = hit = (pattern, tex)
    return hit[1]


class MaterialTables:
    """Per-object material and texture parameters as Dr.Jit arrays, indexed by object.

    In the ``nir`` band a surface that transmits (glass, lamp lenses) has no glossy lobe: a
    smooth pane reflects the projector like a mirror, and a mirror's glint of a point source is
    a point, where a Blinn–Phong lobe would spread lit dots over the pane (the lobe stays for
    the colour camera, whose highlights come from extended lights).
    """

    def __init__(self, scene: Scene, band: str = "rgb"):
        mi = mitsuba()
        n = max(len(scene.objects), 1)
        base_nir, ink_nir = np.zeros(n), np.zeros(n)
        base_rgb, ink_rgb = np.zeros((n, 3)), np.zeros((n, 3))
        ks, shin = np.zeros(n), np.ones(n)
        has_tex = np.zeros(n, dtype=bool)
        T = np.tile(np.eye(4)[:3].ravel(), (n, 1))
        sq, nx, ny, ox, oy = np.ones(n), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n)
        for i, obj in enumerate(scene.objects):
            m = obj.material
            base_nir[i], base_rgb[i] = m.nir_albedo, m.rgb_albedo
            ks[i], shin[i] = m.specular, m.shininess
            if band == "nir" and m.nir_transmission > 0:
                ks[i] = 0.0
            tex = obj.texture
            if tex is not None:
                if not isinstance(tex, CheckerTexture):
                    raise TextureTypeError(f"object '{obj.name}': the renderer evaluates CheckerTexture, "
                                           f"found {type(tex).__name__}")
                has_tex[i] = True
                base_nir[i], base_rgb[i] = tex.paper.nir_albedo, tex.paper.rgb_albedo
                ink_nir[i], ink_rgb[i] = tex.ink.nir_albedo, tex.ink.rgb_albedo
                T[i] = invert_T(obj.T_world_obj)[:3].ravel()
                sq[i], (nx[i], ny[i]), (ox[i], oy[i]) = tex.square_size_m, tex.squares, tex.origin_m
        F = lambda a: mi.Float(np.asarray(a, dtype=np.float32))  # noqa: E731
        self.base_nir, self.ink_nir = F(base_nir), F(ink_nir)
        self.base_rgb = [F(base_rgb[:, c]) for c in range(3)]
        self.ink_rgb = [F(ink_rgb[:, c]) for c in range(3)]
        self.ks, self.shin = F(ks), F(shin)
        self.has_tex = mi.Bool(has_tex)
        self.any_tex = bool(has_tex.any())
        self.any_spec = bool((ks > 0).any())
        self.T = [F(T[:, k]) for k in range(12)]
        self.sq, self.nx, self.ny, self.ox, self.oy = F(sq), F(nx), F(ny), F(ox), F(oy)


def _gather(dr, mi, arr, idx, active):
    return dr.gather(mi.Float, arr, idx, active)


def _ink_mask(dr, mi, tables: MaterialTables, oid, p, active):
    """Where a hit lies on ink of a printed checker (Bool), evaluated in the object's frame."""
    g = lambda a: _gather(dr, mi, a, oid, active)  # noqa: E731
    has = dr.gather(mi.Bool, tables.has_tex, oid, active) & active
    T = [g(a) for a in tables.T]
    lx = T[0] * p.x + T[1] * p.y + T[2] * p.z + T[3]
    ly = T[4] * p.x + T[5] * p.y + T[6] * p.z + T[7]
    s = g(tables.sq)
    i = dr.floor((lx - g(tables.ox)) / s) + 1
    j = dr.floor((ly - g(tables.oy)) / s) + 1
    inside = (i >= 0) & (i < g(tables.nx)) & (j >= 0) & (j < g(tables.ny))
    ij = i + j
    even = (ij - 2 * dr.floor(ij * 0.5)) < 0.5
    return has & inside & even


def _point_light(dr, mi, scene_mi, p, n, view, pos, ks, shin, active, want_spec):
    """(cosθ/r², specular factor) of a point source at ``pos`` for hits p with normals n."""
    L = pos - p
    r2 = dr.squared_norm(L)
    inv_r = dr.rsqrt(r2)
    Ld = L * inv_r
    cos = dr.dot(n, Ld)
    lit = active & (cos > 0)
    eps = 1e-4 * (1 + dr.maximum(dr.maximum(dr.abs(p.x), dr.abs(p.y)), dr.abs(p.z)))
    start = p + n * eps
    dist = dr.sqrt(dr.squared_norm(pos - start))
    sray = mi.Ray3f(start, Ld, dist * (1 - 1e-5), 0.0, mi.Color0f())
    vis = lit & ~scene_mi.ray_test(sray, lit)
    diffuse = dr.select(vis, cos * inv_r * inv_r, 0.0)
    spec = mi.Float(0.0)
    if want_spec:
        V = dr.normalize(view - p)
        H = dr.normalize(Ld + V)
        nh = dr.clip(dr.dot(n, H), 0.0, 1.0)
        spec = dr.select(vis & (ks > 0), ks * (shin + 8) / 8 * dr.power(nh, shin) * inv_r * inv_r, 0.0)
    return diffuse, spec


def shade_rays(mscene, tables: MaterialTables, dirs_cam, T_world_cam: np.ndarray, band: str,
               projectors=(), lamps=(), ambient=0.0) -> dict:
    """Trace and light a bundle of camera rays.

    Parameters
    ----------
    mscene : sim.raycast.MitsubaScene
    tables : MaterialTables of the same scene
    dirs_cam : mitsuba Vector3f (N)
        Unit ray directions in the camera frame.
    T_world_cam : (4, 4)
    band : ``"nir"`` or ``"rgb"``
    projectors : sequence of Projector (``nir`` only)
    lamps : sequence of scenes.scene.Lamp
    ambient : float (nir) or (3,) (rgb)

    Returns
    -------
    dict of numpy float32 arrays: ``laser`` (N,) and ``other`` (N,) for nir, ``rgb`` (N, 3) for
    rgb; ``t`` (N,) distance along the ray (inf for no hit), ``obj`` (N,) int32 object index or
    −1, ``key`` (N,) the albedo (mean over RGB), whose steps mark printed edges.
    """
    with SCENE_LOCK:     # see sim.mitsuba_backend.SCENE_LOCK
        return _shade_rays(mscene, tables, dirs_cam, T_world_cam, band, projectors, lamps, ambient)


def _shade_rays(mscene, tables, dirs_cam, T_world_cam, band, projectors, lamps, ambient) -> dict:
    mi = mitsuba()
    import drjit as dr
    scene_mi = mscene._mi_scene
    R = mi.Matrix3f(np.asarray(T_world_cam[:3, :3], dtype=np.float32))
    o = mi.Point3f(*[float(v) for v in T_world_cam[:3, 3]])
    d = R @ dirs_cam
    ray = mi.Ray3f(o, d)
    si = scene_mi.ray_intersect(ray, mi.RayFlags.Minimal, True)
    valid = si.is_valid()
    sid = dr.reinterpret_array(mi.UInt32, si.shape)
    oid_i = dr.gather(mi.Int32, mscene.id_table, dr.minimum(sid, mscene.id_table_size - 1), valid)
    oid_i = dr.select(valid, oid_i, -1)
    valid &= oid_i >= 0
    oid = mi.UInt32(dr.maximum(oid_i, 0))
    p = ray(si.t)
    n = si.n
    n = dr.select(dr.dot(n, d) > 0, -n, n)
    ink = _ink_mask(dr, mi, tables, oid, p, valid) if tables.any_tex else mi.Bool(False)
    g = lambda a: _gather(dr, mi, a, oid, valid)  # noqa: E731
    ks, shin = (g(tables.ks), g(tables.shin)) if tables.any_spec else (mi.Float(0.0), mi.Float(1.0))
    out = {}
    if band == "nir":
        rho = dr.select(ink, g(tables.ink_nir), g(tables.base_nir))
        rho = dr.select(valid, rho, 0.0)
        n_rays = dr.width(d)
        other = rho * float(ambient)
        for lamp in lamps:
            diff, spec = _point_light(dr, mi, scene_mi, p, n, o, mi.Point3f(*[float(x) for x in lamp.position_m]), ks,
                                      shin, valid,
                                      tables.any_spec)
            other += lamp.nir_intensity * (rho * diff + spec)
        laser = dr.zeros(mi.Float, n_rays)
        for pr in projectors:
            Tpw = invert_T(pr.T_world_proj)
            Rp = mi.Matrix3f(Tpw[:3, :3].astype(np.float32))
            q = Rp @ p + mi.Vector3f(*[float(v) for v in Tpw[:3, 3]])
            w, h = pr.pattern.size
            cx, cy = pr.pattern.principal_point
            f = pr.pattern.focal_px
            u = (f * q.x / q.z + cx + 0.5) / w   # texel centres at (i + 0.5) / w
            v = (f * q.y / q.z + cy + 0.5) / h
            inside = valid & (q.z > 1e-6) & (u >= 0) & (u <= 1) & (v >= 0) & (v <= 1)
            pat = _pattern_texture(pr.pattern).eval(mi.Point2f(u, v), inside)[0]
            pos = mi.Point3f(*[float(x) for x in pr.T_world_proj[:3, 3]])
            diff, spec = _point_light(dr, mi, scene_mi, p, n, o, pos, ks, shin, inside, tables.any_spec)
            laser += dr.select(inside, pr.power * pat * (rho * diff + spec), 0.0)
        key = rho
        planes = [laser, other]
    else:
        amb = np.broadcast_to(np.asarray(ambient, dtype=np.float64), (3,))
        rho = [dr.select(valid, dr.select(ink, g(tables.ink_rgb[c]), g(tables.base_rgb[c])), 0.0) for c in range(3)]
        acc = [rho[c] * float(amb[c]) for c in range(3)]
        for lamp in lamps:
            diff, spec = _point_light(dr, mi, scene_mi, p, n, o, mi.Point3f(*[float(x) for x in lamp.position_m]), ks,
                                      shin, valid,
                                      tables.any_spec)
            for c in range(3):
                acc[c] += lamp.rgb_intensity[c] * (rho[c] * diff + spec)
        key = (rho[0] + rho[1] + rho[2]) / 3
        planes = acc
    t = dr.select(valid, si.t, dr.inf)
    # one evaluation for everything: evaluating parts apart would trace the rays again
    dr.eval(planes, t, oid_i, key)
    if band == "nir":
        out["laser"], out["other"] = planes[0].numpy(), planes[1].numpy()
    else:
        out["rgb"] = np.stack([a.numpy() for a in planes], axis=1)
    out["t"] = t.numpy()
    out["obj"] = oid_i.numpy()
    out["key"] = key.numpy()
    return out
