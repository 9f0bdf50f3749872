"""glibc's allocator set to keep the memory a process frees for its next frames.

Why. A frame is made of arrays of 1–5 MB (a 640 × 480 float32 image: 1.2 MB), allocated and
freed by the dozen each frame. glibc hands an allocation above its mmap threshold to ``mmap``
and back to the kernel when it is freed, and gives the free top of a heap back above its trim
threshold; both start low (128 kB) and rise as large blocks are freed. So a frame's arrays kept
touching fresh pages — a page fault and a page the kernel zeroes per 4 kB — most of all on the
threads other than the main one (each allocating from an arena of its own: the colour image
made beside the depth, frames rendered ahead by a simulated device, the pools' work). On the
bench's frame (``bench/bench_render.py``'s scene, 2 cores, processes alternating), with glibc's
defaults: 460–1 300 page faults and 2.7–9.5 ms of system time a frame on the main thread,
860–6 700 and 6.4–24 ms on another thread; with the mmap threshold fixed at
:data:`MMAP_THRESHOLD` and the trim threshold at :data:`TRIM_THRESHOLD`: 0–10 faults and
3.1–5.1 ms, 0–30 and 4.4–6.0 ms, that frame on a thread 47–67 → 40–54 ms. The quick demo:
0.72–0.73 → 0.32–0.33 million page faults, 5.4–5.8 → 3.7–3.9 s of system time. The cost: a
process keeps up to :data:`TRIM_THRESHOLD` of freed memory per arena instead of returning it
(the quick demo's peak 1.50–1.52 → 1.64–1.65 GB).

Where the C library is not glibc (macOS, musl) nothing is done. glibc's own settings win:
where ``MALLOC_MMAP_THRESHOLD_``, ``MALLOC_TRIM_THRESHOLD_``, ``MALLOC_TOP_PAD_`` or a
``glibc.malloc`` tunable (``GLIBC_TUNABLES``) is set, nothing is changed; ``KINECTNET_ALLOCATOR=libc``
leaves glibc's defaults as they are (its thresholds rising as it goes). Where memory comes from
changes no value: results are the same bits either way.
"""
from __future__ import annotations

import ctypes
import functools
import os
import platform

__all__ = ["ALLOCATOR_ENV", "MMAP_THRESHOLD", "TRIM_THRESHOLD", "keep_freed_memory", "allocator_report"]

#: Set to "libc" to leave the C library's allocator as it is.
ALLOCATOR_ENV = "KINECTNET_ALLOCATOR"

#: Allocations up to this size come from the heap, not ``mmap`` (glibc's largest on 64-bit: 32 MiB).
MMAP_THRESHOLD = 32 * 1024 * 1024
#: The free top of a heap is given back to the kernel only beyond this.
TRIM_THRESHOLD = 128 * 1024 * 1024
# mallopt's parameter numbers (malloc.h)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_GLIBC_ENV = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_TOP_PAD_")


def _user_settings() -> list[str]:
    """glibc's own allocator settings found in the environment."""
    found = [v for v in _GLIBC_ENV if os.environ.get(v)]
    if "glibc.malloc." in os.environ.get("GLIBC_TUNABLES", ""):
        found.append("GLIBC_TUNABLES")
    return found


@functools.cache
def keep_freed_memory() -> str:
    """Fix glibc's mmap and trim thresholds at :data:`MMAP_THRESHOLD` and :data:`TRIM_THRESHOLD`
    (see the module docstring), once per process; ``calib`` does it when first imported.

    Returns
    -------
    str
        What was done, as :func:`allocator_report` says it.
    """
    libc, version = platform.libc_ver()
    user = _user_settings()
    if libc != "glibc":
        report = f"the C library's own ({libc or 'not glibc'}): nothing set"
    elif user:
        report = f"glibc {version}, as {', '.join(user)} set it"
    elif os.environ.get(ALLOCATOR_ENV, "").strip().lower() == "libc":
        report = f"glibc {version}: its own ({ALLOCATOR_ENV}=libc)"
    else:
        try:
            mallopt = ctypes.CDLL(None).mallopt
            ok = mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1 and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
        except (OSError, AttributeError):
            ok = False
        report = (f"glibc {version}: freed memory kept (mmap threshold {MMAP_THRESHOLD >> 20} MiB, trim threshold "
                  f"{TRIM_THRESHOLD >> 20} MiB)" if ok else f"glibc {version}: its own (mallopt refused)")
    return report


def allocator_report() -> str:
    """What :func:`keep_freed_memory` did in this process (``kinectnet doctor``)."""
    return keep_freed_memory()
