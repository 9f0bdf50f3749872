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
from collections import OrderedDict
from typing import Hashable

import numpy as np

__all__ = ["BoundedMemo", "array_key"]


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
