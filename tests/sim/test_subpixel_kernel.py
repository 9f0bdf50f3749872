"""sim.matching.PS1080Matcher's sub-pixel kernel against the ZNCC computed here in float64.

The kernel (``_match_kernel``) correlates each wanted pixel's 9 × 9 window at k0 − 2 … k0 + 2,
with the reference's window moments summed once per matcher (``_reference_window_moments``) and
runs of pixels that share k0 correlated by one lane. Checked here, on a live image that is the
reference moved by a non-integer shift plus noise:

* at every correlated pixel the kernel's score is the ZNCC of the window at the shift the three
  neighbours' peak sits on, computed here from the images in float64 (the same noise floor):
  within 1e-4 (float32 sums of 81 terms at the scale the kernel uses; the worst of 400 pixels
  over 10 seeds was 5.6e-6 to 7.5e-6);
* runs of 2, 4 and 8 pixels give the same bits as one pixel at a time (``MATCH_RUN_PX`` = 1);
* the reference's window moments equal the float64 window mean within 1e-5 relative and the
  variance within 1e-5 of the window's mean square (float32's E[r²] − mean²).
"""
import cv2
import numpy as np
import pytest

from sim.matching import PS1080Matcher
from tests import seeds

SHIFT_PX = 6.3
#: Score against the float64 ZNCC: float32 window sums (worst found 7.5e-6, module docstring).
SCORE_TOL = 1e-4
#: The reference's window moments against float64 ones, relative.
MOMENT_RTOL = 1e-5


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


@pytest.mark.parametrize("run", [2, 4, 8])
def test_runs_are_the_same_bits_as_single_pixels(matcher, monkeypatch, run):
    m = matcher
    img = _live(m, 0)
    k0, want = m._integer_search(img)
    monkeypatch.setattr(PS1080Matcher, "MATCH_RUN_PX", run)
    grouped = m._match_kernel(img, k0, want)
    monkeypatch.setattr(PS1080Matcher, "MATCH_RUN_PX", 1)
    single = m._match_kernel(img, k0, want)
    for a, b in zip(grouped, single):
        assert np.array_equal(a, b, equal_nan=True)


def test_reference_window_moments(matcher):
    m = matcher
    k = m.settings.window_px
    mean, var = (a.numpy() for a in m._ref_moments)
    R = m._ref_padded.astype(np.float64) * m._scale
    h, Wm = R.shape[0] - (k - 1), R.shape[1] - (k - 1)
    mean, var = mean.reshape(h, Wm), var.reshape(h, Wm)
    win = np.lib.stride_tricks.sliding_window_view(R, (k, k))
    floor2 = (m.settings.noise_floor * m._scale) ** 2
    np.testing.assert_allclose(mean, win.mean(axis=(-1, -2)), rtol=MOMENT_RTOL, atol=1e-7)
    # the variance is E[r²] − mean² in float32: its error scales with E[r²], not with itself
    second = (win ** 2).mean(axis=(-1, -2))
    err = np.abs(var - (win.var(axis=(-1, -2)) + floor2)) / (second + floor2)
    assert err.max() < MOMENT_RTOL, f"window variance off by {err.max():.1e} of E[r²]"
