"""Checkerboard corner detection with OpenCV, sub-pixel, robust to small boards.

``cv2.findChessboardCorners`` misses boards whose squares are under ~10 px (a 36 mm square at
2 m in the Kinect's RGB camera is 9 px), and on the image itself it misses some boards of every
size: so on a 640 × 480 image it looks first on the image upscaled 2× (mapping the corners back),
then on the image itself; either way ``cv2.cornerSubPix`` refines them on the original pixels.
It also, rarely, places one corner several pixels off (the grid then kinks); such a grid is
rejected and the board is looked for again with ``findChessboardCornersSB``.
Where the boards are far (a network placement's colour images, ``far_board``), SB alone
searches: on the image, then on it upsampled (its own ``CALIB_CB_ACCURACY``), and not the quad
detector, whose search of the 2× image is the slow one there.

The search is a pure function of the image, and one image is often searched twice in a run (a
capture's live check, then the calibration that reads the capture back; the internal capture's
render check, then the internal calibration): the last results are kept, keyed by the 8-bit
image's bytes (BLAKE2b) and the search's arguments, and a repeated search returns a copy.
"""
from __future__ import annotations

import cv2
import numpy as np

from calib.memo import BoundedMemo, array_key

QUAD_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
#: ``findChessboardCornersSB``'s flags: none. NORMALIZE_IMAGE | ACCURACY was once written as its
#: third positional argument, which OpenCV's binding takes for the ``corners`` output, so SB
#: always ran without flags; measured on the quick demo's 30 network colour images, no flags finds
#: 25 regular grids in 1.4 s, NORMALIZE_IMAGE | ACCURACY 26 in 4.1 s, ACCURACY alone 28 in 3.5 s.
#: Kept as it ran (every result as it was). Flags go by keyword (``flags=``), never by position.
SB_FLAGS = 0
#: SB's flags where it searches the image upsampled (``far_board``'s second search).
SB_UPSAMPLED_FLAGS = cv2.CALIB_CB_ACCURACY
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)


def board_object_points(pattern_size: tuple[int, int], square_size_m: float) -> np.ndarray:
    """Inner corners (N, 3) of a checkerboard in its own frame (metres): (i·s, j·s, 0), OpenCV's
    order (x fastest) for ``pattern_size`` = (columns, rows) of inner corners."""
    nx, ny = pattern_size
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    return np.stack([i.ravel() * square_size_m, j.ravel() * square_size_m, np.zeros(nx * ny)], 1)


def to_gray_u8(image: np.ndarray) -> np.ndarray:
    """An 8-bit grey image from 8- or 16-bit grey or colour (RGB order) input, contrast
    stretched for 16-bit data (a 10-bit IR image uses only the bottom of the 16-bit range)."""
    img = np.asarray(image)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if img.shape[2] == 3 else img[..., 0]
    if img.dtype == np.uint8:
        return img
    return cv2.normalize(img.astype(np.float32), None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def subpix_window(corners: np.ndarray, pattern_size: tuple[int, int]) -> int:
    """Half-size (px) of the ``cornerSubPix`` window for a board whose corners are ``corners``:
    about a third of the spacing between neighbouring corners, 3 to 10 px. A larger window
    averages more image noise; one that reaches the next corner is biased by it."""
    nx, ny = pattern_size
    c = np.asarray(corners, dtype=np.float64).reshape(ny, nx, 2)
    spacing = min(np.median(np.linalg.norm(np.diff(c, axis=1), axis=-1)),
                  np.median(np.linalg.norm(np.diff(c, axis=0), axis=-1)))
    return int(np.clip(round(spacing / 3.0), 3, 10))


#: Searches kept (:func:`find_board_corners`): a demo's largest repeat is its network capture's
#: 128 colour images; an entry is a 32-byte key and at most N × 2 floats.
_MEMO_SIZE = 1024
_memo = BoundedMemo(_MEMO_SIZE)     # a live check may search from a capture thread
_NOT_KEPT = object()


def forget_board_searches() -> None:
    """Forget the kept search results (:func:`find_board_corners`): the next search of any image
    searches again — what a benchmark timing the search itself needs."""
    _memo.clear()


def find_board_corners(image: np.ndarray, pattern_size: tuple[int, int],
                       subpix_win: int | None = None, *, quads: bool = True, far_board: bool = False,
                       refused: list | None = None) -> np.ndarray | None:
    """Inner corners (N, 2) in pixels (OpenCV convention), in OpenCV's order, or None.

    Parameters
    ----------
    image : (H, W) or (H, W, 3) array, 8- or 16-bit
    pattern_size : (columns, rows) of inner corners, (8, 6) for a 9×7-square board.
    subpix_win : half-size of the ``cornerSubPix`` search window (px); by default chosen from
        the board's size in the image (:func:`subpix_window`).
    quads : bool
        Search with ``findChessboardCorners`` (the quad detector) first, on the image upscaled 2×
        and on the image itself (:func:`_quad_grid`). False: only ``findChessboardCornersSB`` — for
        images where the quad detector cannot separate the squares (a projector-lit IR image,
        :func:`calib.external_plane.board_points_3d`), whose search would only fail, at its full
        cost. Not read with ``far_board``.
    far_board : bool
        A board whose squares are a few pixels (a network placement 1.2–3.2 m away: 3–9 px in the
        colour image): SB on the image, then, where it finds no regular grid, SB with
        ``CALIB_CB_ACCURACY`` (its search of the image upsampled 2×); the quad detector not at
        all. On such images the quad detector's search of the 2× image costs ≈ 0.5 s where it
        fails, and of the image itself ≈ 0.2 s, where SB succeeds at once (≈ 0.03 s). Of the full
        demo's 174 candidate colour images SB found 144; of the 30 it missed, SB upsampled found 8
        (0.11 s each) and the quad detector's 2× search 7 (0.52 s each), 6 of them the same, 21
        neither. The corners are ``cornerSubPix``'s on the same pixels from any detector's start:
        where both find a board, within 1e-3 px of the default order's (after
        :func:`canonical_order`; the detectors may number the board from either end), but for one
        corner of one of the 150 images, 0.27 px apart (``cornerSubPix`` pulled to another optimum
        from the two starts; the corners' noise is ≈ 0.09 px). Where the
        quad detector succeeds at once (a board near the camera: its 2× search, median 4 ms on the
        internal views) SB is the slower (30–40 ms): the default order keeps it first.
    refused : list, optional
        Receives each whole grid of corners (N, 2) the search found but refused as not regular
        (:func:`grid_is_regular`): where the board is, its corners too noisy to keep
        (:func:`calib.external_plane.find_projector_lit_corners` searches no further from there).

    A repeated search of the same image (same bytes, same arguments) returns a copy of the first
    one's result without searching again.
    """
    g = to_gray_u8(image)
    key = array_key(g, tuple(pattern_size), subpix_win, quads, far_board)
    kept = _memo.get(key, _NOT_KEPT)
    if kept is _NOT_KEPT:
        grids = []
        c = _search(g, pattern_size, subpix_win, quads, grids, far_board)
        kept = (None if c is None else c.copy(), tuple(grids))
        _memo.put(key, kept)
    c, grids = kept
    if refused is not None:
        refused.extend(x.copy() for x in grids)
    return None if c is None else c.copy()


def find_boards_corners(images, pattern_size: tuple[int, int], subpix_win: int | None = None, *,
                        quads: bool = True, far_board: bool = False,
                        threads: int | None = None) -> list[np.ndarray | None]:
    """:func:`find_board_corners` of each of ``images``, in their order, searched on ``threads``
    threads at once (default :func:`calib.cpu_dispatch.serial_work_threads`: OpenCV's search runs
    on one core, and a failed one costs 150–450 ms). The results are those of one search after
    another."""
    from calib.parallel import ordered_map
    return ordered_map(lambda img: find_board_corners(img, pattern_size, subpix_win, quads=quads, far_board=far_board),
                       images, threads)


def _search(g: np.ndarray, pattern_size: tuple[int, int], subpix_win: int | None, quads: bool,
            refused: list, far_board: bool = False) -> np.ndarray | None:
    """:func:`find_board_corners`'s search on the 8-bit grey image ``g``: each detector in turn
    (the quad detector, then SB; with ``far_board`` SB, then SB upsampled) until one gives a
    regular grid; the whole grids it refuses as not regular are appended to ``refused``."""
    quad = [_quad_grid] if quads else []
    order = [_sb_grid, _sb_grid_upsampled] if far_board else quad + [_sb_grid]
    for detector in order:
        c = detector(g, pattern_size)
        if c is None:
            continue
        win = subpix_win or subpix_window(c.reshape(-1, 2), pattern_size)
        c = cv2.cornerSubPix(g, c, (win, win), (-1, -1), _SUBPIX_CRITERIA)
        if grid_is_regular(c.reshape(-1, 2), pattern_size):
            return c.reshape(-1, 2).astype(np.float64)
        refused.append(c.reshape(-1, 2).astype(np.float64))
    return None


#: Images of at most this many pixels (the Kinect's 640 × 480) are searched by the quad detector
#: upscaled 2× first (:func:`_quad_grid`); a larger one (its 1280 × 1024 colour mode, whose
#: squares are twice as many pixels and whose 2× image costs four times as much) on the image
#: first, as every image was before: that order is not measured to gain there.
UPSCALED_FIRST_MAX_PX = 640 * 480


def _quad_grid(g: np.ndarray, pattern_size: tuple[int, int]) -> np.ndarray | None:
    """The quad detector's corners (N, 1, 2) float32 in ``g``'s pixels, or None where neither the
    image upscaled 2× nor the image itself gives the whole grid.

    A 640 × 480 image is searched upscaled first: on the full demo's 1 000 internal views (lamp-lit
    IR and colour, squares 6–29 px) the 2× search found 999 boards in 9.9 s, the image itself 947 in
    8.5 s, and its 53 failures cost 11.2 s before the 2× search found 52 of them (a failed search
    tries every threshold and dilation: 0.21 s); failures at every square size and margin, in one
    camera of a view and not the other, nothing to tell them apart beforehand. Upscaled first the
    whole search (``cornerSubPix`` included) 19.6 → 7.8 s; the corners come from another start, so
    ``cornerSubPix`` (eps 1e-4 px) stops elsewhere within its criteria: the median image's corners
    within 9e-5 px, 17 images' up to 0.09 px, the RMS from the true corners 0.09638 → 0.09636 px.
    """
    first_up = g.shape[0] * g.shape[1] <= UPSCALED_FIRST_MAX_PX
    for upscaled in (True, False) if first_up else (False, True):
        c = _quad_grid_at(g, pattern_size, upscaled)
        if c is not None:
            return c
    return None


def _quad_grid_at(g: np.ndarray, pattern_size: tuple[int, int], upscaled: bool) -> np.ndarray | None:
    """The quad detector's corners (N, 1, 2) float32 in ``g``'s pixels, searched on ``g`` itself or
    on it upscaled 2× (the corners mapped back); None if it finds no whole grid."""
    if not upscaled:
        ok, c = cv2.findChessboardCorners(g, pattern_size, flags=QUAD_FLAGS)
        return c if ok else None
    up = cv2.resize(g, None, fx=2, fy=2, interpolation=cv2.INTER_LINEAR)
    ok, c = cv2.findChessboardCorners(up, pattern_size, flags=QUAD_FLAGS)
    # resize maps pixel centre i to 2i + 0.5
    return ((c - 0.5) / 2.0).astype(np.float32) if ok else None


def _sb_grid(g: np.ndarray, pattern_size: tuple[int, int], flags: int = SB_FLAGS) -> np.ndarray | None:
    """``findChessboardCornersSB``'s corners (N, 1, 2) float32 in ``g``, None if not found."""
    ok, c = cv2.findChessboardCornersSB(g, pattern_size, flags=flags)
    return c.astype(np.float32) if ok else None


def _sb_grid_upsampled(g: np.ndarray, pattern_size: tuple[int, int]) -> np.ndarray | None:
    """:func:`_sb_grid` with ``CALIB_CB_ACCURACY``: SB's search of the image upsampled 2×."""
    return _sb_grid(g, pattern_size, SB_UPSAMPLED_FLAGS)


def grid_is_regular(corners: np.ndarray, pattern_size: tuple[int, int], max_kink: float = 0.25) -> bool:
    """Whether detected corners (N, 2) form a smooth grid: along every row and column the
    second difference stays below ``max_kink`` × the local corner spacing. Perspective and
    lens distortion bend a grid by a few percent of a square; a misplaced corner kinks it by
    tens of percent."""
    nx, ny = pattern_size
    c = np.asarray(corners, dtype=np.float64).reshape(ny, nx, 2)
    for grid in (c, c.transpose(1, 0, 2)):
        if grid.shape[1] < 3:
            continue
        d2 = np.linalg.norm(grid[:, 2:] - 2 * grid[:, 1:-1] + grid[:, :-2], axis=-1)
        spacing = 0.5 * (np.linalg.norm(grid[:, 2:] - grid[:, 1:-1], axis=-1)
                         + np.linalg.norm(grid[:, 1:-1] - grid[:, :-2], axis=-1))
        if np.any(d2 > max_kink * spacing):
            return False
    return True


def canonical_order(corners: np.ndarray, pattern_size: tuple[int, int]) -> np.ndarray:
    """Corners (N, 2) renumbered so that the numbering does not depend on OpenCV's choice.

    A board of odd × odd squares (the paper's 9 × 7) looks the same turned by 180°, so OpenCV
    may number its corners from either end, differently between views and between the IR and
    RGB image of one pair — which silently ruins Eq. 1. We fix the numbering by the image: the
    rows run left to right (the mean step along a row points to +x); for a board turned close to
    90° in its plane, where that is undecided, the columns run top to bottom. A person holds the
    board upright enough for this, and the IR and RGB cameras of a Kinect, 2.5 cm apart with the
    same orientation, see it the same way, so both get the same numbering.
    """
    nx, ny = pattern_size
    c = np.asarray(corners, dtype=np.float64).reshape(ny, nx, 2)
    row = np.mean(c[:, 1:] - c[:, :-1], axis=(0, 1))
    col = np.mean(c[1:] - c[:-1], axis=(0, 1))
    if abs(row[0]) >= 0.3 * np.linalg.norm(row):
        flip = row[0] < 0
    else:
        flip = col[1] < 0
    out = c.reshape(-1, 2)
    return out[::-1].copy() if flip else out.copy()
