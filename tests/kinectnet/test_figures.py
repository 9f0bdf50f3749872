"""kinectnet.figures: what each picture draws (read back from the matplotlib figure before it is
saved: legends, bar heights, lines), the six views' hand-computed bases, and a PNG written."""
from pathlib import Path

import cv2
import numpy as np
import pytest

from kinectnet import figures
from planner.figures import SLOT_COLOURS
from scenes.paper_rig import paper_rig


@pytest.fixture
def drawn(monkeypatch):
    """The figures the functions would save (closed afterwards)."""
    figs = []

    def keep(fig, path):
        figs.append(fig)
        return Path(path)
    monkeypatch.setattr(figures, "save_png", keep)
    yield figs
    from planner.figures import pyplot
    for f in figs:
        pyplot().close(f)


def legend(fig) -> list[str]:
    return [t.get_text() for t in fig.axes[0].get_legend().get_texts()]


@pytest.mark.parametrize("direction, basis", [
    ((0, 1, 0), [[1, 0, 0], [0, 0, 1], [0, 1, 0]]),      # near side: length left to right, up is up
    ((0, 0, -1), [[1, 0, 0], [0, 1, 0], [0, 0, -1]]),    # from above: length left to right, across is up
    ((-1, 0, 0), [[0, 1, 0], [0, 0, 1], [-1, 0, 0]]),    # front: across left to right
])
def test_each_view_is_right_up_and_the_direction_it_looks(direction, basis):
    np.testing.assert_allclose(figures._view_basis(direction), basis, atol=1e-12)


def test_a_view_basis_is_orthonormal_and_right_handed():
    for _, d in figures._VIEWS:
        B = figures._view_basis(d)
        np.testing.assert_allclose(B @ B.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(B) == pytest.approx(-1.0)     # right × up = −d: the view looks into the picture
        np.testing.assert_allclose(B[2], np.asarray(d, float) / np.linalg.norm(d), atol=1e-12)


def test_the_measurement_view_labels_the_figures_in_mm(drawn):
    figures.measurement_view(np.array([[0.0, 0.5], [1.0, 1.4]]), "m.png", height_m=1.5, length_ends_m=(-2.1, 2.1),
                             wheel_centres_xz=[(-1.3, 0.3), (1.3, 0.31)], wheel_radii_m=[0.3, 0.31])
    fig, = drawn
    assert legend(fig) == ["floor", "height 1500 mm", "length 4200 mm", "wheelbase 2600 mm"]
    ax = fig.axes[0]
    # axhline / axvline span the axes: x (or y) from 0 to 1 in axes coordinates
    assert [ln.get_ydata()[0] for ln in ax.get_lines() if list(ln.get_xdata()) == [0, 1]] == [0.0, 1.5]
    assert [ln.get_xdata()[0] for ln in ax.get_lines() if list(ln.get_ydata()) == [0, 1]] == [-2.1, 2.1]
    circles = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 100]
    assert [round(float(np.ptp(c.get_xdata())) / 2, 3) for c in circles] == [0.3, 0.31]   # the tyres' radii


def test_the_rig_from_above_names_the_slots_and_the_pairs(drawn):
    figures.rig_from_above(paper_rig(), "r.png", pairs=[("K0", "K1")], slots=[["K0", "K2"], ["K1", "K3", "K4"]])
    fig, = drawn
    assert legend(fig) == ["slot 1: K0, K2", "slot 2: K1, K3, K4", "pair calibrated"]
    assert fig.axes[0].get_title() == "rig 'paper' from above: fields of view 0.8–3 m (overlaps darker)"
    rig = paper_rig()
    names = {t.get_text(): t.get_position() for t in fig.axes[0].texts if t.get_text()}     # (arrows: no text)
    assert names == {n: (rig.T_world_sensor(n)[0, 3], rig.T_world_sensor(n)[1, 3] - 0.25) for n in rig.names}
    sensors = [ln for ln in fig.axes[0].get_lines() if ln.get_marker() == "s" and len(ln.get_xdata()) == 1]
    assert [ln.get_color() for ln in sensors] == [SLOT_COLOURS[k] for k in (0, 1, 0, 1, 1)]    # each its slot's


def test_the_reprojection_bars_are_the_rms_and_a_missing_one_is_no_bar(drawn):
    figures.reprojection_errors({"K0": {"ir": 0.12, "rgb": 0.34}, "K1": {"ir": 0.56}}, "e.png",
                                paper_rms_px={"K0": {"ir": 0.2, "rgb": 0.3}})
    fig, = drawn
    heights = [p.get_height() for p in fig.axes[0].patches]
    assert heights[:3] == [0.12, 0.56, 0.34] and np.isnan(heights[3])
    assert sorted(legend(fig)) == ["IR (this run)", "RGB (this run)", "paper, Table 1"]
    marks = [list(ln.get_ydata()) for ln in fig.axes[0].get_lines()]     # the paper's, beside each bar
    np.testing.assert_array_equal(marks, [[0.2, np.nan], [0.3, np.nan]])


def test_the_fused_views_are_a_png_in_the_clouds_colours(tmp_path):
    rng = np.random.default_rng(0)
    p = rng.uniform([-2, -0.8, 0], [2, 0.8, 1.5], (5000, 3))
    red = np.tile(np.array([255, 0, 0], np.uint8), (5000, 1))
    path = figures.fused_views(p, red, tmp_path / "car_fused.png", title="car", max_points=2000)
    img = cv2.imread(str(path))
    assert img is not None and img.shape[0] > 400 and img.shape[1] > 800
    b, g, r = (img[..., k].astype(int) for k in range(3))
    # the points, in their colour (tiny markers, blended with the grey behind them): red, no blue
    assert np.sum(r - g > 20) > 5000 and np.sum(b - g > 20) == 0


def test_a_fused_view_shows_the_nearest_point_of_each_pixel():
    # two points in one pixel (the far one red, the near one green), one alone (blue), one outside
    q = np.array([[0.50, 0.50, 2.0], [0.501, 0.501, 1.0], [0.2, 0.8, 5.0], [3.0, 0.5, 0.0]])
    c = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [1.0, 1.0, 1.0]])
    img, extent = figures._nearest_point_raster(q, c, np.array([0.0, 0.0]), np.array([1.0, 1.0]), px=10)
    assert img.shape == (10, 10, 4) and extent == (0.0, 1.0, 0.0, 1.0)
    np.testing.assert_array_equal(img[5, 5], [0, 1, 0, 1])       # row = y, column = x; the near one
    np.testing.assert_array_equal(img[8, 2], [0, 0, 1, 1])
    assert img[..., 3].sum() == 2                                 # the point outside is not drawn
