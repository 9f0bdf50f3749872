"""Independent items on a few threads, their results in the items' order.

For work whose library releases Python's lock: OpenCV's board search and calibration and the
image codecs run on one core per call (:func:`calib.cpu_dispatch.serial_work_threads`: a 2-core
machine searches two images at once), frames on a few (``sim.batch.render_frames``). Each item's
result is what the call gives on its own thread, whatever the thread count: the results are the
same as one after another.
"""
from __future__ import annotations

import os
import threading
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Iterable, Iterator, TypeVar

import numpy as np

from calib.cpu_dispatch import serial_work_threads

__all__ = ["in_row_bands", "ordered_imap", "ordered_map"]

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


_BAND_POOL_LOCK = threading.Lock()
_BAND_POOL: tuple[ThreadPoolExecutor, int, int] | None = None     # (pool, its size, the process it is in)


def _band_pool(threads: int) -> ThreadPoolExecutor:
    """A pool kept for the process: one made per call would cost more than a small image's rows.
    A forked child makes its own (the parent's threads do not exist in it)."""
    global _BAND_POOL
    with _BAND_POOL_LOCK:
        if _BAND_POOL is None or _BAND_POOL[1] < threads or _BAND_POOL[2] != os.getpid():
            _BAND_POOL = (ThreadPoolExecutor(threads, thread_name_prefix="kinectnet-rows"), threads, os.getpid())
        return _BAND_POOL[0]


def in_row_bands(fn: Callable[[int, int], object], row_costs, min_rows: int = 32, threads: int | None = None) -> None:
    """``fn(y0, y1)`` over bands of rows that together cover ``0 … len(row_costs)``, each band
    on its own thread (the calling thread takes the first), split so that the bands' costs are
    about equal; for a compiled kernel that releases Python's lock and writes its rows' results
    in place (:mod:`sim.same_surface`, :mod:`sim.zncc`), whose rows do not depend on each other.

    Parameters
    ----------
    fn : callable (y0, y1)
    row_costs : array-like (H,)
        What each row costs, in any unit (its pixels to compute).
    min_rows : int
        Fewer rows than this per band are not worth a thread.
    threads : int, optional
        Default :func:`calib.cpu_dispatch.serial_work_threads`.

    Raises
    ------
    Whatever ``fn`` raises, once every band has ended.
    """
    costs = np.asarray(row_costs, dtype=np.float64)
    h = len(costs)
    n = serial_work_threads() if threads is None else int(threads)
    n = max(1, min(n, h // max(int(min_rows), 1)))
    total = float(costs.sum())
    if n == 1 or total <= 0:
        fn(0, h)
        return
    # band edges where the cumulative cost crosses each n-th of the total
    edges = np.searchsorted(np.cumsum(costs), total * np.arange(1, n) / n, side="left") + 1
    bounds = [0, *sorted(set(int(e) for e in edges if 0 < e < h)), h]
    pool = _band_pool(len(bounds) - 2)
    rest = [pool.submit(fn, a, b) for a, b in zip(bounds[1:-1], bounds[2:])]
    try:
        fn(bounds[0], bounds[1])
    finally:
        for f in rest:
            f.result()
