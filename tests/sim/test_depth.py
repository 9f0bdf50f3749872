"""Raw depth behaves like a Kinect's: quantisation, noise, the (5, 4) px offset, shadows, another
projector's dots. (The renderer's streams, seeds and refusals: test_renderer.py.)"""
import numpy as np
import pytest

from calib.kinect import RAW_INVALID
from calib.transforms import make_T
from scenes.geometry import Box, SceneObject, wall
from scenes.materials import MATTE_WHITE, WALL_PAINT, Material
from scenes.scene import Scene, lamps_beside
from tests.conftest import centroid
from tests import seeds

DISTANCES_M = (0.6, 1.0, 1.5, 2.0, 2.5, 3.0)
BORDER_PX = 40           # leave out the image border (no pattern at the left edge up close)
DARK = Material("dark_wall", 0.25, (0.2, 0.2, 0.2))


def plane_frame(renderer, z, seed=1):
    scene = Scene((wall([0, 0, z], [0, 0, -1], 10, 10, material=WALL_PAINT),))
    return renderer.render(scene, np.eye(4), streams=("ir_projector", "depth"), seed=seeds.seed(seed))


@pytest.mark.parametrize("z", DISTANCES_M)
def test_fronto_parallel_plane(renderer_k1, k1, z):
    f = plane_frame(renderer_k1, z)
    dm = k1.depth
    raw = k1.undo_depth_offset(f.raw_depth)
    b = BORDER_PX
    zz = dm.z_from_raw(raw)[b:-b, b:-b]
    zt = f.z_true[b:-b, b:-b].astype(np.float64)
    valid = np.isfinite(zz)
    assert valid.mean() > 0.97, f"only {valid.mean():.1%} of the plane at {z} m has depth"
    err = (zz - zt)[valid]
    q = z * z / (8 * dm.focal_px * dm.baseline_m)     # quantisation step z²/(8·f·b), m
    assert abs(np.median(err)) <= q, f"median error {np.median(err) * 1e3:.2f} mm > one step {q * 1e3:.2f} mm at {z} m"
    # distinct depth levels: consecutive raw codes, each spaced by one 1/8-px disparity step
    levels, counts = np.unique(raw[b:-b, b:-b][valid], return_counts=True)
    levels = levels[counts > 0.005 * valid.sum()]
    assert len(levels) >= 2, f"a single depth level at {z} m: no noise?"
    spacing = np.median(np.diff(np.sort(dm.z_from_raw(levels))[::-1]) * -1)
    assert abs(spacing / q - 1) <= 0.15, f"level spacing {spacing * 1e3:.2f} mm vs z²/(8fb) {q * 1e3:.2f} mm at {z} m"
    # random error: within a factor 2 of Khoshelham & Elberink's 1.425e-3·z² (0.1 % tails trimmed)
    lo, hi = np.percentile(err, [0.1, 99.9])
    sigma = err[(err >= lo) & (err <= hi)].std()
    expected = 1.425e-3 * z * z
    assert 0.5 <= sigma / expected <= 2.0, f"σ {sigma * 1e3:.2f} mm vs {expected * 1e3:.2f} mm at {z} m"


def box_scene(z_box, z_wall, lamps):
    box = SceneObject("box", Box((0.30, 0.30, 0.20)), MATTE_WHITE, make_T(np.eye(3), [0.05, 0.02, z_box + 0.10]))
    return Scene((box, wall([0, 0, z_wall], [0, 0, -1], 6, 6, material=DARK)),
                 lamps_beside(np.eye(4)) if lamps else ())


def test_depth_offset_is_5_4_px(renderer_k1, k1):
    """Measured from the box's edges: where it is in the IR image vs in the raw depth image."""
    z_box = 1.2
    scene = box_scene(z_box, 2.0, lamps=True)
    ir = renderer_k1.render(scene, np.eye(4), streams=("ir_lamps",), seed=seeds.seed(3)).ir.astype(float)
    raw = renderer_k1.render(scene, np.eye(4), streams=("depth",), seed=seeds.seed(3)).raw_depth
    in_ir = ir > (np.percentile(ir, 99) + np.median(ir)) / 2        # the white box under the lamps
    in_depth = np.abs(k1.depth.z_from_raw(raw) - z_box) < 0.1
    shift = centroid(in_ir) - centroid(in_depth)
    np.testing.assert_allclose(shift, [5.0, 4.0], atol=0.5,
                               err_msg=f"IR − depth shift {shift} px, expected (5, 4) ± 0.5")
    # undoing it (paper Eq. 2) brings depth onto the IR image
    aligned = np.abs(k1.depth.z_from_raw(k1.undo_depth_offset(raw)) - z_box) < 0.1
    assert np.abs(centroid(in_ir) - centroid(aligned)).max() < 0.5


@pytest.mark.parametrize("z_box,z_wall,lamps", [(1.2, 2.0, False), (1.2, 2.0, True), (0.9, 2.5, False), (1.5, 2.2,
                                                                                                         False)])
def test_projector_shadow_band(renderer_k1, k1, z_box, z_wall, lamps):
    """A box before a wall leaves 2047 on the side away from the projector (−x: the projector
    is 7.5 cm along +x), f·b·(1/z_box − 1/z_wall) px wide, ± 3 px."""
    f = renderer_k1.render(box_scene(z_box, z_wall, lamps), np.eye(4), streams=("depth",), seed=seeds.seed(2))
    raw = k1.undo_depth_offset(f.raw_depth)
    z = k1.depth.z_from_raw(raw)
    on_box = np.abs(f.z_true - z_box) < 0.05
    rows = np.nonzero(on_box.any(axis=1))[0]
    yc = int(rows.mean())
    widths, right = [], []
    for y in range(yc - 20, yc + 20):
        xs = np.nonzero(np.abs(z[y] - z_box) < 0.1)[0]
        run = 0
        while raw[y, xs.min() - 1 - run] == RAW_INVALID:
            run += 1
        widths.append(run)
        gap = 0
        while raw[y, xs.max() + 1 + gap] == RAW_INVALID:
            gap += 1
        right.append(gap)
    expected = k1.depth.fb * (1 / z_box - 1 / z_wall)
    width = float(np.median(widths))
    # the median of 40 rows' whole-pixel widths against the analytic one: 11 seeds
    # (bench/seed_spread.py) 0.25–2.25 px off over the four cases (speckle shape 300; 0.15–1.75
    # px at 60), the test's own ≤ 1.65 px; 3 px is a third above the worst (was 2.2 px)
    assert abs(width - expected) <= 3.0, f"shadow band {width} px, expected {expected:.1f} ± 3 px"
    # the side toward the projector has no shadow, only the no-data strip of a depth edge, where
    # the 9×9 window straddles both surfaces (at most half a window, 4 px, plus the shiftable 1:
    # the matcher's own bound, which 11 seeds reach and never pass — 1–5 px)
    assert np.median(right) <= 5, f"{np.median(right)} px of no data on the projector's side"


def test_another_projector_interferes(renderer_k1, k1):
    """A second Kinect's dots on the same wall break the correlation in places: depth is lost
    there (Maimone & Fuchs saw 16.6 % missing with six Kinects), and what remains is right."""
    from scenes.paper_rig import paper_kinect
    from sim.renderer import KinectRenderer
    other = KinectRenderer(paper_kinect("K2"), renderer_k1.settings, name="K2")
    scene = Scene((wall([0, 0, 2.0], [0, 0, -1], 8, 8),))
    alone = renderer_k1.render(scene, np.eye(4), streams=("depth",), seed=seeds.seed(1))
    both = renderer_k1.render(scene, np.eye(4), streams=("depth",), seed=seeds.seed(1),
                              other_projectors=[other.projector(make_T(np.eye(3), [0.6, 0.0, 0.0]))])
    lost = np.mean(alone.raw_depth != RAW_INVALID) - np.mean(both.raw_depth != RAW_INVALID)
    assert lost > 0.05, f"only {lost:.1%} of the image lost to the other projector"
    z = k1.depth.z_from_raw(k1.undo_depth_offset(both.raw_depth))
    ok = np.isfinite(z) & np.isfinite(both.z_true)
    assert np.median(np.abs(z[ok] - both.z_true[ok])) < 0.012
