"""Board corner detection: found, sub-pixel, and a kinked grid is never returned."""
import numpy as np

from calib.corners import find_board_corners, grid_is_regular, to_gray_u8
from calib.memo import array_key
from calib.transforms import R_from_euler_xyz_deg, make_T
from scenes.geometry import wall
from scenes.scene import Scene, lamps_beside
from scenes.targets import PAPER_BOARD
from sim.truth import board_corners_truth
from tests import seeds

#: RMS distance (px) of the detected corners from the true ones, lamp-lit IR and colour, the board
#: 1.1 m ahead: issue 2's bound. 11 seeds (bench/seed_spread.py): 0.129–0.138 px, the test's own
#: 0.133 px — every seed within it, the worst using 92 % of it (less than the 25 % to spare the
#: suite's other tolerances keep: the issue's figure is kept rather than widened).
CORNER_RMS_PX = 0.15
#: The largest distance (px) between the corners found by the far-board search and in the default order,
#: both refined by cornerSubPix (criteria eps 1e-4): this test's board over 12 seeds 0–2.4e-4 px
#: from SB on the image and 1.2e-4–2.4e-4 px from SB upsampled; 40 × that, and still a ninth of the
#: corners' own noise (0.088 px, network.json's corner_noise_px).
FAR_BOARD_PX = 0.01


def test_regular_grid_check():
    i, j = np.meshgrid(np.arange(8), np.arange(6))
    grid = np.stack([30 + 20 * i + 0.4 * i * i, 40 + 18 * j], -1).reshape(-1, 2).astype(float)
    assert grid_is_regular(grid, (8, 6))          # perspective-like bending is fine
    bad = grid.copy()
    bad[19] += [9.0, 0.0]                          # one corner 9 px off
    assert not grid_is_regular(bad, (8, 6))


def test_gray_conversion():
    ir = np.zeros((4, 4), np.uint16)
    ir[0, 0] = 1023
    g = to_gray_u8(ir)
    assert g.dtype == np.uint8 and g[0, 0] == 255 and g[1, 1] == 0
    rgb = np.zeros((4, 4, 3), np.uint8)
    rgb[..., 1] = 200
    assert to_gray_u8(rgb).shape == (4, 4)


def test_finds_rendered_boards_and_nothing_in_blank_images(renderer_k1, k1):
    T = make_T(np.eye(3), [-0.13, -0.09, 1.1])
    scene = Scene((PAPER_BOARD.scene_object(T), wall([0, 0, 3.0], [0, 0, -1], 8, 8)), lamps_beside(np.eye(4)))
    f = renderer_k1.render(scene, np.eye(4), streams=("ir_lamps", "rgb"), seed=seeds.seed(4))
    tr = board_corners_truth(PAPER_BOARD, T, k1, np.eye(4))
    for img, key in ((f.ir, "corners_ir_px"), (f.rgb, "corners_rgb_px")):
        c = find_board_corners(img, PAPER_BOARD.pattern_size)
        assert c is not None and c.shape == (48, 2)
        t = tr[key]
        if np.linalg.norm(c[0] - t[0]) > np.linalg.norm(c[0] - t[-1]):
            c = c[::-1]
        assert np.sqrt(np.mean(np.sum((c - t) ** 2, 1))) < CORNER_RMS_PX
    assert find_board_corners(np.full((480, 640), 90, np.uint8), (8, 6)) is None


def test_a_repeated_search_returns_a_copy_of_the_first_result():
    """A repeated search of the same image is answered from the kept results: equal corners, a
    new array each time (changing one answer changes no later one), None kept as None, and the
    quad detector left out (``quads=False``) a search of its own."""
    import calib.corners as corners
    board = np.kron((np.indices((7, 9)).sum(0) % 2) * 200 + 30, np.ones((24, 24))).astype(np.uint8)
    img = np.full((240, 300), 130, np.uint8)
    img[36:36 + board.shape[0], 42:42 + board.shape[1]] = board
    first = find_board_corners(img, (8, 6))
    assert first is not None and first.shape == (48, 2)
    first += 1000.0
    again = find_board_corners(img.copy(), (8, 6))
    assert again is not first and np.all(again < 300)
    key = array_key(img, (8, 6), None, True, False)
    assert key in corners._memo and array_key(img, (8, 6), None, False, False) != key
    assert array_key(img, (8, 6), None, True, True) not in corners._memo     # far_board: a search of its own
    sb_only = find_board_corners(img, (8, 6), quads=False)
    assert sb_only is not None and np.allclose(sb_only, again, atol=0.5)  # another detector, the same corners
    blank = np.full((120, 160), 90, np.uint8)
    assert find_board_corners(blank, (8, 6)) is None and find_board_corners(blank, (8, 6)) is None


def test_a_refused_grid_is_handed_back_and_kept_with_the_search(monkeypatch):
    """A whole grid the search refuses as not regular is handed to ``refused`` (where the board
    is: the paper method's bright-region search goes on from there), from the search and from
    the kept result of a repeated one, a new array each time; a board kept hands back nothing."""
    import calib.corners as corners
    board = np.kron((np.indices((7, 9)).sum(0) % 2) * 200 + 30, np.ones((24, 24))).astype(np.uint8)
    img = np.full((240, 300), 128, np.uint8)
    img[36:36 + board.shape[0], 42:42 + board.shape[1]] = board
    kept = []
    assert find_board_corners(img, (8, 6), quads=False, refused=kept) is not None and kept == []
    corners.forget_board_searches()
    monkeypatch.setattr(corners, "grid_is_regular", lambda c, p, max_kink=0.25: False)
    refused, again = [], []
    assert find_board_corners(img, (8, 6), quads=False, refused=refused) is None
    assert len(refused) == 1 and refused[0].shape == (48, 2)
    inside = (refused[0] >= [42, 36]) & (refused[0] <= [42 + board.shape[1], 36 + board.shape[0]])
    assert inside.all()
    refused[0] += 1000.0
    assert find_board_corners(img, (8, 6), quads=False, refused=again) is None     # the kept result
    assert len(again) == 1 and np.all(again[0] < 300)
    corners.forget_board_searches()


def test_a_far_board_is_searched_by_sb_alone_at_the_default_orders_corners(renderer_k1, k1, monkeypatch):
    """``far_board`` (a network placement's far board): the board 3.1 m away and turned 35° (squares ≈ 5 px), which
    the quad detector finds only on the image upscaled 2×, is found by SB without the quad
    detector being called, at the default order's corners (``cornerSubPix`` from either start:
    within FAR_BOARD_PX after canonical numbering); where SB misses it on the image, SB upsampled
    (``CALIB_CB_ACCURACY``) finds it, at the same corners; where neither does, the search ends
    there, the quad detector never called. Made to fail with the quad detector after the SB
    searches again, and with the upsampled search left out."""
    import cv2

    import calib.corners as corners
    R = R_from_euler_xyz_deg(0.0, 35.0, 0.0)       # 3.1 m away, turned 35°: as a network placement
    T = make_T(R, np.array([0.0, 0.0, 3.1]) - R @ PAPER_BOARD.center_m)
    scene = Scene((PAPER_BOARD.scene_object(T), wall([0, 0, 4.5], [0, 0, -1], 8, 8)), lamps_beside(np.eye(4)))
    rgb = renderer_k1.render(scene, np.eye(4), streams=("rgb",), seed=seeds.seed(4)).rgb
    g, ps = to_gray_u8(rgb), PAPER_BOARD.pattern_size
    assert not cv2.findChessboardCorners(g, ps, flags=corners.QUAD_FLAGS)[0]     # the quad detector needs 2×
    corners.forget_board_searches()
    default = find_board_corners(rgb, ps)
    assert default is not None
    quad_calls = []
    quads, sb = cv2.findChessboardCorners, cv2.findChessboardCornersSB
    monkeypatch.setattr(cv2, "findChessboardCorners", lambda *a, **k: quad_calls.append(1) or quads(*a, **k))

    def far(expect_found):
        corners.forget_board_searches()
        c = find_board_corners(rgb, ps, far_board=True)
        assert quad_calls == [] and (c is not None) == expect_found
        if c is not None:
            assert np.abs(corners.canonical_order(c, ps) - corners.canonical_order(default, ps)).max() < FAR_BOARD_PX
    far(True)
    # SB missing the board on the image itself: its upsampled search finds it
    monkeypatch.setattr(cv2, "findChessboardCornersSB", lambda img, p, flags=0: (
        sb(img, p, flags=flags) if flags & cv2.CALIB_CB_ACCURACY else (False, None)))
    far(True)
    # neither SB search finding it: none, the quad detector left out
    monkeypatch.setattr(cv2, "findChessboardCornersSB", lambda *a, **k: (False, None))
    far(False)
    corners.forget_board_searches()


def test_the_detectors_get_their_flags_by_keyword(monkeypatch):
    """Every board search hands OpenCV's detectors the flags it names (``QUAD_FLAGS``,
    ``SB_FLAGS``) as ``flags=``: the binding takes a third positional argument for the
    ``corners`` output and silently drops it (how NORMALIZE_IMAGE | ACCURACY never reached SB).
    Each path is driven to every detector (a blank image, and the bright-region search on an
    image with a bright blob). Made to fail with a flag passed by position again."""
    import cv2

    import calib.corners as corners
    import calib.external_plane as ep
    calls = []

    def spy(name, fn):
        def called(img, pattern_size, *args, **kw):
            calls.append((name, args, kw.get("flags")))
            return fn(img, pattern_size, *args, **kw)
        return called
    monkeypatch.setattr(cv2, "findChessboardCorners", spy("quad", cv2.findChessboardCorners))
    monkeypatch.setattr(cv2, "findChessboardCornersSB", spy("sb", cv2.findChessboardCornersSB))
    blank = np.full((120, 160), 90, np.uint8)
    corners.forget_board_searches()
    for kw in ({}, {"far_board": True}, {"quads": False}):
        assert find_board_corners(blank, (8, 6), **kw) is None
    blob = np.full((240, 320), 20, np.uint8)
    blob[60:180, 80:240] = 230
    assert ep._find_corners_in_bright_region(blob, (8, 6)) is None
    corners.forget_board_searches()
    assert {n for n, _, _ in calls} == {"quad", "sb"}
    assert all(args == () for _, args, _ in calls), [c for c in calls if c[1]]
    allowed = {"quad": {corners.QUAD_FLAGS}, "sb": {corners.SB_FLAGS, corners.SB_UPSAMPLED_FLAGS}}
    assert all(f in allowed[n] for n, _, f in calls)
    assert corners.SB_UPSAMPLED_FLAGS in {f for _, _, f in calls}       # the far board's second search


def test_the_quad_detector_searches_a_vga_image_upscaled_first(monkeypatch):
    """On an image of up to 640 × 480 the quad detector searches the image upscaled 2× first, and
    the image itself only where that finds no board; a larger one (the 1280 × 1024 colour mode)
    the image itself first. Either way the corners are the board's, in the image's pixels. Made to
    fail with the image searched first at every size again."""
    import cv2

    import calib.corners as corners
    board = np.kron((np.indices((7, 9)).sum(0) % 2) * 200 + 30, np.ones((24, 24))).astype(np.uint8)
    # the board's inner corners, OpenCV's pixel centres: square edges at 100 + 24 k − 0.5
    i, j = np.meshgrid(np.arange(1, 9), np.arange(1, 7))
    true = np.stack([100 + 24 * i - 0.5, 80 + 24 * j - 0.5], -1).reshape(-1, 2)
    searched = []
    quad = cv2.findChessboardCorners
    fail_upscaled = [False]

    def spy(img, pattern_size, flags=None):
        searched.append(img.shape)
        if fail_upscaled[0] and img.shape[0] > 480:
            return False, None
        return quad(img, pattern_size, flags=flags)
    monkeypatch.setattr(cv2, "findChessboardCorners", spy)

    def search(shape):
        img = np.full(shape, 128, np.uint8)
        img[80:80 + board.shape[0], 100:100 + board.shape[1]] = board
        searched.clear()
        corners.forget_board_searches()
        c = find_board_corners(img, (8, 6))
        assert c is not None
        c = corners.canonical_order(c, (8, 6))
        assert np.abs(c - true).max() < 0.05, np.abs(c - true).max()
        return list(searched)
    assert search((480, 640)) == [(960, 1280)]
    fail_upscaled[0] = True
    assert search((480, 640)) == [(960, 1280), (480, 640)]
    fail_upscaled[0] = False
    assert search((1024, 1280)) == [(1024, 1280)]
    corners.forget_board_searches()
