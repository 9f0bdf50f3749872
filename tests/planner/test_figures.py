"""The layout planner's pictures: each writes a valid, non-trivial PNG."""
import pytest

from planner import figures
from scenes.paper_rig import paper_rig
from planner.analysis import analyse_layout, vehicle_geometry

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def an():
    vg = vehicle_geometry("car", spacing_m=0.06)
    return analyse_layout(paper_rig(), vg)


def _read_png(path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.image as mpimg
    assert path.is_file()
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[2] in (3, 4)
    return img


@pytest.mark.parametrize("fn, min_hw", [
    ("layout_from_above", (300, 500)),
    ("coverage_views", (500, 600)),
    ("sensor_coverage_views", (400, 600)),
    ("noise_map", (400, 600)),
])
def test_figure_written(an, tmp_path, fn, min_hw):
    out = getattr(figures, fn)(an, tmp_path / "sub" / f"{fn}.png")
    assert out == tmp_path / "sub" / f"{fn}.png"
    img = _read_png(out)
    h, w = img.shape[:2]
    assert min_hw[0] <= h <= 4000 and min_hw[1] <= w <= 5000
    assert img[..., :3].std() > 0.02, "blank picture"


def test_layout_from_above_shows_coverage_colours(an, tmp_path):
    img = _read_png(figures.layout_from_above(an, tmp_path / "above.png", title="custom title"))
    rgb = img[..., :3]
    assert rgb.std() > 0.05
    # the slot colours and the count colours are there: far from white and grey pixels abound
    saturation = rgb.max(axis=2) - rgb.min(axis=2)
    assert (saturation > 0.3).mean() > 0.005


def test_sensor_views_colour_by_depth(an, tmp_path):
    img = _read_png(figures.sensor_coverage_views(an, tmp_path / "sensors.png"))
    rgb = img[..., :3]
    saturation = rgb.max(axis=2) - rgb.min(axis=2)
    assert (saturation > 0.2).mean() > 0.02        # the depth colours cover a good part of the panels
