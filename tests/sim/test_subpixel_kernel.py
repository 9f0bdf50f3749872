"""sim.matching.PS1080Matcher's sub-pixel step (``sim.zncc``) against the ZNCC computed here in
float64.

The kernel (``_match_kernel``) correlates each wanted pixel's 9 × 9 window at k0 − 2 … k0 + 2,
with the reference's window moments made once per matcher (``sim.zncc.reference_window_moments``)
and the window sums of a row's neighbouring pixels made from shared column sums. Checked here, on
a live image that is the reference moved by a non-integer shift plus noise:

* at every correlated pixel the kernel's score is the ZNCC of the window at the shift the three
  neighbours' peak sits on, computed here from the images in float64 (the same noise floor):
  within 1e-4 (float32 sums of 81 terms at the scale the kernel uses; the worst of 400 pixels
  over 10 seeds was 5.6e-6 to 7.5e-6 with the Dr.Jit kernel this replaced, 1.7e-6 to 3.3e-6 with
  this one: its correlation is float64);
* a pixel's result is the same bits whichever other pixels of its row are correlated (where its
  row's segment of equal k0 starts and ends) and on any thread count;
* the reference's window moments equal the float64 window mean and variance (the latter relative
  to the window's mean square) within 1e-6 (float64 sums rounded to float32: 6e-8 measured);
* the kernel's own logarithm equals NumPy's within 1e-12 relative (3.4e-14 measured).
"""
import cv2
import numpy as np
import pytest

from sim.matching import PS1080Matcher
from tests import seeds

SHIFT_PX = 6.3
#: Score against the float64 ZNCC: float32 window sums (worst found 3.3e-6 over 10 seeds, module docstring).
SCORE_TOL = 2e-5
#: A climbing pixel's sub-pixel shift against the fit of the float64 ZNCC (px): float32 window
#: sums move the scores by < 1e-5, the fit by ≈ that over the peak's curvature (the worst of 300
#: climbers 3.3e-6, 7.0e-6 and 2.5e-5 px at seed offsets 0, 3 and 7).
FIT_TOL_PX = 1e-3
#: The reference's window moments against float64 ones, relative (float32's rounding: 9e-8, 1.3e-7).
MOMENT_RTOL = 1e-6
#: The kernel's logarithm against NumPy's, relative (3.4e-14 measured over 1e-300 … 1e300).
LOG_RTOL = 1e-12


@pytest.fixture(scope="module")
def matcher(renderer_k1, k1):
    m = renderer_k1.matcher
    pin = k1.ir.without_distortion()
    return PS1080Matcher(m.ref, pin, k1.depth, m.settings)


def _live(m: PS1080Matcher, seed: int) -> np.ndarray:
    """The gained reference moved by SHIFT_PX, with noise (so that the peak is not exactly 1)."""
    h, w = m.ref.shape[0], m.camera.width
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float32) + m.pad - SHIFT_PX, np.arange(h, dtype=np.float32))
    live = cv2.remap(m.ref.astype(np.float32), xs, ys, cv2.INTER_CUBIC)
    return (live + seeds.rng(seed).normal(0.0, 3.0, live.shape)).astype(np.float32)


def _zncc64(m: PS1080Matcher, img: np.ndarray, y: int, x: int, shift: int) -> float:
    """The ZNCC of pixel (y, x)'s window at integer shift ``shift``, in float64, with the kernel's
    noise floor (image units × the kernel's scale)."""
    k = m.settings.window_px
    L = np.pad(img, k // 2).astype(np.float64) * m._scale
    R = m._ref_padded.astype(np.float64) * m._scale
    lw = L[y:y + k, x:x + k]
    c = x + m.pad - shift
    rw = R[y:y + k, c:c + k]
    floor2 = (m.settings.noise_floor * m._scale) ** 2
    vl = max(lw.var(), 0.0) + floor2
    vr = max(rw.var(), 0.0) + floor2
    return float(((lw * rw).mean() - lw.mean() * rw.mean()) / np.sqrt(vl * vr))


@pytest.mark.parametrize("seed", [0, 1])
def test_scores_are_the_window_zncc(matcher, seed):
    m = matcher
    img = _live(m, seed)
    k0, want = m._integer_search(img)
    sh, score = m._match_kernel(img, k0, want)
    ys, xs = np.nonzero(want & (score > -1))
    assert len(ys) > 100_000, f"only {len(ys)} pixels correlated"
    pick = seeds.rng(10 + seed).choice(len(ys), 400, replace=False)
    worst = 0.0
    for y, x in zip(ys[pick], xs[pick]):
        # the peak's integer shift: the one the sub-pixel fit moved from by at most 0.5 px
        centre = int(np.rint(sh[y, x]))
        candidates = [abs(_zncc64(m, img, y, x, s) - score[y, x]) for s in (centre - 1, centre, centre + 1)]
        worst = max(worst, min(candidates))
    assert worst < SCORE_TOL, f"kernel score differs from the float64 ZNCC by {worst:.2e}"
    assert abs(np.nanmedian(sh[want]) - SHIFT_PX) < 0.05


def test_a_climbing_pixels_shift_is_the_peak_fit_of_the_float64_zncc(matcher):
    """Where the block matcher's shift sits beside the ZNCC peak, the kernel climbs a step and
    correlates the shift beyond (from the pixel's own window, not the row's column sums): its
    sub-pixel shift is the three-point Gaussian fit of the float64 ZNCC around the peak it climbed
    to, within FIT_TOL_PX."""
    m = matcher
    img = _live(m, 2)
    k0, want = m._integer_search(img)
    sh, score = m._match_kernel(img, k0, want)
    climbed = want & (score > -1) & (np.abs(sh - k0) > 0.5)
    ys, xs = np.nonzero(climbed)
    assert len(ys) > 1000, f"only {len(ys)} pixels climbed"
    pick = seeds.rng(12).choice(len(ys), 300, replace=False)
    worst, fitted = 0.0, 0
    for y, x in zip(ys[pick], xs[pick]):
        centre = int(k0[y, x] + np.sign(sh[y, x] - k0[y, x]))
        cm, c0, cp = (max(_zncc64(m, img, y, x, s), 1e-4) for s in (centre - 1, centre, centre + 1))
        a, b = np.log(cm / c0), np.log(cp / c0)
        if a + b > -1e-3:               # too flat a peak for the fit to be compared
            continue
        fitted += 1
        worst = max(worst, abs(sh[y, x] - (centre + np.clip(0.5 * (a - b) / (a + b), -0.5, 0.5))))
    assert fitted > 200 and worst < FIT_TOL_PX, f"climbed shifts off the float64 fit by {worst:.1e} px"


def test_a_pixels_result_does_not_depend_on_the_others(matcher, monkeypatch):
    m = matcher
    img = _live(m, 0)
    k0, want = m._integer_search(img)
    full = m._match_kernel(img, k0, want)
    # every 7th pixel of each row left out, and every 5th row's first half: the segments of equal
    # k0 start and end elsewhere, the rows' bands split elsewhere
    holes = want.copy()
    holes[:, ::7] = False
    holes[::5, : want.shape[1] // 2] = False
    monkeypatch.setenv("KINECTNET_THREADS", "3")
    some = m._match_kernel(img, k0, holes)
    assert np.isnan(some[0][~holes]).all() and (some[1][~holes] == -1).all()
    for a, b in zip(full, some):
        assert np.array_equal(a[holes], b[holes]), f"{int(np.sum(a[holes] != b[holes]))} pixels differ"
    monkeypatch.setenv("KINECTNET_THREADS", "1")
    one = m._match_kernel(img, k0, want)
    for a, b in zip(full, one):
        assert np.array_equal(a, b, equal_nan=True)


def test_a_pixel_in_a_group_of_shifts_is_the_pixel_alone(matcher):
    """A row's pixels are correlated in groups whose integer shifts differ (up to
    ``GROUP_SPAN_PX`` apart, with up to ``GROUP_STRAYS_PX`` pixels of any shift between): each
    pixel's shift and score are the bits it gets alone (every third pixel wanted, so that each is
    its own segment), on integer shifts that step by one and two every few pixels and hold strays
    of any shift, as a floor seen at a grazing angle and the search's noise give them. Made to
    fail by reading a stray's own window one column off (12 562 pixels), and by taking a pixel's
    shifts one place off in its group's (68 171)."""
    from sim.matcher_loops import GROUP_SPAN_PX, GROUP_STRAYS_PX
    m = matcher
    img = _live(m, 1)
    k0, want = m._integer_search(img)
    rng = seeds.rng(21)
    steps = rng.choice([0, 0, 0, 1, -1, 2], size=(k0.shape[0], k0.shape[1] // 4 + 1)).repeat(4, axis=1)
    k0 = k0 + steps[:, :k0.shape[1]]
    strays = rng.random(k0.shape) < 0.04
    k0[strays] = rng.integers(m.min_shift + 2, m.max_shift - 2, int(strays.sum()))
    k0 = np.clip(k0, m.min_shift, m.max_shift).astype(np.int32)
    assert GROUP_SPAN_PX >= 2 and GROUP_STRAYS_PX >= 1
    full = m._match_kernel(img, k0, want)
    alone = [np.full(k0.shape, np.nan, np.float32), np.full(k0.shape, -1.0, np.float32)]
    cols = np.arange(k0.shape[1])[None, :]
    for phase in range(3):
        some = want & (cols % 3 == phase)
        got = m._match_kernel(img, k0, some)
        for a, b in zip(alone, got):
            a[some] = b[some]
    for name, a, b in zip(("shift", "score"), full, alone):
        differ = ~((a == b) | (np.isnan(a) & np.isnan(b)))
        assert not differ.any(), f"{name}: {int(differ.sum())} pixels differ from the pixel alone"
    climbed = want & (full[1] > -1) & (np.abs(full[0] - k0) > 0.5)
    assert climbed.sum() > 1000 and np.isfinite(full[0][want]).all()


def test_reference_window_moments(matcher):
    m = matcher
    k = m.settings.window_px
    mean, var = m._ref_moments
    R = m._ref_padded.astype(np.float64) * m._scale
    win = np.lib.stride_tricks.sliding_window_view(R, (k, k))
    assert mean.shape == win.shape[:2] and mean.dtype == np.float32
    floor2 = (m.settings.noise_floor * m._scale) ** 2
    np.testing.assert_allclose(mean, win.mean(axis=(-1, -2)), rtol=MOMENT_RTOL, atol=1e-7)
    # the variance is E[r²] − mean²: its error scales with E[r²], not with itself
    second = (win ** 2).mean(axis=(-1, -2))
    err = np.abs(var - (win.var(axis=(-1, -2)) + floor2)) / (second + floor2)
    assert err.max() < MOMENT_RTOL, f"window variance off by {err.max():.1e} of E[r²]"


def test_the_kernels_logarithm():
    from sim.matcher_loops import log_in_place
    x = np.concatenate([np.geomspace(1e-300, 1e300, 20_001), np.linspace(0.5, 2.0, 20_001),
                        np.nextafter(np.sqrt(2.0), [0.0, 4.0]), [1.0, 2.0, 1e-4]])
    got = x.copy()
    log_in_place(got)
    want = np.log(x)
    err = np.abs(got - want) / np.maximum(np.abs(want), 1e-300)
    # where log x is near 0 the relative error is of x − 1's series: compare absolutely there
    err = np.where(np.abs(want) < 1e-3, np.abs(got - want), err)
    assert err.max() < LOG_RTOL, f"log off by {err.max():.1e} at x = {x[np.argmax(err)]!r}"
