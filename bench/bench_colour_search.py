"""The network placements' colour board search, SB first and in the default order: the same boards, and the time.

    .venv/bin/python bench/bench_colour_search.py                      # the demo's quick placements
    .venv/bin/python bench/bench_colour_search.py --settings full
    .venv/bin/python bench/bench_colour_search.py --capture out/demo/capture/network

Every colour image of the demo's network placements (rendered here as
``bench/bench_board_search.py`` renders them — every stream, the colour images the same as the
demo's — or read from a capture folder) is searched by
:func:`calib.corners.find_board_corners` twice — ``sb_first=True`` (what the live check and the
network calibration use) and the default order (the quad detector first, on the image and on it
upscaled 2×) — one right after the other, in this process, the kept results forgotten before
each. Both must find a board in the same images; the bench prints how many were searched and
found, the time per search of each order, the largest distance between the two orders' corners
(after :func:`calib.corners.canonical_order`: the detectors may number the board from either
end), and exits 1 if a board is found by one order only or the corners are more than
``--max-px`` apart. Timings compare within one run (the machine may be shared).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_board_search import capture_images, demo_images  # noqa: E402
from calib.corners import canonical_order, find_board_corners, forget_board_searches  # noqa: E402

#: The corners of the two orders agree to cornerSubPix's convergence (measured: 4.6e-4 px at most
#: on the full demo's 174 candidate images); a bound well below the corners' noise (≈ 0.1 px).
MAX_PX = 0.01


def compare(images, pattern_size=(8, 6)) -> dict:
    """Both orders on every image: counts, seconds, the largest corner distance, the labels found by one only."""
    out = {"images": 0, "found": 0, "max_px": 0.0, "one_only": [], "seconds": {"sb first": 0.0, "default": 0.0}}
    for label, rgb in images:
        forget_board_searches()
        t0 = time.perf_counter()
        a = find_board_corners(rgb, pattern_size)
        t1 = time.perf_counter()
        b = find_board_corners(rgb, pattern_size, sb_first=True)
        t2 = time.perf_counter()
        out["images"] += 1
        out["seconds"]["default"] += t1 - t0
        out["seconds"]["sb first"] += t2 - t1
        if (a is None) != (b is None):
            out["one_only"].append(label)
        elif a is not None:
            out["found"] += 1
            d = float(np.abs(canonical_order(a, pattern_size) - canonical_order(b, pattern_size)).max())
            out["max_px"] = max(out["max_px"], d)
    forget_board_searches()
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--settings", choices=("quick", "full"), action="append",
                   help="the demo's settings to render (default quick; repeat for both)")
    p.add_argument("--capture", action="append", default=[], help="a network capture folder to search instead")
    p.add_argument("--max-px", type=float, default=MAX_PX, help=f"largest corner distance accepted (default {MAX_PX})")
    a = p.parse_args(argv)
    sources = ([(f, capture_images(f, "rgb")) for f in a.capture] if a.capture
               else [(s, demo_images(s, "rgb")) for s in (a.settings or ["quick"])])
    ok = True
    print(f"{'images':<40s} {'searched':>8s} {'found':>6s} {'default s':>10s} {'SB first s':>10s} {'ratio':>6s} "
          f"{'max px':>8s}")
    for name, images in sources:
        r = compare(images)
        d, s = r["seconds"]["default"], r["seconds"]["sb first"]
        print(f"{name:<40s} {r['images']:>8d} {r['found']:>6d} {d:>10.2f} {s:>10.2f} "
              f"{s / d if d else float('nan'):>6.2f} {r['max_px']:>8.1e}")
        for label in r["one_only"]:
            print(f"  DIFFERENT: a board found by one order only: {label}")
        if r["max_px"] > a.max_px:
            print(f"  DIFFERENT: the two orders' corners up to {r['max_px']:.1e} px apart (accepted: {a.max_px:g} px)")
        if r["one_only"] or r["max_px"] > a.max_px:
            ok = False
    print("the same boards, the corners within " + f"{a.max_px:g} px" if ok else "DIFFERENT (above)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
