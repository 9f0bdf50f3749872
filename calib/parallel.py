"""Independent items on a few threads, their results in the items' order.

For work whose library releases Python's lock and runs on one core per call (OpenCV's board
search and calibration, image codecs: :func:`calib.cpu_dispatch.serial_work_threads`), so that a
2-core machine searches two images at once. Each item's result is what the call gives on its own
thread, whatever the thread count: the results are the same as one after another.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Iterable, TypeVar

from calib.cpu_dispatch import serial_work_threads

__all__ = ["ordered_map"]

A = TypeVar("A")
R = TypeVar("R")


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
    n = min(n, len(items))
    if n <= 1:
        return [fn(x) for x in items]
    with ThreadPoolExecutor(n, thread_name_prefix="kinectnet-serial") as pool:
        futures = [pool.submit(fn, x) for x in items]
        try:
            return [f.result() for f in futures]
        finally:
            for f in futures:
                f.cancel()
