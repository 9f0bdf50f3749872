"""Predicted measurement errors of a layout, before anything is mounted: the vehicle's height,
length and wheelbase as the fusion would measure them, from depth with the Kinect's noise σ(z).

The prediction is a light simulation: no dot pattern and no correlation (that is the full
render's job, ``sim.renderer``), only what the layout analysis knows (``planner.analysis``):

1. each sensor's depth image by casting one Mitsuba ray per pixel at the vehicle and the floor
   (lens model included), keeping what returns depth — a surface of IR albedo ≥
   ``planner.analysis.MIN_DEPTH_ALBEDO`` (not the cabin behind the glass), seen within
   ``planner.analysis.MAX_INCIDENCE_DEG`` of its normal, lit by the sensor's own projector (its
   shadow gives no depth);
2. the correlation window's two marks on a depth map (the PS1080 matches 9 × 9 px windows): each
   depth edge lands anywhere within a window (a displacement uniform in ±4 px, coherent over a
   window), and the depth noise of neighbouring pixels goes together (Gaussian σ(z),
   :meth:`calib.kinect.DepthModel.sigma_z_m`, correlated over a window); then quantised to the
   raw 11-bit levels and shifted by the (5, 4) px offset, as the sensor delivers it;
3. the rig the fusion uses: the true poses moved by a calibration error drawn per calibrated
   pair (``link_sigma``: rotation and translation, 1σ, composed along the calibration tree from
   the reference), or the true poses (``link_sigma=None``: the sensors' own part);
4. the empty bay's floor (``fusion.floor_file.calibrate_floor``) and the scan, measured by
   :func:`fusion.measure.measure_vehicle` exactly as a real scan is.

Repeated over ``trials`` noise draws, the errors against the vehicle's true dimensions give the
prediction: their RMS (and mean, the bias, and spread). It lives here, not in ``sim``, because it
runs the fusion's measurement (``sim`` may not import ``fusion``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from calib.kinect import RAW_INVALID
from calib.progress import ProgressCallback, notify
from calib.rig import Rig, RigSensor
from calib.transforms import invert_T, make_T, R_from_rotvec
from planner.analysis import MAX_INCIDENCE_DEG, MIN_DEPTH_ALBEDO, LayoutAnalysis
from planner.errors import LayoutError

__all__ = ["LinkSigma", "DEFAULT_LINK_SIGMA", "QuantityError", "PredictedErrors", "true_depth", "noisy_raw",
           "INTERVAL_SHARE", "INTERVAL_FIT_SHARE", "INTERVAL_Z", "INTERVAL_BIAS_MM", "INTERVAL_TAU_MM",
           "fit_interval", "interval_coverage", "interval_outcomes", "leave_one_layout_out", "virtual_depth",
           "predict_errors", "QUANTITIES"]

QUANTITIES = ("height", "length", "wheelbase")


@dataclass(frozen=True)
class LinkSigma:
    """1σ of one calibrated pair's relative pose: rotation (degrees, per axis) and translation
    (mm, per axis)."""

    rotation_deg: float = 0.04
    translation_mm: float = 2.5


#: What the exact network calibration reached per pair on the paper's rig (docs/network-calibration.md: 2.3–5.2 mm
#: and ≤ 0.08° per sensor, one or two pairs from the reference): 2.5 mm and 0.04° per pair.
DEFAULT_LINK_SIGMA = LinkSigma()
#: The PS1080's correlation window (px; docs: kinect-v1-sensor notes, ``sim.matching``).
CORRELATION_WINDOW_PX = 9
#: Depth frames of the empty bay per sensor for the floor (as the experiment's full run).
FLOOR_FRAMES = 4
#: The predicted interval holds this share of full simulations' outcomes on layouts it was not
#: fitted on: mean + b ± ``INTERVAL_Z`` · √(sd² + τ²), sd the trials' spread, b
#: (``INTERVAL_BIAS_MM``) and τ (``INTERVAL_TAU_MM``) what the light simulation leaves out (the
#: dot pattern, the correlation, the matcher's edges), per quantity: b the median of full minus
#: light, τ the smallest that holds ``INTERVAL_FIT_SHARE`` of the outcomes it is fitted on, a
#: share above the target so that the interval still holds the target on new layouts
#: (leave-one-layout-out over ``bench/bench_prediction_intervals.py``'s 40 cases: 85 %, 84 %,
#: 81 % held out; docs/planning.md, "Honest intervals"; tests/data/prediction_vs_full.json holds
#: the data, which the bench's ``--collect`` records take in ``cases``).
INTERVAL_SHARE = 0.80
INTERVAL_FIT_SHARE = 0.85
INTERVAL_Z = 1.2816          # a two-sided 80 % normal interval
INTERVAL_BIAS_MM = {"height": 5.51, "length": -0.02, "wheelbase": -2.72}
INTERVAL_TAU_MM = {"height": 10.94, "length": 1.52, "wheelbase": 4.58}


@dataclass(frozen=True)
class QuantityError:
    """One dimension's predicted error over the trials (mm): ``rms``, ``mean`` (bias), ``sd``;
    ``truth_mm``; ``failed``: trials whose measurement found no value (and why, first one)."""

    name: str
    truth_mm: float
    errors_mm: tuple
    failed: int = 0
    why_failed: str | None = None

    @property
    def rms_mm(self) -> float:
        """RMS error over the trials that found a value (mm); NaN when none did."""
        e = np.asarray(self.errors_mm, dtype=np.float64)
        return float(np.sqrt(np.mean(e ** 2))) if len(e) else float("nan")

    @property
    def mean_mm(self) -> float:
        """Mean error, the bias (mm); NaN when no trial found a value."""
        return float(np.mean(self.errors_mm)) if len(self.errors_mm) else float("nan")

    @property
    def sd_mm(self) -> float:
        """Standard deviation of the errors (mm); NaN when no trial found a value."""
        return float(np.std(self.errors_mm)) if len(self.errors_mm) else float("nan")

    @property
    def rms_percent(self) -> float:
        """RMS error as a percentage of the true dimension."""
        return 100.0 * self.rms_mm / self.truth_mm

    @property
    def interval_mm(self) -> tuple[float, float]:
        """(low, high) error (mm) that holds :data:`INTERVAL_SHARE` of full simulations' outcomes:
        mean + b ± :data:`INTERVAL_Z` · √(sd² + τ²), b = :data:`INTERVAL_BIAS_MM`, τ =
        :data:`INTERVAL_TAU_MM`; NaN when no trial found a value."""
        b, tau = INTERVAL_BIAS_MM.get(self.name, np.nan), INTERVAL_TAU_MM.get(self.name, np.nan)
        half = INTERVAL_Z * float(np.hypot(np.nan_to_num(self.sd_mm), tau))
        return (self.mean_mm + b - half, self.mean_mm + b + half)


@dataclass(frozen=True)
class PredictedErrors:
    """The prediction for one layout and vehicle: per quantity a :class:`QuantityError`."""

    vehicle: str
    trials: int
    link_sigma: LinkSigma | None
    quantities: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """The prediction as plain numbers (for JSON): vehicle, trials, the link σ (None: exact
        calibration) and per quantity its truth, RMS, mean, SD (mm), RMS %, failures and every trial's error."""
        return {"vehicle": self.vehicle, "trials": self.trials,
                "link_sigma": None if self.link_sigma is None else self.link_sigma.__dict__,
                **{q.name: {"truth_mm": q.truth_mm, "rms_mm": q.rms_mm, "mean_mm": q.mean_mm, "sd_mm": q.sd_mm,
                            "interval_mm": list(q.interval_mm), "interval_share": INTERVAL_SHARE,
                            "rms_percent": q.rms_percent, "failed": q.failed, "why_failed": q.why_failed,
                            "errors_mm": list(q.errors_mm)} for q in self.quantities.values()}}


def fit_interval(mean_mm, sd_mm, outcome_mm, share: float = INTERVAL_FIT_SHARE) -> tuple[float, float]:
    """(b, τ) (mm) of the interval mean + b ± :data:`INTERVAL_Z` · √(sd² + τ²) fitted to the
    ``outcome_mm`` (full simulations' errors) of predictions ``mean_mm`` ± ``sd_mm`` (arrays (K,),
    mm): b the median of outcome − mean, τ the smallest that holds ``share`` of the outcomes.

    Raises
    ------
    LayoutError
        No outcomes, or arrays of different lengths.
    """
    m, s, y = (np.asarray(v, dtype=np.float64).ravel() for v in (mean_mm, sd_mm, outcome_mm))
    if not len(y) or not len(m) == len(s) == len(y):
        raise LayoutError(f"interval fit: expected equal, non-empty arrays of means, spreads and outcomes, found "
                          f"lengths {len(m)}, {len(s)}, {len(y)}")
    b = float(np.median(y - m))
    need = np.abs(y - m - b) / INTERVAL_Z                  # the √(sd² + τ²) each outcome needs
    return b, float(np.sqrt(np.quantile(np.maximum(need ** 2 - s ** 2, 0.0), share, method="higher")))


def interval_outcomes(records: list, quantity: str) -> np.ndarray:
    """(K, 4) rows (case index, predicted mean, predicted sd, full-simulation outcome; mm) of one
    quantity from ``bench/bench_prediction_intervals.py``'s records: every outcome that both the
    prediction (all its trials) and the full simulation measured, on layouts the analysis does not
    say cannot measure it (the report gives no interval there, only the reason)."""
    out = []
    for i, r in enumerate(records):
        p = r["predicted"].get(quantity)
        if p is None or p["failed"] or not np.isfinite(p["mean_mm"]):
            continue
        if any(m.startswith(f"the {quantity} cannot be measured") for m in r["measurement_problems"]):
            continue
        out += [(i, p["mean_mm"], p["sd_mm"], y) for y in r["full_mm"][quantity] if y is not None and np.isfinite(y)]
    return np.array(out, dtype=np.float64).reshape(-1, 4)


def interval_coverage(mean_mm, sd_mm, outcome_mm, bias_mm: float, tau_mm: float) -> float:
    """Share of the ``outcome_mm`` inside mean + b ± :data:`INTERVAL_Z` · √(sd² + τ²) (arrays (K,), mm)."""
    m, s, y = (np.asarray(v, dtype=np.float64).ravel() for v in (mean_mm, sd_mm, outcome_mm))
    return float(np.mean(np.abs(y - m - bias_mm) <= INTERVAL_Z * np.sqrt(s ** 2 + tau_mm ** 2)))


def leave_one_layout_out(records: list, quantity: str, share: float = INTERVAL_FIT_SHARE) -> tuple[float, int]:
    """Held-out coverage of the interval of ``quantity`` over ``records``
    (``bench/bench_prediction_intervals.py``'s): for each case (layout × vehicle) the interval
    fitted on every other case, counted on its own outcomes. Returns (share inside, outcomes)."""
    d = interval_outcomes(records, quantity)
    inside = 0
    for c in np.unique(d[:, 0]):
        fit, held = d[d[:, 0] != c], d[d[:, 0] == c]
        b, tau = fit_interval(fit[:, 1], fit[:, 2], fit[:, 3], share)
        inside += round(interval_coverage(held[:, 1], held[:, 2], held[:, 3], b, tau) * len(held))
    return inside / len(d) if len(d) else float("nan"), len(d)


def _no_depth_table(scene) -> np.ndarray:
    """Per scene object: True where its surface returns no depth (too dark in the IR)."""
    return np.array([o.material.nir_albedo < MIN_DEPTH_ALBEDO for o in scene.objects] + [True])


def _window_noise(shape, rng: np.random.Generator, window_px: int) -> np.ndarray:
    """Unit-σ Gaussian noise correlated over ``window_px`` (a box filter of white noise, rescaled):
    neighbouring pixels share most of their correlation window, so their depth errors go together."""
    from scipy.ndimage import uniform_filter
    return uniform_filter(rng.standard_normal(shape), window_px, mode="reflect") * window_px


def _window_edges(z: np.ndarray, rng: np.random.Generator, window_px: int) -> np.ndarray:
    """Depth edges placed anywhere within the correlation window: each pixel takes the depth of
    the pixel displaced by a field that is uniform in ±window/2 per window-sized block (bilinear
    between blocks, rounded to whole pixels). A flat surface seen face-on keeps its depth; an
    edge moves by up to half a window, coherently along a window's length."""
    from scipy.ndimage import zoom
    H, W = z.shape
    half = window_px // 2
    nb = (H // window_px + 2, W // window_px + 2)
    dv = zoom(rng.uniform(-half, half, nb), (H / (nb[0] - 1), W / (nb[1] - 1)), order=1)[:H, :W]
    du = zoom(rng.uniform(-half, half, nb), (H / (nb[0] - 1), W / (nb[1] - 1)), order=1)[:H, :W]
    vv, uu = np.mgrid[0:H, 0:W]
    vs = np.clip(np.rint(vv + dv), 0, H - 1).astype(np.int64)
    us = np.clip(np.rint(uu + du), 0, W - 1).astype(np.int64)
    return z[vs, us]


def true_depth(mscene, no_depth: np.ndarray, rig: Rig, name: str) -> np.ndarray:
    """What sensor ``name`` could measure, noise-free (module docstring, step 1): depth z (m)
    (480, 640) per IR pixel, NaN where no depth returns. One cast per pixel and one from the
    projector; the same for every noise draw of a static scene, so computed once."""
    from sim.raycast import camera_rays
    k = rig.kinect(name)
    T = rig.T_world_sensor(name)
    rays, ok = camera_rays(k.ir)
    d_cam = rays[0].astype(np.float64)
    d_world = d_cam @ T[:3, :3].T
    hits = mscene.cast(T[:3, 3], d_world)
    valid = ok[0] & hits.valid
    valid &= ~no_depth[np.where(hits.valid, hits.obj, -1)]
    cos = np.abs(np.einsum("ij,ij->i", d_world, hits.n))
    valid &= cos >= np.cos(np.radians(MAX_INCIDENCE_DEG))
    # the sensor's own projector must light the point (its shadow beside near objects has no depth)
    proj = (T @ k.T_ir_projector)[:3, 3]
    idx = np.nonzero(valid)[0]
    to = hits.p[idx] - proj
    dist = np.linalg.norm(to, axis=1)
    sh = mscene.cast(proj, to / dist[:, None])
    valid[idx[sh.t < dist - (0.004 + 1e-4 * dist)]] = False
    return np.where(valid, hits.t * d_cam[:, 2], np.nan).reshape(k.ir.height, k.ir.width)


def noisy_raw(z: np.ndarray, kinect, rng: np.random.Generator, window_px: int = CORRELATION_WINDOW_PX) -> np.ndarray:
    """One raw depth frame (480, 640) uint16 from the noise-free depth ``z`` (module docstring,
    step 2), as the sensor delivers it: the (5, 4) px offset applied, 2047 where no depth."""
    H, W = z.shape
    z = _window_edges(z, rng, window_px)
    zn = z + _window_noise((H, W), rng, window_px) * kinect.depth.sigma_z_m(np.nan_to_num(z))
    raw = np.full((H, W), RAW_INVALID, np.uint16)
    good = np.isfinite(z) & (zn > 0)
    raw[good] = kinect.depth.raw_from_z(zn[good])     # rounds to the 11-bit levels; 2047 outside range
    return kinect.apply_depth_offset(raw)


def virtual_depth(mscene, no_depth: np.ndarray, rig: Rig, name: str, rng: np.random.Generator,
                  window_px: int = CORRELATION_WINDOW_PX) -> np.ndarray:
    """One raw depth frame of sensor ``name``: :func:`noisy_raw` of :func:`true_depth`."""
    return noisy_raw(true_depth(mscene, no_depth, rig, name), rig.kinect(name), rng, window_px)


def _perturbed_rig(rig: Rig, tree, sigma: LinkSigma, rng: np.random.Generator) -> Rig:
    """The rig as a calibration with per-pair errors ``sigma`` would estimate it: along the
    tree (parent, child) from the reference, each child's pose relative to its parent is moved
    by a random rotation and translation."""
    T_est = {rig.reference: np.eye(4)}
    for parent, child in tree:
        T_pc = invert_T(rig.sensor(parent).T_ref_sensor) @ rig.sensor(child).T_ref_sensor
        dr = rng.standard_normal(3) * np.radians(sigma.rotation_deg)
        dt = rng.standard_normal(3) * sigma.translation_mm * 1e-3
        T_est[child] = T_est[parent] @ T_pc @ make_T(R_from_rotvec(dr), dt)
    sensors = [RigSensor(s.name, s.kinect, T_est.get(s.name, s.T_ref_sensor), s.serial) for s in rig.sensors]
    return Rig(tuple(sensors), rig.reference, rig.T_world_ref, name=f"{rig.name} (calibration error drawn)")


def predict_errors(an: LayoutAnalysis, trials: int = 3, link_sigma: LinkSigma | None = DEFAULT_LINK_SIGMA,
                   seed: int = 0, floor_frames: int = FLOOR_FRAMES,
                   progress: ProgressCallback | None = None) -> PredictedErrors:
    """Predict the errors of the vehicle's height, length and wheelbase for the analysed layout.

    Parameters
    ----------
    an : LayoutAnalysis
        The layout and vehicle (``planner.analysis.analyse_layout``); its calibration tree says which
        pairs carry calibration error.
    trials : int
        Noise draws (each: a scan, an empty bay, a calibration error).
    link_sigma : LinkSigma or None
        Calibration error per calibrated pair; None: the true poses (the sensors' part alone).
    seed : int
    progress : ProgressCallback or None
        A :class:`calib.progress.Progress` (stage ``predicting errors``) after each trial.

    Returns
    -------
    PredictedErrors
        A quantity the layout cannot measure in a trial (no end face seen, no two wheel arches)
        counts in ``failed`` with the reason.
    """
    from fusion.cloud import depth_cloud
    from fusion.errors import EmptyCloudError, FusionInputError, MeasurementError
    from fusion.floor_file import calibrate_floor
    from fusion.measure import measure_vehicle
    from scenes.geometry import floor as floor_object
    from scenes.scene import Scene
    from sim.raycast import MitsubaScene

    if trials < 1:
        raise LayoutError(f"prediction: expected at least 1 trial, found {trials}")
    if an.unlinked:
        raise LayoutError(f"prediction: sensors {an.unlinked} are linked to the reference {an.rig.reference} by "
                             f"no calibratable pair, so no fused cloud can include them; fix the layout first")
    vg, rig = an.vehicle, an.rig
    scan = Scene((floor_object(30.0),) + tuple(vg.objects), ())
    bay = Scene((floor_object(30.0),), ())
    m_scan, m_bay = MitsubaScene(scan, "nir"), MitsubaScene(bay, "nir")
    nd_scan, nd_bay = _no_depth_table(scan), _no_depth_table(bay)
    truth = {"height": vg.height_m * 1e3, "length": vg.length_m * 1e3, "wheelbase": vg.wheelbase_m * 1e3}
    errors = {q: [] for q in QUANTITIES}
    failed = {q: [0, None] for q in QUANTITIES}
    rng = np.random.default_rng(seed)
    z_scan = {s: true_depth(m_scan, nd_scan, rig, s) for s in rig.names}
    z_bay = {s: true_depth(m_bay, nd_bay, rig, s) for s in rig.names}
    for t in range(trials):
        fused_rig = rig if link_sigma is None else _perturbed_rig(rig, an.calibration_pairs, link_sigma, rng)
        frames = {s: [noisy_raw(z_scan[s], rig.kinect(s), rng)] for s in rig.names}
        empty = {s: [noisy_raw(z_bay[s], rig.kinect(s), rng) for _ in range(floor_frames)] for s in rig.names}
        try:
            plane = calibrate_floor(empty, fused_rig).plane
            m = measure_vehicle(depth_cloud(frames, fused_rig), floor=plane, seed=t, require_wheelbase=False)
            values = {"height": m.height_mm, "length": m.length_mm, "wheelbase": m.wheelbase_mm}
            why = "; ".join(m.notes) or None
        except (FusionInputError, EmptyCloudError, MeasurementError) as e:
            values, why = {q: float("nan") for q in QUANTITIES}, str(e)
        for q in QUANTITIES:
            if np.isfinite(values[q]) and np.isfinite(truth[q]):
                errors[q].append(values[q] - truth[q])
            elif np.isfinite(truth[q]):
                failed[q][0] += 1
                failed[q][1] = failed[q][1] or why
        notify(progress, "predicting errors", t + 1, trials)
    quantities = {q: QuantityError(q, truth[q], tuple(errors[q]), *failed[q]) for q in QUANTITIES
                  if np.isfinite(truth[q])}
    return PredictedErrors(vg.name, trials, link_sigma, quantities)
