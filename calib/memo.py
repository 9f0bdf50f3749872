"""Results kept for the next identical request: a bounded, thread-safe map, and the key of an
array's contents.

Three pure functions of large inputs are asked the same question again within a run: the board
search of an image (a capture's live check, then the calibration that reads it back), a sensor's
depth from one IR image (a scan stage's captures), a sensor's matcher (every stage's renderers).
Each keeps its answers here instead of a dictionary, an eviction rule and a lock of its own.
"""
from __future__ import annotations

import hashlib
import threading
import zlib
from collections import OrderedDict
from typing import Hashable

import numpy as np

__all__ = ["ArrayMemo", "BoundedMemo", "array_key"]


def array_key(a: np.ndarray, *args) -> bytes:
    """A 32-byte BLAKE2b key of the array's shape, dtype and bytes and of ``args`` (their repr):
    equal for equal contents, whatever array object holds them."""
    a = np.ascontiguousarray(a)
    h = hashlib.blake2b(repr((a.shape, a.dtype.str, *args)).encode(), digest_size=32)
    h.update(a.data)
    return h.digest()


class BoundedMemo:
    """At most ``size`` values by key, the least recently used dropped first; safe to use from
    several threads (frames render, and images are searched, on worker threads).

    Parameters
    ----------
    size : int
    """

    _MISSING = object()

    def __init__(self, size: int):
        self.size = int(size)
        self._items: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: Hashable, default=None):
        """The value kept for ``key`` (it becomes the most recently used), or ``default``."""
        with self._lock:
            value = self._items.get(key, self._MISSING)
            if value is self._MISSING:
                return default
            self._items.move_to_end(key)
            return value

    def put(self, key: Hashable, value) -> None:
        """Keep ``value`` for ``key``, dropping the least recently used beyond ``size``."""
        with self._lock:
            self._items[key] = value
            self._items.move_to_end(key)
            while len(self._items) > self.size:
                self._items.popitem(last=False)

    def clear(self) -> None:
        with self._lock:
            self._items.clear()

    def __contains__(self, key: Hashable) -> bool:
        with self._lock:
            return key in self._items

    def __len__(self) -> int:
        with self._lock:
            return len(self._items)


class ArrayMemo:
    """At most ``size`` results of a function of one array, kept by the array's contents, for an
    array that arrives many times a second (a sensor's IR image before its depth is matched):
    a CRC-32 of its bytes (≈ 0.1 ms for a 640 × 480 uint16 image, where :func:`array_key`'s
    BLAKE2b took 0.5 ms of a 30 ms frame) finds the candidate, and the kept copy of the array,
    compared whole, confirms it — so a checksum that two arrays share never returns the other's
    result. Safe to use from several threads.

    Parameters
    ----------
    size : int
    """

    def __init__(self, size: int):
        self._kept = BoundedMemo(size)

    @staticmethod
    def _key(a: np.ndarray) -> tuple:
        return a.shape, a.dtype.str, zlib.crc32(a.data)

    _MISSING = object()

    def _hit(self, a: np.ndarray, key: tuple):
        hit = self._kept.get(key)
        return hit[1] if hit is not None and np.array_equal(hit[0], a) else self._MISSING

    def get(self, a: np.ndarray, default=None):
        """The result kept for an array equal to ``a`` (same shape, dtype and values), or
        ``default``."""
        a = np.ascontiguousarray(a)
        value = self._hit(a, self._key(a))
        return default if value is self._MISSING else value

    def put(self, a: np.ndarray, value) -> None:
        """Keep ``value`` for ``a`` (a copy of ``a`` is kept with it)."""
        a = np.ascontiguousarray(a)
        self._kept.put(self._key(a), (a.copy(), value))

    def kept(self, a: np.ndarray, make):
        """The result kept for an array equal to ``a``, else ``make()``'s, kept for ``a``: the
        :meth:`get` then :meth:`put` of a miss with the checksum taken once."""
        a = np.ascontiguousarray(a)
        key = self._key(a)
        value = self._hit(a, key)
        if value is self._MISSING:
            value = make()
            self._kept.put(key, (a.copy(), value))
        return value

    def clear(self) -> None:
        self._kept.clear()

    def __len__(self) -> int:
        return len(self._kept)
