"""The matcher's compiled shiftable windows and acceptance tests (``sim.matcher_loops``) against
their definitions.

Both replaced NumPy steps and must give their bits (the numerics fingerprint stores the depth they
made). The definitions are written out here as those steps were: the shiftable step one grey
dilation (OpenCV's) of a float32 key that orders by score and carries the shift, the acceptance
tests NumPy's comparisons and the speckle filter's fixed-point shifts. Peaks of random shifts and
scores, with NaN, −1 (no peak) and scores at and beyond ±1, at the reaches 1 and 2, on images
whose edges the windows reach past.
"""
import cv2
import numpy as np
import pytest

from calib.transforms import make_T
from scenes.geometry import Box, SceneObject, wall
from scenes.materials import MATTE_WHITE, WALL_PAINT
from scenes.scene import Scene
from sim.matching import PS1080Matcher
from tests import seeds


def _shiftable_definition(sh, score, r, base):
    q_score = np.floor((np.clip(score, -1.0, 1.0 - 1e-6) + 1.0) * 1024.0)
    q_shift = np.clip(np.rint(np.nan_to_num(sh - base, nan=0.0) * 64.0), 0, 8191)
    key = (q_score * 8192.0 + q_shift).astype(np.float32)
    best = cv2.dilate(key, np.ones((2 * r + 1, 2 * r + 1), np.uint8))
    better = best > key
    q_score_b = np.floor(best / 8192.0)
    out_sh = np.where(better, (best - q_score_b * 8192.0) / 64.0 + base, sh)
    out_score = np.where(better, q_score_b / 1024.0 - 1.0, score)
    return out_sh, out_score.astype(np.float32)


def _acceptance_definition(sh, score, sd_local, min_zncc, min_signal, min_shift):
    ok = (score >= min_zncc) & (sd_local >= min_signal)
    kept = np.where(ok, sh, np.float32(np.nan))
    fixed = np.where(ok, np.rint((kept - min_shift + 1) * 16), 0).astype(np.int16)
    return kept, fixed


def _peaks(rng, h, w, min_shift=-27, max_shift=52):
    sh = rng.uniform(min_shift - 2.5, max_shift + 2.5, (h, w)).astype(np.float32)
    sh[rng.random((h, w)) < 0.2] = np.nan
    score = rng.uniform(-1.2, 1.2, (h, w)).astype(np.float32)
    score[rng.random((h, w)) < 0.1] = -1.0
    score[rng.random((h, w)) < 0.01] = 1.0
    # many equal keys: ties must keep the pixel's own peak, as the dilation's "best > key" does
    score[rng.random((h, w)) < 0.3] = np.float32(0.5)
    return sh, score


def _bits_equal(a, b):
    return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a.view(np.uint32), b.view(np.uint32))


@pytest.mark.parametrize("r", [1, 2])
@pytest.mark.parametrize("shape", [(480, 640), (37, 5), (1, 9)])
def test_shiftable_windows_are_the_dilations(r, shape):
    for seed in range(3):
        sh, score = _peaks(seeds.rng(seed), *shape)
        base = -29
        got = PS1080Matcher._shiftable(sh, score, r, base)
        want = _shiftable_definition(sh, score, r, base)
        assert all(_bits_equal(g, w) for g, w in zip(got, want)), f"seed {seed}"
        assert not np.array_equal(got[1], score)      # some pixels did take a neighbour's window


@pytest.mark.parametrize("min_zncc, min_signal", [(0.3, 0.6), (0.0, 0.0), (0.75, 1.3)])
def test_acceptance_tests_and_speckle_shifts_are_numpys(min_zncc, min_signal):
    from sim.matcher_loops import accept_matches
    for seed in range(3):
        rng = seeds.rng(seed)
        sh, score = _peaks(rng, 480, 640)
        sd_local = rng.uniform(0.0, 2.0, (480, 640)).astype(np.float32)
        sd_local[rng.random((480, 640)) < 0.05] = np.float32(min_signal)     # at the bound: kept
        ok = (score >= min_zncc) & (sd_local >= min_signal)
        sh[ok & (rng.random((480, 640)) < 0.5)] = np.float32(12.3)           # finite where kept
        sh[ok & np.isnan(sh)] = np.float32(-3.0)
        kept, fixed = np.empty_like(sh), np.empty(sh.shape, np.int16)
        accept_matches(sh, score, sd_local, min_zncc, min_signal, -27, kept, fixed)
        want_kept, want_fixed = _acceptance_definition(sh, score, sd_local, min_zncc, min_signal, -27)
        assert _bits_equal(kept, want_kept) and np.array_equal(fixed, want_fixed), f"seed {seed}"


def test_speckles_dropped_are_the_pixels_the_filter_zeroed():
    from sim.matcher_loops import drop_speckles
    rng = seeds.rng(4)
    sh = rng.uniform(-20, 40, (60, 80)).astype(np.float32)
    fixed = rng.integers(-3, 4, (60, 80)).astype(np.int16)
    want = np.where(fixed == 0, np.float32(np.nan), sh)
    drop_speckles(sh, fixed)
    assert _bits_equal(sh, want)


def _to_ir_grid_definition(m, sh):
    mx, my = m._back
    valid = np.isfinite(sh)
    filled = np.where(valid, sh, np.float32(0.0))
    lin = cv2.remap(filled, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    cover = cv2.remap(valid.astype(np.float32), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                      borderValue=0)
    near = cv2.remap(sh, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
    smooth = (cover > 0.9999) & (np.abs(lin - near) <= 0.25)
    return np.where(smooth, lin, near)


def test_the_shifts_back_on_the_ir_grid_are_the_remaps_choice(renderer_k1):
    """Bilinear where a pixel's four neighbours have shifts that agree, the nearest elsewhere
    (NaN where the nearest has none): the compiled steps around OpenCV's remaps give the NumPy
    steps' bits, on smooth shifts with holes and steps of more and less than 0.25 px."""
    m = renderer_k1.matcher
    h, w = m.camera.height, m.camera.width
    for seed in range(3):
        rng = seeds.rng(seed)
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        sh = (0.01 * xx + 0.02 * yy + rng.normal(0, 0.05, (h, w))).astype(np.float32)
        sh[:, w // 2:] += np.float32(rng.choice([0.2, 3.0]))          # a step, under or over 0.25 px
        sh[rng.random((h, w)) < 0.1] = np.nan
        got, want = m._to_ir_grid(sh), _to_ir_grid_definition(m, sh)
        assert _bits_equal(got, want), f"seed {seed}"
        assert np.isnan(got).any() and np.isfinite(got).mean() > 0.5


def test_the_ir_grids_choice_at_its_bounds():
    """At cover = 0.9999 and a difference of exactly 0.25 px, as NumPy compares them."""
    from sim.matcher_loops import pick_resampled
    lin = np.array([[1.0, 1.0, 1.0, 1.0, np.nan]], np.float32)
    near = np.array([[1.25, 1.0, 1.2500001, 0.75, 1.0]], np.float32)
    cover = np.array([[1.0, 0.9999, 1.0, np.nextafter(np.float32(0.9999), np.float32(1.0)), 1.0]], np.float32)
    out = np.empty_like(lin)
    pick_resampled(lin, near, cover, out)
    want = np.where((cover > 0.9999) & (np.abs(lin - near) <= 0.25), lin, near)
    assert _bits_equal(out, want)
    assert list(out[0]) == [1.0, 1.0, np.float32(1.2500001), 1.0, 1.0]


def test_the_speckle_filter_in_two_halves_is_opencvs_on_the_whole_image():
    """Random regions, and lines across the cut between the halves: 60 pixels (a speckle, gone)
    and 61 (kept), straight and folded; the halves' filter gives the whole image's bits."""
    from sim.matching import _filter_speckles
    h, w = 480, 640
    for seed in range(4):
        rng = seeds.rng(seed)
        blocks = cv2.resize(rng.integers(1, 30, (48, 64)).astype(np.int16) * 16, (w, h),
                            interpolation=cv2.INTER_NEAREST)
        fixed = np.where(rng.random((h, w)) < 0.7, blocks, rng.integers(1, 40, (h, w)) * 16).astype(np.int16)
        fixed[rng.random((h, w)) < 0.1] = 0
        fixed[:, 300:340] = 0
        for x, n in ((305, 60), (310, 61)):                        # straight, across the middle
            fixed[h // 2 - n // 2:h // 2 - n // 2 + n, x] = 500
        for x, n in ((320, 60), (330, 61)):                        # folded: down, across, up
            rows = list(range(h // 2 - 20, h // 2 + 10))
            path = [(y, x) for y in rows] + [(rows[-1], x + 1)] + [(y, x + 2) for y in reversed(rows)]
            for y, xx in path[:n]:
                fixed[y, xx] = 700
        want = fixed.copy()
        cv2.filterSpeckles(want, 0, 60, 16)
        got = fixed.copy()
        got = _filter_speckles(got, 60, 16)
        assert np.array_equal(got, want), f"seed {seed}: {int(np.count_nonzero(got != want))} pixels differ"
        assert want[h // 2, 305] == 0 and want[h // 2, 310] == 500      # the 60 went, the 61 stayed
        assert want[h // 2, 320] == 0 and want[h // 2, 330] == 700


def test_the_raw_codes_are_the_depth_models(renderer_k1):
    """The compiled raw codes (``sim.matcher_loops.raw_codes``) against their definition,
    ``DepthModel.raw_from_disparity``: on random shifts with NaN, on shifts whose code is half-way
    between two (rounded to the even one, as NumPy's ``rint``) and at the working range's first and
    last code and one beyond each; and the matcher's ``raw`` of a rendered frame against
    ``raw_from_disparity`` of its ``disparity``. Made to fail by rounding half up."""
    from calib.kinect import RAW_INVALID, RAW_MAX_VALID
    from sim.matcher_loops import raw_codes
    m = renderer_k1.matcher
    dm = m.depth
    lo, hi = dm.raw_range()
    lo, hi = max(lo, 0), min(hi, RAW_MAX_VALID)
    rng = seeds.rng(0)
    sh = rng.uniform(-60, 90, (48, 64)).astype(np.float32)
    sh[rng.random(sh.shape) < 0.1] = np.nan
    # with d_ref 0: 8·sh is doff − code, so these codes are n + 0.5, n, and the range's edges
    codes = np.r_[np.arange(lo, lo + 40) + 0.5, lo - 1, lo, hi, hi + 1, hi - 0.5, lo - 0.5]
    sh.flat[:codes.size] = ((dm.doff - codes) / 8.0).astype(np.float32)
    for d_ref in (0.0, float(m.d_ref)):
        out = np.empty(sh.shape, np.uint16)
        raw_codes(sh, d_ref, float(dm.doff), float(lo), float(hi), RAW_INVALID, out)
        want = dm.raw_from_disparity(d_ref + sh.astype(np.float64))
        assert np.array_equal(out, want), f"d_ref {d_ref}: {int(np.count_nonzero(out != want))} codes differ"
        if d_ref == 0.0:
            # the ties went to the even code, the range's edges are in and one beyond is out
            assert all(int(c) % 2 == 0 for c in out.flat[:40])
            assert list(out.flat[40:44]) == [RAW_INVALID, lo, hi, RAW_INVALID]
    scene = Scene((wall([0, 0, 2.0], [0, 0, -1], 8, 8, material=WALL_PAINT),
                   SceneObject("box", Box((0.4, 0.3, 0.2)), MATTE_WHITE, make_T(np.eye(3), [0.1, 0.0, 1.3]))))
    ir = renderer_k1.render(scene, np.eye(4), streams=("ir_projector",), seed=seeds.seed(4)).ir
    got, want = m.raw(ir), dm.raw_from_disparity(m.disparity(ir))
    assert np.array_equal(got, want) and 0.5 < np.mean(want < RAW_INVALID) < 1.0


def _region_images(rng):
    """Int16 images for a region filter: blocks of equal shifts with noise and holes, at sizes and
    steps that make regions of every size; a comb whose teeth join only at its last row (runs
    labelled apart that one union joins, late); a spiral; lines of 60 and 61 pixels; one row, one
    column, every pixel 0, every pixel equal."""
    out = []
    for k in range(12):
        h, w = (48, 64) if k % 3 else (120, 90)
        cells = rng.integers(1, 8 + 4 * k, (max(h // (1 + k % 4), 1), max(w // (1 + k % 4), 1))).astype(np.int16) * 16
        img = cv2.resize(cells, (w, h), interpolation=cv2.INTER_NEAREST)
        img = img + rng.integers(-20, 21, img.shape).astype(np.int16) * (k % 3)
        img[rng.random(img.shape) < 0.04 * (k % 5)] = 0
        out.append(img.astype(np.int16))
    comb = np.zeros((40, 61), np.int16)
    comb[:, ::2] = 300
    comb[-1, :] = 300                       # 31 teeth of 40 rows joined by the last row: 1270 px
    out.append(comb)
    spiral = np.zeros((41, 41), np.int16)
    y, x, dy, dx, n = 20, 20, 0, 1, 1
    while 0 <= y < 41 and 0 <= x < 41:
        for _ in range(2):
            for _ in range(n):
                if 0 <= y < 41 and 0 <= x < 41:
                    spiral[y, x] = 500
                y, x = y + dy, x + dx
            dy, dx = dx, -dy
        n += 2
    out.append(spiral)
    lines = np.full((70, 9), 100, np.int16)
    lines[:, 1::2] = 0
    lines[5:65, 1], lines[5:66, 3] = 900, 900     # 60 and 61 pixels apart from the rest
    one_row, one_col = (rng.integers(0, 3, shape).astype(np.int16) * 50 for shape in ((1, 200), (200, 1)))
    out += [lines, one_row, one_col, np.zeros((30, 30), np.int16), np.full((30, 30), 7, np.int16)]
    return out


@pytest.mark.parametrize("max_size, max_diff", [(60, 16), (5, 3), (200, 40), (1, 0), (0, 16), (1270, 0), (1269, 0)])
def test_the_compiled_region_filter_is_opencvs_filter_speckles(max_size, max_diff):
    """``sim.matching._clear_small_regions`` (a union-find over runs) against its definition,
    ``cv2.filterSpeckles(img, 0, max_size, max_diff)``, on images of regions of every size and
    shape (see ``_region_images``: the comb is cleared at 1270 and kept at 1269). Made to fail by
    joining runs whose pixels differ by more than ``max_diff`` (``<=`` to ``<``) and by counting a
    run one pixel short."""
    from sim.matching import _clear_small_regions
    for seed in range(3):
        for i, img in enumerate(_region_images(seeds.rng(seed))):
            want, got = img.copy(), img.copy()
            cv2.filterSpeckles(want, 0, max_size, max_diff)
            _clear_small_regions(got, max_size, max_diff)
            assert np.array_equal(got, want), (f"seed {seed}, image {i} {img.shape}: "
                                               f"{int(np.count_nonzero(got != want))} pixels differ")


def test_the_large_holes_are_the_labelled_components_over_1500_pixels(renderer_k1):
    """The matcher's large holes (patches without a match of more than ``HOLE_MAX_PX`` pixels,
    4-connected, grown by a window's reach) against their definition by OpenCV's labelling and its
    areas: on masks with patches of 1500 and 1501 pixels (a 30 × 50 and a 30 × 50 + 1) and random
    holes, and on a rendered frame's matches. Made to fail by keeping a patch of exactly
    ``HOLE_MAX_PX``."""
    m = renderer_k1.matcher

    def definition(matched):
        _, labels, stats, _ = cv2.connectedComponentsWithStats((~matched).view(np.uint8), connectivity=4)
        big = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] > m.HOLE_MAX_PX)
        big = big[big > 0]
        return cv2.dilate(np.isin(labels, big).view(np.uint8), m._reach).view(bool)

    assert m.HOLE_MAX_PX == 1500
    masks = []
    for seed in range(3):
        rng = seeds.rng(seed)
        matched = ~(cv2.resize((rng.random((24, 32)) < 0.25).astype(np.uint8), (320, 240),
                               interpolation=cv2.INTER_NEAREST).astype(bool) | (rng.random((240, 320)) < 0.1))
        matched[20:50, 20:70] = False                       # 1500 px, its border matched
        matched[19, 20:71] = matched[50, 20:71] = matched[20:50, 19] = matched[20:50, 70] = True
        matched[100:130, 20:70] = False
        matched[100, 70] = False                            # 1501
        matched[99, 20:72] = matched[130, 20:71] = matched[100:130, 19] = True
        matched[101:130, 70] = matched[100, 71] = True
        masks.append(matched)
    # a wall 1.2 × 0.9 m at 2 m with a box before it: nothing beyond them (a large hole) and small ones on them
    scene = Scene((wall([0, 0, 2.0], [0, 0, -1], 1.2, 0.9, material=WALL_PAINT),
                   SceneObject("box", Box((0.4, 0.3, 0.2)), MATTE_WHITE, make_T(np.eye(3), [0.1, 0.0, 1.3]))))
    ir = renderer_k1.render(scene, np.eye(4), streams=("ir_projector",), seed=seeds.seed(5)).ir
    sh, _ = m._pinhole_shift(ir)
    masks.append(np.isfinite(sh))
    for i, matched in enumerate(masks):
        got, want = m._near_large_holes(matched), definition(matched)
        assert np.array_equal(got, want), f"mask {i}: {int(np.count_nonzero(got != want))} pixels differ"
    assert not masks[0][35, 45] and m._near_large_holes(masks[0])[115, 45] and not m._near_large_holes(masks[0])[35, 45]
    frame, near = masks[-1], m._near_large_holes(masks[-1])
    assert 0.1 < near.mean() < 0.9 and np.any(~frame & ~near)       # the frame holds both kinds of hole
