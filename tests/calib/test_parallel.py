"""calib.parallel.ordered_map and the board search on several threads (calib.corners.find_boards_corners):
the results of one item after another, in the items' order, and the first failing item's error."""
import threading
import time

import numpy as np
import pytest

from calib.corners import find_board_corners, find_boards_corners, forget_board_searches
from calib.parallel import ordered_map


def test_results_come_in_the_items_order_whatever_finishes_first():
    # the first items sleep longest: on 3 threads they finish last
    def slow(i):
        time.sleep(0.02 * (5 - i))
        return i * i, threading.get_ident()
    out = ordered_map(slow, range(6), threads=3)
    assert [r for r, _ in out] == [i * i for i in range(6)]
    assert len({t for _, t in out}) > 1                        # they did run on several threads
    assert [r for r, _ in ordered_map(slow, range(6), threads=1)] == [i * i for i in range(6)]
    main = threading.get_ident()
    assert {t for _, t in ordered_map(slow, range(3), threads=1)} == {main}   # one thread: the caller's
    assert ordered_map(slow, [], threads=4) == []


def test_the_first_failing_item_in_order_raises():
    def f(i):
        if i == 1:
            time.sleep(0.05)        # finishes after item 3 has failed
            raise KeyError("item 1")
        if i == 3:
            raise ValueError("item 3")
        return i
    for threads in (1, 2, 4):
        with pytest.raises(KeyError, match="item 1"):
            ordered_map(f, range(5), threads=threads)


def _board_image(offset: int, square: int) -> np.ndarray:
    board = np.kron((np.indices((7, 9)).sum(0) % 2) * 200 + 30, np.ones((square, square))).astype(np.uint8)
    img = np.full((300, 360), 130, np.uint8)
    img[offset:offset + board.shape[0], offset + 10:offset + 10 + board.shape[1]] = board
    return img


def test_boards_searched_at_once_are_those_searched_one_by_one():
    images = [_board_image(20, 24), np.full((300, 360), 90, np.uint8), _board_image(40, 20), _board_image(8, 30)]
    forget_board_searches()
    alone = [find_board_corners(img, (8, 6)) for img in images]
    forget_board_searches()      # searched again, not answered from the kept results
    together = find_boards_corners(images, (8, 6), threads=3)
    assert [c is None for c in together] == [False, True, False, False]
    for a, b in zip(alone, together):
        assert (a is None and b is None) or np.array_equal(a, b)


def test_row_bands_cover_every_row_once_split_by_cost():
    from calib.parallel import BANDS_PER_THREAD, in_row_bands
    seen, lock = [], threading.Lock()

    def band(y0, y1):
        time.sleep(0.002)
        with lock:
            seen.append((y0, y1, threading.get_ident()))
    # the cost all in the last quarter of the rows: the bands cut that quarter, not the rest
    costs = np.r_[np.zeros(300), np.ones(100)]
    in_row_bands(band, costs, min_rows=4, threads=2)
    bands = sorted(seen)
    assert bands[0][0] == 0 and bands[-1][1] == 400
    assert all(a[1] == b[0] for a, b in zip(bands, bands[1:]))           # contiguous, no overlap
    assert len(bands) == 2 * BANDS_PER_THREAD and bands[0][1] == 313, bands
    assert len({t for *_, t in bands}) == 2 and threading.get_ident() in {t for *_, t in bands}
    seen.clear()
    in_row_bands(band, costs, min_rows=4, threads=1)
    assert [s[:2] for s in seen] == [(0, 400)]
    seen.clear()
    in_row_bands(band, np.ones(40), min_rows=32, threads=4)             # too few rows for two bands
    assert [s[:2] for s in seen] == [(0, 40)]


def test_a_thread_that_gets_no_core_does_not_hold_up_the_bands():
    # the pool's thread kept busy: the caller takes every band itself and does not wait for it
    from calib.parallel import _band_pool, in_row_bands
    release = threading.Event()
    blocker = _band_pool(1).submit(release.wait, 10)
    try:
        seen = []
        t0 = time.perf_counter()
        in_row_bands(lambda y0, y1: seen.append((y0, y1)), np.ones(100), min_rows=10, threads=2)
        assert time.perf_counter() - t0 < 5
        assert sorted(seen)[0][0] == 0 and sorted(seen)[-1][1] == 100 and len(seen) == 8
    finally:
        release.set()
        blocker.result()


def test_a_failing_row_band_raises_after_every_band_taken_has_ended():
    from calib.parallel import in_row_bands
    done, lock = [], threading.Lock()

    def band(y0, y1):
        if y0 == 0:
            time.sleep(0.02)
            raise RuntimeError("band 0")
        time.sleep(0.05)
        with lock:
            done.append((y0, y1))
    t0 = time.perf_counter()
    with pytest.raises(RuntimeError, match="band 0"):
        in_row_bands(band, np.ones(100), min_rows=10, threads=3)
    # the bands the others had taken when band 0 failed ended before the call returned; no more
    assert time.perf_counter() - t0 >= 0.05 and 1 <= len(done) < 9


def test_row_bands_run_in_a_forked_child_too():
    # a child forked after the pool was made (a process pool's worker) makes its own
    import multiprocessing as mp

    from calib.parallel import in_row_bands
    in_row_bands(lambda y0, y1: None, np.ones(100), min_rows=10, threads=2)      # the parent's pool exists
    ctx = mp.get_context("fork")
    with ctx.Pool(1) as pool:
        bands = pool.apply_async(_bands_in_child).get(timeout=30)
    assert bands[0][0] == 0 and bands[-1][1] == 100 and all(a[1] == b[0] for a, b in zip(bands, bands[1:]))


def _bands_in_child():
    from calib.parallel import in_row_bands
    seen = []
    in_row_bands(lambda y0, y1: seen.append((y0, y1)), np.ones(100), min_rows=10, threads=2)
    return sorted(seen)


def test_work_beside_runs_on_another_thread_while_the_caller_goes_on():
    from calib.parallel import beside
    started, release = threading.Event(), threading.Event()

    def work(x):
        started.set()
        assert release.wait(10)
        return x * 2, threading.get_ident()
    f = beside(work, 21)
    assert started.wait(10)            # running while the caller has not waited for it
    assert not f.done()
    release.set()
    value, thread = f.result(timeout=10)
    assert value == 42 and thread != threading.get_ident()

    def fails():
        raise ValueError("beside")
    with pytest.raises(ValueError, match="beside"):
        beside(fails).result(timeout=10)


def test_map_beside_gives_the_items_in_order_and_the_first_failing_items_error():
    from calib.parallel import map_beside
    main = threading.get_ident()

    def work(i):
        time.sleep(0.02 * (3 - i))          # the first items end last
        return i * i, threading.get_ident()
    out = map_beside(work, [0, 1, 2])
    assert [r for r, _ in out] == [0, 1, 4]
    assert out[-1][1] == main and out[0][1] != main         # the last on the caller, the others beside
    assert map_beside(work, []) == [] and map_beside(work, [2])[0] == (4, main)
    ended = []

    def fails(i):
        time.sleep(0.05 if i == 0 else 0.0)
        ended.append(i)
        if i in (0, 2):
            raise ValueError(f"item {i}")
        return i
    with pytest.raises(ValueError, match="item 0"):        # item 0's, though item 2 failed first
        map_beside(fails, [0, 1, 2])
    assert sorted(ended) == [0, 1, 2]                      # every item had ended


def test_a_filter_in_halves_is_the_filter_of_the_whole_image():
    """OpenCV's median, dilation and speckle filter of an image's two halves, each cut with the
    margin the filter reads, give the whole image's bits; an image too short is filtered whole.
    Made to fail by cutting the halves one row short of the margin."""
    import cv2

    from calib.parallel import in_halves
    rng = np.random.default_rng(5)
    for h in (480, 37, 7):
        img = (rng.random((h, 64)) * 255).astype(np.float32)
        for fn, margin in ((lambda a: cv2.medianBlur(a, 5), 2),
                           (lambda a: cv2.dilate(a, np.ones((11, 11), np.uint8)), 5)):
            assert np.array_equal(in_halves(fn, img, margin), fn(img)), f"{h} rows, margin {margin}"
    fixed = (rng.integers(1, 6, (300, 80)) * 16).astype(np.int16)

    def speckles(a):
        a = a.copy()
        cv2.filterSpeckles(a, 0, 20, 16)
        return a
    assert np.array_equal(in_halves(speckles, fixed, 24), speckles(fixed))


def test_a_filter_in_halves_does_not_wait_for_work_queued_behind_other_work():
    """Called from work started beside while every thread beside is busy, the caller filters
    both halves itself (it would wait for ever on a half queued behind the busy threads); and a
    half's error is raised to the caller."""
    from calib.cpu_dispatch import serial_work_threads
    from calib.parallel import beside, in_halves
    release = threading.Event()
    busy = [beside(release.wait, 30) for _ in range(serial_work_threads() - 1)]
    img = np.arange(400 * 3, dtype=np.float32).reshape(400, 3)
    threads = set()

    def fn(rows):
        threads.add(threading.get_ident())
        return rows * 2
    inner = beside(in_halves, fn, img, 10)
    try:
        assert np.array_equal(inner.result(timeout=30), img * 2)
        assert len(threads) == 1                     # both halves on the one thread left
    finally:
        release.set()
    for f in busy:
        f.result(timeout=30)

    def fails(rows):
        raise ValueError(f"{rows.shape[0]} rows")
    with pytest.raises(ValueError, match="rows"):
        in_halves(fails, img, 10)


def test_work_started_ahead_may_wait_for_work_beside_while_every_thread_beside_is_busy():
    """What a simulated sensor renders ahead starts work beside (a frame's colour beside its
    depth) and waits for it: on a pool of its own it ends while every thread beside is busy
    with work that waits for it (on the beside pool it would wait for ever); its error is
    raised by ``result()``. Made to fail by running ``ahead`` on the beside pool."""
    from calib.cpu_dispatch import serial_work_threads
    from calib.parallel import ahead, ahead_threads, beside
    assert ahead_threads() == serial_work_threads()
    release = threading.Event()
    done_ahead = threading.Event()

    def blocker():
        assert release.wait(30)
    busy = [beside(blocker) for _ in range(serial_work_threads())]

    def frame():
        colour = beside(lambda: 7)          # queued behind the busy threads until they are released
        done_ahead.set()
        return colour.result(timeout=30) * 6, threading.get_ident()
    f = ahead(frame)
    try:
        assert done_ahead.wait(10)          # it started: not queued behind the busy beside threads
    finally:
        release.set()
    value, thread = f.result(timeout=30)
    assert value == 42 and thread != threading.get_ident()
    for b in busy:
        b.result(timeout=30)

    def fails():
        raise ValueError("ahead")
    with pytest.raises(ValueError, match="ahead"):
        ahead(fails).result(timeout=10)
