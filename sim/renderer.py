"""The synthetic Kinect: one sensor's IR (projector on, or blocked with lamps lit), raw depth
made by correlation, and Bayer RGB, each with the exact truth it was made from.

Per frame: Mitsuba casts one ray bundle per camera through the exact lens model (distortion
included), ``sim.kernels`` lights the hits (shadow rays toward the projector and the lamps),
optics blur, exposure, detector noise and quantisation follow; depth comes from
``sim.matching`` on the noisy 10-bit projector-on image, and carries the (5, 4) px offset.
"""
from __future__ import annotations

import functools
import hashlib
import pickle
import threading
from dataclasses import dataclass, field
from typing import Callable

import cv2
import numpy as np

from calib.camera import CameraModel
from calib.parallel import beside
from calib.errors import ArgumentTypeError
from calib.memo import ArrayMemo, BoundedMemo
from calib.kinect import RAW_INVALID, KinectModel
from calib.transforms import make_T
from scenes.geometry import Rectangle, SceneObject
from scenes.materials import Material
from scenes.scene import Scene
from sim.bayer import demosaic_grbg, mosaic_grbg
from sim.errors import NothingInViewError, RenderRequestError
from sim.matching import MatcherSettings, PS1080Matcher
from sim.noise import IR_NOISE, RGB_NOISE, DetectorNoise
from sim.pattern import DotPattern, make_dot_pattern
from sim.raycast import MitsubaScene, camera_rays, camera_rays_device, subpixel_rays_device
from sim.kernels import Projector, shade_rays

IR_MAX = 1023  # 10-bit IR stream


@dataclass(frozen=True)
class RenderSettings:
    """How frames are made.

    Parameters
    ----------
    projector_samples, lamp_samples, rgb_samples : int
        Rays per pixel per axis (stratified): projector-on IR (the pattern is pre-filtered, so 1
        is exact on smooth surfaces), lamp-lit IR and RGB (sharp printed edges need more).
    blur_sigma_px : float
        Gaussian optics blur of both cameras (px).
    projector_power : float
        10-bit counts a white surface facing the projector at 1 m returns on a unit dot. 450
        with the camera's gain and noise (``sim.noise.IR_NOISE``) set together on real data
        (``docs/fidelity.md``): a real unit keeps the depth of a toner square (10 %)
        at 3 m, and its 10-bit stream does not saturate on white paper at 0.6 m (here ≈ 1 % of
        the pixels at the dots' peaks).
    lamp_exposure : float
        Lamp-lit IR: the 99.5th percentile of the image is exposed to this many counts (the
        operator sets lamps and gain so the board is bright but not clipped).
    rgb_exposure : float
        Colour: the 99.5th percentile of the brightest channel is exposed to this fraction of 255
        (the Kinect's colour camera runs auto exposure).
    ir_noise, rgb_noise : DetectorNoise
    matcher : MatcherSettings
    pattern_seed : int
        Seed of the projector's dot pattern (a Kinect's pattern is fixed; all units share one).
    pattern_haze : float
        Diffuse projector light between the dots, relative to a dot's peak
        (:func:`sim.pattern.make_dot_pattern`): 0.2 for every scene — one projector, one glow.
        It is what keeps a board's squares visible under the dots after the paper's 3 × 3
        median filter at 2–3 m, as in the paper's Fig. 3 (at 0 the paper's method finds the
        board at 0.7–1.3 m only).
    """

    projector_samples: int = 1
    lamp_samples: int = 4
    rgb_samples: int = 4
    blur_sigma_px: float = 0.45
    projector_power: float = 450.0
    lamp_exposure: float = 800.0
    rgb_exposure: float = 0.85
    ir_noise: DetectorNoise = IR_NOISE
    rgb_noise: DetectorNoise = RGB_NOISE
    matcher: MatcherSettings = field(default_factory=MatcherSettings)
    pattern_seed: int = 0
    pattern_haze: float = 0.2


@dataclass
class KinectFrame:
    """What one sensor delivered at one instant, and the truth it was made from.

    Attributes
    ----------
    ir : (480, 640) uint16 or None
        10-bit IR image.
    ir_projector : bool or None
        Whether the projector lit the IR image (False: projector blocked); None without an IR
        image.
    lamps : bool
        Whether lamps were lit.
    raw_depth : (480, 640) uint16 or None
        11-bit raw depth as the sensor outputs it, with the (5, 4) px offset; 2047 no data.
    bayer : (480, 640) uint8 or None
        GRBG Bayer colour image.
    rgb : (480, 640, 3) uint8 or None
        The Bayer image demosaiced (R, G, B order).
    z_true : (480, 640) float32
        True z (m, along the IR optical axis) of the surface seen at each IR pixel centre;
        NaN where the ray hits nothing.
    ir_object : (480, 640) int16 or None
        Index in ``object_names`` of the first surface each IR pixel-centre ray meets, glass
        included (what the pixel looks at: the windshield, not the cabin behind it), −1 for none;
        cast when first read (``object_truth``). Like ``ir`` and ``z_true`` it is on the IR image's
        grid; ``raw_depth`` carries the (5, 4) px offset (``KinectModel.undo_depth_offset`` aligns
        it).
    object_names : tuple of str
        The scene's object names, in scene order.
    T_world_ir, T_world_rgb : (4, 4)
        Poses of the two cameras.
    """

    sensor: str
    ir: np.ndarray | None = None
    ir_projector: bool | None = None
    lamps: bool = False
    raw_depth: np.ndarray | None = None
    bayer: np.ndarray | None = None
    rgb: np.ndarray | None = None
    z_true: np.ndarray | None = None
    ir_object: np.ndarray | None = field(default=None, repr=False)   # repr would cast it
    object_names: tuple[str, ...] = ()
    T_world_ir: np.ndarray = field(default_factory=lambda: np.eye(4))
    T_world_rgb: np.ndarray = field(default_factory=lambda: np.eye(4))
    #: Makes ``ir_object`` when first read (one more ray cast per frame, which most frames'
    #: users never need); replaced by its result then.
    object_truth: Callable[[], np.ndarray] | None = field(default=None, repr=False, compare=False)

    def __getattribute__(self, name):
        if name == "ir_object":
            d = object.__getattribute__(self, "__dict__")
            if d.get("ir_object") is None and d.get("object_truth") is not None:
                d["ir_object"], d["object_truth"] = d["object_truth"](), None
        return object.__getattribute__(self, name)

    def replaced(self, **changes) -> "KinectFrame":
        """A copy with ``changes`` (field → value) in which ``ir_object`` stays unmade until
        read: ``dataclasses.replace`` reads every field, and so would cast it (≈ 0.15 s a frame)."""
        new = object.__new__(type(self))
        d = object.__getattribute__(new, "__dict__")
        d.update(object.__getattribute__(self, "__dict__"))
        unknown = set(changes) - set(d)
        if unknown:
            raise ArgumentTypeError(f"KinectFrame.replaced: no field {sorted(unknown)}")
        d.update(changes)
        return new

    def object_mask(self, name_prefix) -> np.ndarray:
        """IR pixels (480, 640) bool that look at an object whose name starts with
        ``name_prefix`` (a str, or a tuple of them: ``"car_window_"``, ``("car_tyre_",)``).

        Raises
        ------
        RenderRequestError
            If the frame carries no object truth, or no object of the scene has such a name.
        """
        if self.ir_object is None:
            raise RenderRequestError(f"sensor {self.sensor}: this frame carries no object truth (ir_object)")
        ids = [i for i, n in enumerate(self.object_names) if n.startswith(name_prefix)]
        if not ids:
            raise RenderRequestError(f"sensor {self.sensor}: no scene object's name starts with {name_prefix!r}; "
                                     f"the scene has {list(self.object_names)}")
        return np.isin(self.ir_object, ids)


@functools.lru_cache(maxsize=4)
def dot_pattern(seed: int, haze: float = 0.0) -> DotPattern:
    """The dot pattern of ``seed`` (cached: drawing it takes a second)."""
    return make_dot_pattern(seed, haze=haze)


def _edges(obj: np.ndarray, t: np.ndarray, key: np.ndarray) -> np.ndarray:
    """Pixels (H, W) bool within two pixels of an edge of the one-ray image: another object, a
    depth step of more than 2 %, or an albedo step (printed edges)."""
    k3 = np.ones((3, 3), np.uint8)

    def spread(a):
        a = np.ascontiguousarray(a, dtype=np.float32)
        return cv2.dilate(a, k3), cv2.erode(a, k3)

    o_hi, o_lo = spread(obj)
    t_hi, t_lo = spread(np.where(np.isfinite(t), t, np.float32(1e9)))
    k_hi, k_lo = spread(key)
    e = (o_hi != o_lo) | (t_hi - t_lo > 0.02 * t_lo) | (k_hi - k_lo > 0.02)
    return cv2.dilate(e.astype(np.uint8), k3).astype(bool)


def render_view(mscene: MitsubaScene, camera: CameraModel, T_world_cam: np.ndarray, samples: int, band: str,
                projectors=(), lamps=(), ambient=0.0):
    """Render one camera view with adaptive anti-aliasing.

    One ray per pixel centre everywhere; then ``samples``² stratified rays per pixel, averaged,
    wherever the one-ray image has an edge (object, depth or albedo step) — the only places
    where a pixel's integral differs from its centre value for our scenes (the dot pattern is
    pre-filtered, see ``sim.pattern``).

    Returns
    -------
    values : (H, W, C) float32
        ``nir``: C = 2, (laser part, other light); ``rgb``: C = 3, linear R, G, B.
    t : (H·W,) float32
        Distance along each centre ray to its hit (inf for none).
    obj : (H·W,) int32
        Object index hit by each centre ray, −1 for none.
    """
    h, w = camera.height, camera.width

    def shade(dirs):
        r = shade_rays(mscene, mscene.tables, dirs, T_world_cam, band, projectors, lamps, ambient)
        vals = np.stack([r["laser"], r["other"]], 1) if band == "nir" else r["rgb"]
        return vals, r

    rays1, ok1 = camera_rays_device(camera)
    vals, r = shade(rays1)
    obj = np.where(ok1, r["obj"], -1)
    t = np.where(obj >= 0, r["t"], np.inf)
    vals[obj < 0] = 0.0
    if samples > 1:
        edge = _edges(obj.reshape(h, w), t.reshape(h, w), r["key"].reshape(h, w)).ravel()
        idx = np.nonzero(edge)[0]
        if idx.size:
            sub, ok_sub = subpixel_rays_device(camera, idx, samples)
            vs, rs = shade(sub)
            vs[~ok_sub | (rs["obj"] < 0)] = 0.0
            vals[idx] = vs.reshape(samples * samples, idx.size, -1).mean(0)
    return vals.reshape(h, w, -1), t, obj


# linear value (8-bit units, 1/16 steps) → sRGB-encoded 8-bit value
_LUT_STEPS_PER_UNIT = 16
_lin = np.arange(256 * _LUT_STEPS_PER_UNIT) / (255.0 * _LUT_STEPS_PER_UNIT)
_SRGB_LUT = np.clip(np.rint(255.0 * np.where(_lin <= 0.0031308, 12.92 * _lin,
                                               1.055 * np.power(_lin, 1 / 2.4) - 0.055)), 0, 255).astype(np.uint8)
del _lin


def _exposure_peak(values: np.ndarray) -> float:
    """The level auto exposure maps near the top of the range: the 99.5th percentile of the
    pixels that receive any light (so a small object alone in the dark is exposed, not the
    black around it), read on every other row and column as a camera's metering does; 1 for a
    black image."""
    v = values[::2, ::2]
    lit = v[v > 0]
    if lit.size < 16:
        lit = values[values > 0]
    return float(np.percentile(lit, 99.5)) if lit.size else 1.0


def _blur(img: np.ndarray, sigma: float) -> np.ndarray:
    if sigma <= 0:
        return img
    return cv2.GaussianBlur(img, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)


#: Matchers by their sensor model and settings (:attr:`KinectRenderer.matcher`): the experiment's
#: stages each make renderers of the rig's sensors (network capture, floor, each scan), and a
#: matcher (its reference image, 0.1–0.3 s) is a function of the model and the settings alone; a
#: matcher is read-only once made (its block matchers are per thread). The last few are kept
#: (each ≈ 10 MB).
_MATCHERS = BoundedMemo(8)


class KinectRenderer:
    """Renders what one Kinect sees.

    Parameters
    ----------
    kinect : KinectModel
        The sensor's true model (intrinsics, distortion, T_rgb_ir, depth model).
    settings : RenderSettings
    name : str
        The sensor's name, for errors and frames.
    """

    def __init__(self, kinect: KinectModel, settings: RenderSettings = RenderSettings(), name: str = "kinect"):
        self.kinect = kinect
        self.settings = settings
        self.name = name
        self.pattern = dot_pattern(settings.pattern_seed, settings.pattern_haze)
        self._matcher = None
        # frames of one sensor render on threads (sim.batch): the matcher is built once, the
        # caches change under a lock
        self._matcher_lock = threading.Lock()
        self._mscenes = BoundedMemo(4)
        self._views = BoundedMemo(self.VIEW_CACHE_SIZE)
        self._depths = ArrayMemo(self.DEPTH_MEMO_SIZE)

    @staticmethod
    def _kept(cache: BoundedMemo, key: tuple, scene: Scene, make: Callable[[], object]):
        """What ``make()`` returns for ``key`` of ``scene``, kept in ``cache`` for the next frames
        of the same scene object (scenes are immutable; the entry holds the object, so its id is
        not reused while kept)."""
        hit = cache.get(key)
        if hit is not None and hit[0] is scene:
            return hit[1]
        value = make()
        cache.put(key, (scene, value))
        return value

    def mitsuba_scene(self, scene: Scene, band: str) -> MitsubaScene:
        """The scene loaded into Mitsuba for one band, kept for the next frames of the same
        (immutable) scene object, as a sensor streams frames of a scene that stands still."""
        def load():
            # the other band's, where both hold the same shapes (a scene without clear glass)
            other = self._mscenes.get((id(scene), "rgb" if band == "nir" else "nir"))
            if other is not None and other[0] is scene:
                return other[1].in_band(band)
            return MitsubaScene(scene, band)
        return self._kept(self._mscenes, (id(scene), band), scene, load)

    #: Noise-free views kept (:meth:`_cached_view`): a static scene streamed from one pose, and
    #: a lamp-lit and a projector-lit view of it, each ≈ 3.7 MB.
    VIEW_CACHE_SIZE = 4

    def _cached_view(self, key: tuple, scene: Scene, make: Callable[[], tuple]) -> tuple:
        """The noise-free arrays of one view, made by ``make()`` or kept from the last frame
        with the same ``key`` (what was rendered: the stream, the pose, the lights on) of the
        same ``scene`` object. Every step before the noise is a function of those alone, so a
        sensor streaming a scene that stands still renders it once and draws only the noise
        and the matching each frame: the frames are the same bit for bit as rendered afresh.
        The arrays are read-only (they are shared between frames)."""
        def made():
            arrays = make()
            for a in arrays:
                a.setflags(write=False)
            return arrays

        return self._kept(self._views, key, scene, made)

    @staticmethod
    def _pose_key(T: np.ndarray) -> bytes:
        return np.ascontiguousarray(T, dtype=np.float64).tobytes()

    @classmethod
    def _projectors_key(cls, projectors) -> tuple:
        return tuple((cls._pose_key(p.T_world_proj), id(p.pattern), float(p.power)) for p in projectors)

    # --- lights ---------------------------------------------------------------------------
    def projector(self, T_world_ir: np.ndarray) -> Projector:
        """This sensor's projector as a light in the world."""
        return Projector(T_world_ir @ self.kinect.T_ir_projector, self.pattern,
                         self.settings.projector_power, name=f"{self.name} projector")

    # --- the chip's reference -------------------------------------------------------------
    @property
    def matcher(self) -> PS1080Matcher:
        """The correlation stage with its reference image, rendered once on first use: the
        pattern on a white plane at the depth model's reference distance, no noise. Shared by
        every renderer of the same sensor model and settings (:data:`_MATCHERS`)."""
        if self._matcher is not None:
            return self._matcher
        with self._matcher_lock:
            if self._matcher is None:
                try:
                    key = hashlib.blake2b(pickle.dumps((self.kinect, self.settings)), digest_size=32).digest()
                except (pickle.PicklingError, TypeError, AttributeError):
                    key = None      # a model or settings that cannot be pickled: a matcher of its own
                m = _MATCHERS.get(key) if key is not None else None
                if m is None:
                    m = self._build_matcher()
                    if key is not None:
                        _MATCHERS.put(key, m)
                self._matcher = m
        return self._matcher

    def _build_matcher(self) -> PS1080Matcher:
        """The pattern on the reference plane, noise-free, and the matcher holding it."""
        ms = self.settings.matcher
        P = ms.pad_px
        ir = self.kinect.ir
        # the chip's reference lives in the rectified (pinhole) geometry when it rectifies
        dist = np.zeros(5) if ms.rectify else ir.dist
        wide = CameraModel(ir.width + 2 * P, ir.height, ir.fx, ir.fy, ir.cx + P, ir.cy, dist)
        z_ref = self.kinect.depth.reference_distance_m
        plane = SceneObject("reference_plane", Rectangle(40.0, 40.0), Material("reference", 1.0, (1.0, 1.0, 1.0)),
                            make_T(np.eye(3), [0.0, 0.0, z_ref]))
        scene = Scene((plane,), (), ambient_nir=0.0)
        laser, other, _ = self._shade_ir(scene, np.eye(4), wide, [self.projector(np.eye(4))],
                                         self.settings.projector_samples)
        ref = _blur(laser + other, self.settings.blur_sigma_px)
        return PS1080Matcher(ref.astype(np.float32), ir, self.kinect.depth, ms)

    # --- IR -------------------------------------------------------------------------------
    def _shade_ir(self, scene: Scene, T_world_ir, camera: CameraModel, projectors, samples: int,
                  mscene: MitsubaScene | None = None):
        """(laser part (H, W), other light (H, W), true z (H, W) float32) of an IR view."""
        mscene = mscene or self.mitsuba_scene(scene, "nir")
        vals, t, _ = render_view(mscene, camera, T_world_ir, samples, "nir", projectors, scene.lamps,
                                 scene.ambient_nir)
        rays, _ = camera_rays(camera, 1)
        z = np.where(np.isfinite(t), t * rays[0][:, 2], np.float32(np.nan)).reshape(camera.height, camera.width)
        return np.ascontiguousarray(vals[..., 0]), np.ascontiguousarray(vals[..., 1]), z

    def render_ir(self, scene: Scene, T_world_ir: np.ndarray, projector_on: bool = True,
                  other_projectors=(), rng: np.random.Generator | None = None,
                  mscene: MitsubaScene | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(10-bit IR image (480, 640) uint16, true z (480, 640) float32 m).

        With ``projector_on`` this sensor's pattern (and any ``other_projectors`` that are on at
        the same time) lights the scene; otherwise the projector is blocked and only the lamps
        and the room light reach the camera, exposed automatically. True z is the depth along
        the optical axis of the surface at each pixel centre, NaN where nothing is hit.
        """
        rng = rng if rng is not None else np.random.default_rng(0)
        s = self.settings
        projectors = ([self.projector(T_world_ir)] + list(other_projectors)) if projector_on else list(other_projectors)
        samples = s.projector_samples if projector_on else s.lamp_samples

        def make():
            laser, other, z = self._shade_ir(scene, T_world_ir, self.kinect.ir, projectors, samples, mscene)
            laser, other = _blur(laser, s.blur_sigma_px), _blur(other, s.blur_sigma_px)
            if not projector_on:     # auto exposure: a function of the view, kept with it
                gain = s.lamp_exposure / _exposure_peak(laser + other)
                laser, other = laser * gain, other * gain
            return laser, other, z

        key = ("ir", self._pose_key(T_world_ir), self._projectors_key(projectors), samples, projector_on)
        laser, other, z = self._cached_view(key, scene, make)
        z = z.copy()
        return s.ir_noise.counts(laser, other, rng, IR_MAX), z

    #: Depth images kept by their IR image (:meth:`render_depth`): a scan stage renders the same
    #: frame (scene, pose, seed, projectors on) in several captures — each sensor alone for the
    #: interference measurement and again for the comparison, a slot of two as the pair measured.
    DEPTH_MEMO_SIZE = 16

    def render_depth(self, ir_projector: np.ndarray, *, memo: bool = True) -> np.ndarray:
        """Raw depth (480, 640) uint16 from a projector-on IR image, as the sensor outputs it:
        correlated against the reference, 11-bit, with the (5, 4) px offset of paper Eq. 2; a unit
        with a disparity distortion (``DepthModel.distortion``) reports the distorted values, which
        its model's correction undoes.

        The depth is a function of the IR image alone (this sensor's matcher is fixed): the last
        :attr:`DEPTH_MEMO_SIZE` are kept by the image (:class:`calib.memo.ArrayMemo`: ≈ 0.1 ms against
        ≈ 30 ms of matching), and the same image again returns a copy of its depth. ``memo=False`` matches
        it anew (what a benchmark of the matching needs)."""
        if not memo:
            return self._depth_of(ir_projector)
        return self._depths.kept(ir_projector, lambda: self._depth_of(ir_projector)).copy()

    def _depth_of(self, ir_projector: np.ndarray) -> np.ndarray:
        raw = self.matcher.raw(ir_projector)
        depth = self.kinect.depth
        if depth.distortion is not None:
            raw = depth.encode_raw(depth.distortion.distorted(np.where(raw < RAW_INVALID, raw, np.nan)))
        return self.kinect.apply_depth_offset(raw)

    # --- RGB ------------------------------------------------------------------------------
    def render_rgb(self, scene: Scene, T_world_ir: np.ndarray, rng: np.random.Generator | None = None,
                   mscene: MitsubaScene | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(Bayer GRBG (480, 640) uint8, demosaiced RGB (480, 640, 3) uint8)."""
        rng = rng if rng is not None else np.random.default_rng(0)
        s = self.settings
        cam = self.kinect.rgb
        T_world_rgb = T_world_ir @ self.kinect.T_ir_rgb

        def make():
            # The sensor behind the Bayer filter is linear: mosaic and expose (kept with the
            # view), then each frame its noise (in units of the 8-bit range) and the camera's
            # sRGB-like encoding to 8 bits.
            ms = mscene or self.mitsuba_scene(scene, "rgb")
            lin, _, _ = render_view(ms, cam, T_world_rgb, s.rgb_samples, "rgb", (), scene.lamps, scene.ambient_rgb)
            mosaic = mosaic_grbg(_blur(lin, s.blur_sigma_px))
            mosaic *= 255.0 * s.rgb_exposure / _exposure_peak(mosaic)
            return (mosaic,)

        (mosaic,) = self._cached_view(("rgb", self._pose_key(T_world_rgb), s.rgb_samples), scene, make)
        steps = s.rgb_noise.counts(np.zeros_like(mosaic), mosaic, rng, len(_SRGB_LUT) - 1, _LUT_STEPS_PER_UNIT)
        bayer = _SRGB_LUT[steps]
        return bayer, demosaic_grbg(bayer)

    # --- truth ----------------------------------------------------------------------------
    def true_z(self, scene: Scene, T_world_ir: np.ndarray, mscene: MitsubaScene | None = None) -> np.ndarray:
        """True z (480, 640) float32 in metres of the surface seen at each IR pixel centre,
        NaN where nothing is hit (clear glass is transparent to the IR, as on the sensor: z is
        that of what lies behind it)."""
        mscene = mscene or self.mitsuba_scene(scene, "nir")
        cam = self.kinect.ir
        # geometry only: no lights, so no shadow rays are traced for nothing
        _, t, _ = render_view(mscene, cam, T_world_ir, 1, "nir")
        rays, _ = camera_rays(cam, 1)
        return np.where(np.isfinite(t), t * rays[0][:, 2], np.float32(np.nan)).reshape(cam.height, cam.width)

    def seen_objects(self, scene: Scene, T_world_ir: np.ndarray) -> np.ndarray:
        """Index in ``scene.objects`` (480, 640) int16 of the first surface each IR pixel-centre
        ray meets, glass included (the colour band's geometry holds every object), −1 for none."""
        cam = self.kinect.ir
        rays, ok = camera_rays(cam, 1)
        T = np.asarray(T_world_ir, dtype=np.float64)
        hits = self.mitsuba_scene(scene, "rgb").cast(T[:3, 3], rays[0].astype(np.float64) @ T[:3, :3].T)
        return np.where(ok[0], hits.obj, -1).astype(np.int16).reshape(cam.height, cam.width)

    # --- everything at once -------------------------------------------------------------
    def render(self, scene: Scene, T_world_ir: np.ndarray, streams=("ir_projector", "depth", "rgb"),
               seed: int = 0, other_projectors=()) -> KinectFrame:
        """Render the requested streams of one frame.

        Parameters
        ----------
        scene : Scene
        T_world_ir : (4, 4)
            Pose of this sensor's IR camera.
        streams : iterable of str
            Any of ``ir_projector`` (IR with the projector on), ``ir_lamps`` (projector blocked,
            lamps lit), ``depth`` (needs the projector on; renders its IR if not asked for),
            ``rgb``.
        seed : int
            Seeds all noise of this frame: the same seed gives the same arrays.
        other_projectors : sequence of Projector
            Other sensors' projectors that are on at the same time (interference).

        Raises
        ------
        NothingInViewError
            If the IR camera sees nothing of the scene.
        RenderRequestError
            For an unknown stream name, or both IR modes at once.
        """
        streams = tuple(streams)
        known = {"ir_projector", "ir_lamps", "depth", "rgb"}
        unknown = [s for s in streams if s not in known]
        if unknown:
            raise RenderRequestError(f"sensor {self.name}: unknown stream(s) {unknown}; expected some of "
                                     f"{sorted(known)}")
        if "ir_projector" in streams and "ir_lamps" in streams:
            raise RenderRequestError(f"sensor {self.name}: a frame has one IR image: ask for 'ir_projector' "
                                     f"or 'ir_lamps', not both")
        rng = np.random.default_rng(seed)
        rng_ir, rng_rgb = rng.spawn(2)
        nir = self.mitsuba_scene(scene, "nir")
        frame = KinectFrame(self.name, T_world_ir=np.asarray(T_world_ir, dtype=np.float64),
                            T_world_rgb=T_world_ir @ self.kinect.T_ir_rgb, lamps=bool(scene.lamps))
        # The colour image needs nothing of the IR: drawn on another thread while this one
        # renders the IR and matches the depth (NumPy's and the codec's steps release Python's
        # lock; the matcher leaves part of the second core idle). Its own seed: the same bits.
        rgb = (beside(self.render_rgb, scene, T_world_ir, rng_rgb)
               if "rgb" in streams and len(streams) > 1 else None)
        try:
            self._render_ir_streams(frame, scene, T_world_ir, streams, rng_ir, nir, other_projectors)
        except BaseException:
            if rgb is not None and not rgb.cancel():
                rgb.exception()        # a frame that failed leaves no work running behind it
            raise
        if "rgb" in streams:
            frame.bayer, frame.rgb = rgb.result() if rgb is not None else self.render_rgb(scene, T_world_ir, rng_rgb)
        return frame

    def _render_ir_streams(self, frame: KinectFrame, scene: Scene, T_world_ir, streams, rng_ir, nir,
                           other_projectors) -> None:
        """:meth:`render`'s IR, depth and truth, into ``frame``."""
        z = None
        if "ir_lamps" in streams:
            frame.ir, z = self.render_ir(scene, T_world_ir, False, other_projectors, rng_ir, nir)
            frame.ir_projector = False
        if "ir_projector" in streams or "depth" in streams:
            ir, z = self.render_ir(scene, T_world_ir, True, other_projectors, rng_ir, nir)
            if "ir_projector" in streams:
                frame.ir, frame.ir_projector = ir, True
            if "depth" in streams:
                frame.raw_depth = self.render_depth(ir)
        if z is None:
            z = self.true_z(scene, T_world_ir, nir)
        frame.z_true = z
        frame.object_truth = functools.partial(self.seen_objects, scene, np.array(T_world_ir, dtype=np.float64))
        frame.object_names = tuple(o.name for o in scene.objects)
        if not np.isfinite(z).any():
            raise NothingInViewError(f"sensor {self.name} sees nothing: none of its IR camera's "
                                     f"{z.size} rays hits an object of the scene "
                                     f"({len(scene.objects)} objects); check its pose")
