"""The matcher's compiled joint box filter (``sim.same_surface``) against its definition.

The filter replaced whole-image OpenCV passes and must give their bits: the depth of every frame
goes through it (the local gain, the albedo pass's reflectance), and the numerics fingerprint
(``test_numerics_fingerprint.py``) stores the depth those passes made. Here the definition is
written out plainly — per tap, NumPy's float32 sum of the same-surface values, the count, the
mean — and the compiled filter must equal it exactly, on images of two surfaces with noise, at
the matcher's radii (2: the local gain; 3: the albedo), on one row band and on several threads.
"""
from pathlib import Path

import numpy as np
import pytest

from calib.errors import ArgumentError
from sim.same_surface import MIN_ROWS_PER_BAND, UNROLLED_RADII, same_surface_means, unrolled_loop_source


def _definition(values, guide, radius, tolerance):
    """The mean over the (2r + 1)² window of the pixels whose guide is within ``tolerance`` of
    the centre's, the image's edge replicated: taps row by row, columns inner, float32."""
    r = int(radius)
    h, w = guide.shape
    tol = np.float32(tolerance)
    pg = np.pad(guide, r, mode="edge")
    pv = [np.pad(v, r, mode="edge") for v in values]
    nums = [np.zeros((h, w), np.float32) for _ in values]
    den = np.zeros((h, w), np.float32)
    for dy in range(2 * r + 1):
        for dx in range(2 * r + 1):
            same = np.abs(pg[dy:dy + h, dx:dx + w] - guide) < tol
            den += same
            for num, p in zip(nums, pv):
                num += np.where(same, p[dy:dy + h, dx:dx + w], np.float32(0.0))
    return [num / den for num in nums]


def _two_surfaces(shape, seed):
    """A guide of two surfaces (log brightness 0 and 1.2, a ragged edge between) with noise that
    brings some neighbours near the tolerance (every third row in steps of 0.25, so that some lie
    exactly the tolerance 0.5 apart: not the same surface), and two value images."""
    rng = np.random.default_rng(seed)
    h, w = shape
    x = np.arange(w)[None, :] + 3.0 * np.sin(np.arange(h)[:, None] / 4.0)
    guide = (np.where(x > w / 2, 1.2, 0.0) + rng.normal(0, 0.25, shape)).astype(np.float32)
    guide[::3] = np.round(guide[::3] * 4) / 4
    values = [(rng.random(shape) * 300).astype(np.float32), (rng.random(shape) * 5).astype(np.float32)]
    return values, guide


@pytest.mark.parametrize("shape", [(9, 7), (2 * MIN_ROWS_PER_BAND - 1, 40), (480, 640)])
@pytest.mark.parametrize("radius, n_values", [(2, 1), (3, 2), (2, 2), (1, 1), (4, 2)])
def test_the_compiled_filter_gives_the_definitions_bits(shape, radius, n_values):
    values, guide = _two_surfaces(shape, seed=radius * 10 + n_values)
    values = values[:n_values]
    got = same_surface_means(values, guide, radius, 0.5)
    want = _definition(values, guide, radius, 0.5)
    assert len(got) == n_values
    for g, v in zip(got, want):
        assert g.dtype == np.float32 and g.shape == shape
        assert np.array_equal(g, v), (f"{int(np.sum(g != v))} of {g.size} pixels differ, "
                                      f"by up to {np.max(np.abs(g - v))}")


def test_the_rows_give_the_same_bits_on_any_thread_count(monkeypatch):
    values, guide = _two_surfaces((480, 640), seed=5)
    monkeypatch.setenv("KINECTNET_THREADS", "1")
    one = same_surface_means(values, guide, 3, 0.5)
    monkeypatch.setenv("KINECTNET_THREADS", "3")
    three = same_surface_means(values, guide, 3, 0.5)
    for a, b in zip(one, three):
        assert np.array_equal(a, b)


def test_a_nan_guide_gives_nan_there_alone():
    values, guide = _two_surfaces((40, 50), seed=7)
    guide[20, 25] = np.nan
    (mean,) = same_surface_means(values[:1], guide, 2, 0.5)
    assert np.isnan(mean[20, 25])
    assert np.isfinite(np.delete(mean.ravel(), 20 * 50 + 25)).all()


def test_a_value_of_another_shape_is_refused_by_name():
    values, guide = _two_surfaces((20, 30), seed=1)
    with pytest.raises(ArgumentError, match=r"value 1 is \(20, 29\), expected the guide's \(20, 30\)"):
        same_surface_means([values[0], values[1][:, :29]], guide, 2, 0.5)


def test_the_unrolled_loops_are_what_their_generator_writes():
    # the radii the matcher runs at go through sim.same_surface_loops, the others through the
    # generic loop (both held to the definition above); the written-out loops must be the
    # generator's, or an edit of one would leave the other behind
    text = (Path(__file__).parents[2] / "sim" / "same_surface_loops.py").read_text(encoding="utf-8")
    for r in UNROLLED_RADII:
        assert unrolled_loop_source(r) in text, (f"sim/same_surface_loops.py's loop for radius {r} is not "
                                                 f"sim.same_surface.unrolled_loop_source({r})'s: write it again")

