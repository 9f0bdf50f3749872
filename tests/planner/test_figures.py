"""The layout planner's pictures: each writes a valid, non-trivial PNG."""
import numpy as np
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


# --------------------------------------------------------------------------- what each picture must show

BROKEN_LAYOUT = """kinectnet_layout: 1
name: broken
reference: K1
sensors:
  K0: {position_m: [-1.7, -3.1, 1.0], yaw_deg: 0.0}
  K1: {position_m: [0.0, -3.1, 1.0]}
  K2: {position_m: [1.7, -3.1, 1.0]}
  K3: {position_m: [4.42, -1.95, 1.0], yaw_deg: 65.0}
  K4: {position_m: [-1.0, 3.1, 1.0], yaw_deg: 180.0}
  K5: {position_m: [0.9, -1.7, 1.0], yaw_deg: 0.0}
"""


@pytest.fixture(scope="module")
def broken(tmp_path_factory):
    """The paper's front sensors, K4 moved to the far side (it overlaps nobody: not linked) and K5
    standing 1.4 m in front of K1 and K2 (in their views)."""
    from scenes.layout_file import load_layout
    path = tmp_path_factory.mktemp("layout") / "broken.yaml"
    path.write_text(BROKEN_LAYOUT)
    an = analyse_layout(load_layout(path), vehicle_geometry("car", spacing_m=0.06))
    assert an.unlinked == ["K4"] and {v.sensor for v in an.in_view} == {"K5"}
    return an


def _render(fig):
    """The figure drawn on its canvas: (H, W, 3) floats 0–1, row 0 at the top."""
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(np.float64) / 255.0


def _pixel(img, ax, xy):
    """(row, column) of the data point ``xy`` of ``ax`` in ``img`` (from :func:`_render`)."""
    x, y = ax.transData.transform(np.asarray(xy, dtype=np.float64))
    return int(round(img.shape[0] - y)), int(round(x))


def _red(rgb):
    """Pixels of :data:`figures.PROBLEM_COLOUR` (pure red), antialiased edges left out."""
    return (rgb[..., 0] > 0.85) & (rgb[..., 1] < 0.2) & (rgb[..., 2] < 0.2)


def _ax(fig, label):
    return next(a for a in fig.axes if a.get_label() == label)


def test_unlinked_sensor_is_red_and_labelled(broken, an, tmp_path):
    from matplotlib.colors import to_rgb
    fig = figures.layout_from_above_figure(broken)
    img = _render(fig)
    ax = _ax(fig, "above")
    r, c = _pixel(img, ax, broken.rig.T_world_sensor("K4")[:2, 3])
    assert _red(img[r, c]), f"K4's marker is {img[r, c]}, not red"
    r, c = _pixel(img, ax, broken.rig.T_world_sensor("K0")[:2, 3])
    slot = next(i for i, s in enumerate(broken.slots) if "K0" in s)
    np.testing.assert_allclose(img[r, c], to_rgb(figures.SLOT_COLOURS[slot]), atol=0.02)   # linked: its slot's
    texts = [t.get_text() for t in ax.texts]
    assert "not linked: overlaps nobody" in texts
    pyplot_close(fig)
    # in the PNG: red where something fails, none in the paper layout that meets every constraint
    bad = _read_png(figures.layout_from_above(broken, tmp_path / "broken.png"))[..., :3]
    good = _read_png(figures.layout_from_above(an, tmp_path / "paper.png"))[..., :3]
    assert _red(bad).sum() > 50 and _red(good).sum() == 0


def test_sensor_in_view_arrow_and_label(broken):
    fig = figures.layout_from_above_figure(broken)
    ax = _ax(fig, "above")
    assert "in K1's and K2's view" in [t.get_text() for t in ax.texts]
    arrows = [t for t in ax.texts if getattr(t, "arrow_patch", None) is not None
              and t.arrow_patch.get_edgecolor()[:3] == (1.0, 0.0, 0.0) and t.arrow_patch.get_linestyle() == ":"]
    assert len(arrows) == len(broken.in_view) == 2
    pyplot_close(fig)


def test_uncalibratable_pair_red_dashed_with_why(broken):
    import dataclasses

    from planner.overlap import BoardPositions
    boards = dict(broken.boards)
    boards[("K4", "K0")] = BoardPositions("K4", "K0", 120, np.zeros((0, 3)), (("beyond 3.5 m from K0", 120),))
    fig = figures.layout_from_above_figure(dataclasses.replace(broken, boards=boards))
    ax = _ax(fig, "above")
    ends = {tuple(np.round(broken.rig.T_world_sensor(n)[:2, 3], 6)) for n in ("K4", "K0")}
    red_dashed = [ln for ln in ax.lines if ln.get_color() == figures.PROBLEM_COLOUR and ln.get_linestyle() == "--"
                  and {tuple(np.round(p, 6)) for p in ln.get_xydata()} == ends]
    assert len(red_dashed) == 1
    assert "not calibratable:\nbeyond 3.5 m from K0, board fits 0 of 120" in [t.get_text() for t in ax.texts]
    pyplot_close(fig)


def test_slot_colours_are_not_coverage_colours(an):
    from matplotlib.colors import to_rgb
    slots = np.array([to_rgb(c) for c in figures.SLOT_COLOURS])
    counts = np.array([to_rgb(c) for c in figures.COUNT_COLOURS])
    assert np.linalg.norm(slots[:, None] - counts[None], axis=2).min() > 0.3
    # and in the picture: each sensor's marker is its slot's colour, none of the coverage's
    fig = figures.layout_from_above_figure(an)
    img = _render(fig)
    ax = _ax(fig, "above")
    for i, slot in enumerate(an.slots):
        for n in slot:
            px = img[_pixel(img, ax, an.rig.T_world_sensor(n)[:2, 3])]
            np.testing.assert_allclose(px, slots[i % len(slots)], atol=0.02)
            assert np.linalg.norm(counts - px, axis=1).min() > 0.3, n
    pyplot_close(fig)


def test_sides_drawn_as_bands_outside_the_roof(an):
    """The near side (side −y) is a band just outside the outline, in the count colours, not hidden
    under the roof's points."""
    from matplotlib.colors import to_rgb
    fig = figures.layout_from_above_figure(an)
    img = _render(fig)
    ax = _ax(fig, "above")
    y_side = float(an.vehicle.footprint_xy[:, 1].min()) - 0.03 - 0.08      # the band's middle
    xs = np.linspace(an.vehicle.x_range_m[0] + 0.1, an.vehicle.x_range_m[1] - 0.1, 60)
    px = np.array([img[_pixel(img, ax, (x, y_side))] for x in xs])
    seen = np.array([to_rgb(c) for c in figures.COUNT_COLOURS[1:]])
    near_seen = np.linalg.norm(px[:, None] - seen[None], axis=2).min(1) < 0.05
    assert near_seen.mean() > 0.7, "side −y (seen 99.9 %) is not drawn as a band of count colours"
    pyplot_close(fig)


def test_coverage_views_draw_each_face_alone(an):
    """Each face's panel draws that face's samples and no others (the wheels are their own face:
    none over the ends)."""
    from planner.analysis import FACES
    fig = figures.coverage_views_figure(an)
    for face in ("side −y", "side +y", "end +x", "end −x", "top"):
        (coll,) = _ax(fig, face).collections
        assert len(coll.get_offsets()) == int((an.vehicle.face == FACES.index(face)).sum()), face
    pyplot_close(fig)


def test_noise_map_has_a_top_panel_when_the_top_is_seen(an):
    import dataclasses

    from planner.analysis import FACES
    top = an.vehicle.face == FACES.index("top")
    assert an.count[top].any()                 # the paper rig sees 4.8 % of the car's top
    fig = figures.noise_map_figure(an)
    panels = [a.get_label() for a in fig.axes if a.get_label() in FACES]
    assert panels == ["side −y", "end +x", "end −x", "top"]     # side +y: unseen, named in the title
    assert "not seen in range, not drawn: side +y" in fig._suptitle.get_text()
    pyplot_close(fig)
    unseen_top = dataclasses.replace(an, count=np.where(top, 0, an.count),
                                     sigma_z_m=np.where(top, np.nan, an.sigma_z_m))
    fig = figures.noise_map_figure(unseen_top)
    assert [a.get_label() for a in fig.axes if a.get_label() in FACES] == ["side −y", "end +x", "end −x"]
    pyplot_close(fig)


def test_sensor_views_separate_near_from_far(an):
    """A side camera sees the car's side over a few centimetres of depth: its panel's colours must
    still span the map (not one flat colour)."""
    fig = figures.sensor_coverage_views_figure(an)
    img = _render(fig)
    ax = _ax(fig, "K1")
    (x0, y0), (x1, y1) = ax.get_window_extent().get_points()
    H = img.shape[0]
    panel = img[int(H - y1) + 2:int(H - y0) - 2, int(x0) + 2:int(x1) - 2].reshape(-1, 3)
    coloured = panel[panel.max(1) - panel.min(1) > 0.2]
    assert len(coloured) > 0.2 * len(panel)
    lo, hi = np.percentile(coloured[:, 0], [5, 95])       # viridis: red runs 0.27 (far) … 0.99 (near)
    assert hi - lo > 0.3, f"K1's depths span red {lo:.2f}–{hi:.2f} of the map: one flat colour"
    pyplot_close(fig)


def pyplot_close(fig):
    figures.pyplot().close(fig)


def test_coverage_views_note_each_wheel(an):
    """The wheels, drawn in no panel, are given in words: the face and each wheel's share."""
    from planner.analysis import WHEEL_NAMES
    fig = figures.coverage_views_figure(an)
    note = "\n".join(t.get_text() for a in fig.axes for t in a.texts)
    assert "wheels (tyres, arch interiors)" in note
    shares = figures._wheel_shares(an)
    assert list(shares) == list(WHEEL_NAMES)
    assert shares["front left"] == shares["rear left"] == 0.0 < shares["front right"]   # the rig stands at −y
    for w, v in shares.items():
        assert f"{w}: {100 * v:.0f} % seen" in note
    pyplot_close(fig)
