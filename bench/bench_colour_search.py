"""The network placements' colour board search, far-board (SB alone) and in the default order: boards found, time.

    .venv/bin/python bench/bench_colour_search.py                      # the demo's quick placements
    .venv/bin/python bench/bench_colour_search.py --settings full
    .venv/bin/python bench/bench_colour_search.py --capture out/demo/capture/network

Every colour image of the demo's network placements (rendered here as
``bench/bench_board_search.py`` renders them — every stream, the colour images the same as the
demo's — or read from a capture folder) is searched by
:func:`calib.corners.find_board_corners` twice — ``far_board=True`` (SB on the image, then SB
upsampled: what the live check and the network calibration use) and the default order (the quad
detector first, on the image upscaled 2× and on the image itself, then SB) — one right after the other, in this
process, the kept results forgotten before each. The bench prints how many were searched and
found by each, the time of each, the largest distance between the two searches' corners where
both find a board (after :func:`calib.corners.canonical_order`: the detectors may number the
board from either end) and how many images have a corner more than ``--max-px`` apart, and names
the images where one search only finds a board. It exits 1 if the far-board search finds a board
in fewer images than the default order. Timings compare within one run (the machine may be
shared).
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

#: Corners of the two searches closer than this (px) count as the same (cornerSubPix's convergence
#: from the two starts: within 1e-3 px on the full demo's candidate images but one corner of one
#: image, 0.27 px); a bound well below the corners' noise (≈ 0.1 px).
MAX_PX = 0.01


def compare(images, pattern_size=(8, 6), max_px: float = MAX_PX) -> dict:
    """Both searches on every image: counts, seconds, the largest corner distance, the labels
    found by one search only (keyed by the search that found them), the images with corners more
    than ``max_px`` apart."""
    out = {"images": 0, "found": {"far board": 0, "default": 0}, "both": 0, "max_px": 0.0, "apart": [],
           "one_only": {"far board": [], "default": []}, "seconds": {"far board": 0.0, "default": 0.0}}
    for label, rgb in images:
        forget_board_searches()
        t0 = time.perf_counter()
        a = find_board_corners(rgb, pattern_size)
        t1 = time.perf_counter()
        b = find_board_corners(rgb, pattern_size, far_board=True)
        t2 = time.perf_counter()
        out["images"] += 1
        out["seconds"]["default"] += t1 - t0
        out["seconds"]["far board"] += t2 - t1
        for name, c in (("default", a), ("far board", b)):
            out["found"][name] += c is not None
        if (a is None) != (b is None):
            out["one_only"]["default" if b is None else "far board"].append(label)
        elif a is not None:
            out["both"] += 1
            d = float(np.abs(canonical_order(a, pattern_size) - canonical_order(b, pattern_size)).max())
            out["max_px"] = max(out["max_px"], d)
            if d > max_px:
                out["apart"].append(f"{label} ({d:.2g} px)")
    forget_board_searches()
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--settings", choices=("quick", "full"), action="append",
                   help="the demo's settings to render (default quick; repeat for both)")
    p.add_argument("--capture", action="append", default=[], help="a network capture folder to search instead")
    p.add_argument("--max-px", type=float, default=MAX_PX, help=f"corners closer are the same (default {MAX_PX})")
    a = p.parse_args(argv)
    sources = ([(f, capture_images(f, "rgb")) for f in a.capture] if a.capture
               else [(s, demo_images(s, "rgb")) for s in (a.settings or ["quick"])])
    ok = True
    print(f"{'images':<40s} {'searched':>8s} {'default':>8s} {'far':>6s} {'default s':>10s} {'far s':>8s} "
          f"{'ratio':>6s} {'max px':>8s} {'apart':>6s}")
    for name, images in sources:
        r = compare(images, max_px=a.max_px)
        d, s = r["seconds"]["default"], r["seconds"]["far board"]
        print(f"{name:<40s} {r['images']:>8d} {r['found']['default']:>8d} {r['found']['far board']:>6d} {d:>10.2f} "
              f"{s:>8.2f} {s / d if d else float('nan'):>6.2f} {r['max_px']:>8.1e} {len(r['apart']):>6d}")
        for who, labels in r["one_only"].items():
            for label in labels:
                print(f"  a board found by the {who} search only: {label}")
        for label in r["apart"]:
            print(f"  corners more than {a.max_px:g} px apart: {label}")
        if r["found"]["far board"] < r["found"]["default"]:
            ok = False
    print("the far-board search finds a board in as many images" if ok else
          "FEWER boards found by the far-board search (above)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
