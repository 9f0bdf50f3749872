"""Independent items on a few threads, their results in the items' order.

For work whose library releases Python's lock: OpenCV's board search and calibration and the
image codecs run on one core per call (:func:`calib.cpu_dispatch.serial_work_threads`: a 2-core
machine searches two images at once), frames on a few (``sim.batch.render_frames``). Each item's
result is what the call gives on its own thread, whatever the thread count: the results are the
same as one after another.
"""
from __future__ import annotations

from collections import deque
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Iterable, Iterator, TypeVar

from calib.cpu_dispatch import serial_work_threads

__all__ = ["ordered_imap", "ordered_map"]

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
