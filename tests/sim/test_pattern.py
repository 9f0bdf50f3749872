"""The projected dot pattern: deterministic, 3×3 tiles, a bright zero-order dot in each."""
import numpy as np

from sim.pattern import make_dot_pattern
from sim.renderer import dot_pattern


def test_same_seed_same_pattern_and_seeds_differ():
    a, b = make_dot_pattern(7), make_dot_pattern(7)
    np.testing.assert_array_equal(a.image, b.image)
    assert not np.array_equal(a.image, dot_pattern(0).image)


def test_three_by_three_tiles_with_bright_centres():
    p = dot_pattern(0)
    tw, th = p.tile_px
    img = p.image
    assert img.shape == (3 * th, 3 * tw)
    # away from the centre dots and tile borders, the tiles repeat the same dots
    m = 20
    t00 = img[m:th - m, m:tw // 2 - 20]
    t21 = img[th + m:2 * th - m, 2 * tw + m:2 * tw + tw // 2 - 20]
    np.testing.assert_allclose(t00, t21, atol=1e-5)
    # each tile's centre holds a dot far brighter than any ordinary one
    ordinary = img[m:th - m, m:tw // 2 - 20].max()
    for cx, cy in p.centre_dots_px:
        assert img[int(round(cy)) - 1:int(round(cy)) + 2, int(round(cx)) - 1:int(round(cx)) + 2].max() > 4 * ordinary
    assert len(p.centre_dots_px) == 9


def test_density_and_field(k1):
    p = dot_pattern(0)
    # ≈ 0.11 dots per IR pixel: about ten in a 9×9 window (2 texture px per IR px)
    per_ir_px = 5600 / (p.tile_px[0] * p.tile_px[1] / 4)
    assert 0.08 < per_ir_px < 0.15
    # the projector covers the IR camera's field
    h, v = p.fov_deg()
    hi, vi = k1.ir.fov_deg()
    assert h > hi + 5 and v > vi + 5


def test_sampling_outside_and_behind_is_dark():
    p = dot_pattern(0)
    pts = np.array([[0.0, 0.0, -1.0], [10.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    v = p.sample(pts)
    assert v[0] == 0 and v[1] == 0 and v.shape == (3,)
    assert p.sample(np.zeros((0, 3))).shape == (0,)


def test_dots_splatted_in_chunks_are_those_splatted_at_once():
    """The pattern is splatted a chunk of dots at a time (bounded temporaries); the taps are added
    in the same order, so the image is the same bit for bit — with dots that overlap, dots at the
    border, and a haze under them (the sum starts from the image's own values)."""
    from sim.pattern import _splat_gaussians
    rng = np.random.default_rng(4)
    xy = np.concatenate([rng.uniform(-3, 43, (300, 2)), np.full((5, 2), 20.3)])    # five on one spot
    amp = rng.uniform(0.5, 1.0, len(xy))
    at_once = np.full((40, 40), 0.1)
    _splat_gaussians(at_once, xy, amp, 1.5, chunk=None)
    for chunk in (1, 7, 64):
        img = np.full((40, 40), 0.1)
        _splat_gaussians(img, xy, amp, 1.5, chunk=chunk)
        np.testing.assert_array_equal(img, at_once)
