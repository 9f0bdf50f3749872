"""Independent items on a few threads, their results in the items' order.

For work whose library releases Python's lock: OpenCV's board search and calibration and the
image codecs run on one core per call (:func:`calib.cpu_dispatch.serial_work_threads`: a 2-core
machine searches two images at once), frames on a few (``sim.batch.render_frames``). Each item's
result is what the call gives on its own thread, whatever the thread count: the results are the
same as one after another. :func:`in_row_bands` splits one image's rows among threads, for a
compiled loop that writes its rows in place (the matcher's); :func:`beside` runs one piece of
work next to the caller's (a frame's colour image beside its depth); :func:`ahead` work done
before it is asked for, on a pool of its own (a simulated sensor's next frame).
"""
from __future__ import annotations

import os
import threading
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Callable, Iterable, Iterator, Sequence, TypeVar

import numpy as np

from calib.cpu_dispatch import serial_work_threads

__all__ = ["ahead", "ahead_threads", "beside", "in_halves", "in_row_bands", "map_beside", "ordered_imap", "ordered_map"]

A = TypeVar("A")
R = TypeVar("R")


def ordered_imap(fn: Callable[[A], R], items: Iterable[A], threads: int, name: str = "kinectnet-worker") -> Iterator[R]:
    """``fn(x)`` for each of ``items``, yielded in the items' order, computed on ``threads``
    threads (1: on the calling thread, as the results are read). ``items`` is read at most
    ``2·threads`` ahead of the result yielded, so a long sequence never holds more than that many
    results.

    Raises
    ------
    Whatever ``fn`` raises for an item, when that item's result is reached: the results before it
    have been yielded.
    """
    n = int(threads)
    if n <= 1:
        for x in items:
            yield fn(x)
        return
    with ThreadPoolExecutor(n, thread_name_prefix=name) as pool:
        pending: deque = deque()
        try:
            for x in items:
                pending.append(pool.submit(fn, x))
                if len(pending) >= 2 * n:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
        finally:
            for f in pending:
                f.cancel()


def ordered_map(fn: Callable[[A], R], items: Iterable[A], threads: int | None = None) -> list[R]:
    """``[fn(x) for x in items]``, computed on ``threads`` threads (default
    :func:`calib.cpu_dispatch.serial_work_threads`; 1, or a single item: on the calling thread).

    Raises
    ------
    Whatever ``fn`` raises for the first item, in the items' order, that raised (the later items
    may have been computed, and are dropped).
    """
    items = list(items)
    n = serial_work_threads() if threads is None else int(threads)
    return list(ordered_imap(fn, items, min(n, len(items)), "kinectnet-serial"))


class _KeptPool:
    """A thread pool kept for the process (one made per call would cost more than a small
    image's rows), grown when a call wants more threads; a forked child makes its own (the
    parent's threads do not exist in it)."""

    def __init__(self, name: str):
        self._name = name
        self._lock = threading.Lock()
        self._pool: tuple[ThreadPoolExecutor, int, int] | None = None  # (pool, its size, the process it is in)

    def __call__(self, threads: int) -> ThreadPoolExecutor:
        with self._lock:
            kept = self._pool
            if kept is None or kept[1] < threads or kept[2] != os.getpid():
                if kept is not None and kept[2] == os.getpid():
                    kept[0].shutdown(wait=False)      # its threads end after what was handed to them
                kept = self._pool = (ThreadPoolExecutor(threads, thread_name_prefix=self._name), threads, os.getpid())
            return kept[0]


_band_pool = _KeptPool("kinectnet-rows")
_beside_pool = _KeptPool("kinectnet-beside")
_ahead_pool = _KeptPool("kinectnet-ahead")


def ahead_threads() -> int:
    """Threads that work started :func:`ahead` runs on: :func:`calib.cpu_dispatch.serial_work_threads`.
    As many as the cores, not one fewer: the caller mostly waits for what it started (a reader
    for its next frame), and a frame whose one-core steps leave part of the machine idle is
    rendered beside the next one."""
    return serial_work_threads()


def ahead(fn: Callable[..., R], *args) -> Future:
    """Start ``fn(*args)`` on a pool of its own, for work done before it is asked for (a
    simulated sensor's next frame while its reader handles the last one:
    ``hardware.sim_device.SimulatedDevice``). Unlike :func:`beside`'s, this work may itself start
    work beside (a frame's colour beside its depth) and wait for it: the two pools never wait on
    each other. Returns its :class:`~concurrent.futures.Future`; ``result()`` raises what ``fn``
    raised."""
    return _ahead_pool(ahead_threads()).submit(fn, *args)


def beside(fn: Callable[..., R], *args) -> Future:
    """Start ``fn(*args)`` on a thread of its own while the caller goes on, for work whose
    library releases Python's lock and which would otherwise wait for the caller's: a frame's
    colour image beside its depth (``sim.renderer.KinectRenderer.render``). Returns its
    :class:`~concurrent.futures.Future`; its ``result()`` raises what ``fn`` raised. As many at
    once as :func:`calib.cpu_dispatch.serial_work_threads` (frames rendered on several threads
    each start one). Work started beside must not itself wait for other work started beside (the
    pool's threads could all be waiting for work queued behind them): :func:`map_beside` does not."""
    return _beside_pool(serial_work_threads()).submit(fn, *args)


def map_beside(fn: Callable[[A], R], items: Sequence[A]) -> list[R]:
    """``[fn(x) for x in items]``: every item but the last started :func:`beside` the caller,
    which computes the last, for a few items of similar cost whose library releases Python's
    lock (the matcher's albedo boxes, an image's halves: :func:`in_halves`). An item no thread has
    taken by then the caller computes too, so it never waits for work queued behind other work,
    and it may be called from work started beside.

    Raises
    ------
    Whatever ``fn`` raises for the first item, in the items' order, that raised, once every item
    has ended.
    """
    items = list(items)
    if len(items) <= 1:
        return [fn(x) for x in items]

    def outcome(x):
        try:
            return fn(x), None
        except BaseException as exc:    # noqa: BLE001 — raised below, in the items' order
            return None, exc

    def waited(f: Future):
        exc = f.exception()
        return (None, exc) if exc is not None else (f.result(), None)

    started = [beside(fn, x) for x in items[:-1]]
    last = outcome(items[-1])
    # each started item waited for, or computed here where no thread had taken it
    outcomes = [outcome(x) if f.cancel() else waited(f) for f, x in zip(started, items)] + [last]
    first = next((e for _, e in outcomes if e is not None), None)
    if first is not None:
        raise first
    return [v for v, _ in outcomes]


def in_halves(fn: Callable[[np.ndarray], np.ndarray], image: np.ndarray, margin: int) -> np.ndarray:
    """``fn(image)`` as ``fn`` of the image's top and bottom halves, side by side
    (:func:`map_beside`), for a filter that runs on one core (the matcher's speckle filter;
    OpenCV's median, grey dilation and erosion would do, and were measured not to gain in
    a frame at ≈ 0.3 ms each): each half is cut with ``margin`` rows of the image beyond it, and
    only the half's own rows of ``fn``'s result are kept.

    The same result as ``fn`` of the whole image wherever a row of ``fn``'s result depends only
    on the input's rows within ``margin`` of it and on where the image's top and bottom edges are
    (each half keeps its own edge, and a kept row is at least ``margin`` rows from a cut): a
    median, a dilation or an erosion over a window of radius ≤ ``margin`` and per-pixel
    arithmetic around them — not a box filter's running sums, whose rounding depends on where a
    sum started. An image under 4 ``margin`` rows (or 2) is filtered whole.

    Parameters
    ----------
    fn : callable (ndarray (h, ...)) -> ndarray (h, ...)
        Of a band of rows of ``image``, its result for those rows (any dtype, the rows first).
    image : ndarray (H, ...)
    margin : int
        Rows each half is cut with beyond its own.

    Returns
    -------
    ndarray (H, ...)
        ``fn``'s result for the whole image.
    """
    h = image.shape[0]
    margin = int(margin)
    if h < max(4 * margin, 2):
        return fn(image)
    mid = h // 2

    def half(rows):
        y0, y1 = rows
        a, b = max(y0 - margin, 0), min(y1 + margin, h)
        return fn(image[a:b])[y0 - a:y1 - a]

    top, bottom = map_beside(half, [(0, mid), (mid, h)])
    out = np.empty((h, *top.shape[1:]), dtype=top.dtype)
    out[:mid], out[mid:] = top, bottom
    return out


#: Bands a thread's share of the rows is cut into: a thread that the machine does not run (the
#: other core busy with a board search) leaves its bands to the others, which take them as they
#: finish their own, instead of holding up the whole call.
BANDS_PER_THREAD = 4


def in_row_bands(fn: Callable[[int, int], object], row_costs, min_rows: int = 16, threads: int | None = None) -> None:
    """``fn(y0, y1)`` over bands of rows that together cover ``0 … len(row_costs)``, on
    ``threads`` threads, the calling thread one of them; for a compiled kernel that releases
    Python's lock and writes its rows' results in place (:mod:`sim.same_surface`,
    :mod:`sim.zncc`), whose rows do not depend on each other.

    The rows are cut into :data:`BANDS_PER_THREAD` bands a thread of about equal cost, and each
    thread takes the next band not yet taken until none is left: a thread that gets no core (on
    a busy machine) holds up the call by one band at most, and one that has not started when the
    bands run out is not waited for.

    Parameters
    ----------
    fn : callable (y0, y1)
    row_costs : array-like (H,)
        What each row costs, in any unit (its pixels to compute).
    min_rows : int
        Fewer rows than this per band are not worth a band.
    threads : int, optional
        Default :func:`calib.cpu_dispatch.serial_work_threads`.

    Raises
    ------
    Whatever ``fn`` raises (the first band's to fail), once every band taken has ended.
    """
    costs = np.asarray(row_costs, dtype=np.float64)
    h = len(costs)
    most = h // max(int(min_rows), 1)          # bands of at least min_rows
    n = max(1, min(serial_work_threads() if threads is None else int(threads), most))
    total = float(costs.sum())
    if n == 1 or total <= 0:
        fn(0, h)
        return
    parts = min(n * BANDS_PER_THREAD, most)
    # band edges where the cumulative cost crosses each parts-th of the total
    edges = np.searchsorted(np.cumsum(costs), total * np.arange(1, parts) / parts, side="left") + 1
    bounds = [0, *sorted(set(int(e) for e in edges if 0 < e < h)), h]
    bands = list(zip(bounds[:-1], bounds[1:]))
    taken = iter(range(len(bands)))
    lock = threading.Lock()
    failed: list[BaseException] = []

    def drain() -> None:
        while True:
            with lock:
                i = next(taken, None)
                if i is None or failed:
                    return
            try:
                fn(*bands[i])
            except BaseException as exc:    # noqa: BLE001 — handed to the caller, raised there
                with lock:
                    failed.append(exc)
                return

    pool = _band_pool(n - 1)
    helpers = [pool.submit(drain) for _ in range(n - 1)]
    drain()
    for f in helpers:
        if not f.cancel():          # started: it ends after its band
            f.result()
    if failed:
        raise failed[0]
