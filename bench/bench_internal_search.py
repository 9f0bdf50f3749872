"""The internal views' board search: the quad detector on the image upscaled 2× first, and on the image first.

    .venv/bin/python bench/bench_internal_search.py                     # the demo's quick internal views, rendered
    .venv/bin/python bench/bench_internal_search.py --settings full     # 100 views a sensor: ≈ 1 min of renders
    .venv/bin/python bench/bench_internal_search.py --capture out/demo/capture/internal   # a kept capture's views

Every lamp-lit IR and colour image of the demo's internal capture (rendered here by the demo's
own stage, :func:`kinectnet.experiment.stages.internal_capture`, into a temporary folder, or read
from a capture folder) is searched by :func:`calib.corners.find_board_corners` in both orders of
the quad detector's two searches — upscaled first (``calib.corners.UPSCALED_FIRST_MAX_PX``, what
the calibration uses on 640 × 480 images) and the image first (as every image was searched before
the sixteenth pass of docs/speed.md) — the kept results forgotten before each, the order of the two
alternating from image to image. The bench prints per camera how many images were searched and
found by each order, the CPU seconds of each (this thread's: the search runs on one core) and
their ratio, how far apart the two orders' corners are where both find a board (after
:func:`calib.corners.canonical_order`; the median image's largest distance, and how many images
have a corner more than ``--max-px`` apart), and, where the capture holds the truth, each order's
RMS distance from the true corners. It exits 1 if the upscaled-first order finds a board in fewer
images. Timings compare within one run (the machine may be shared).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import calib.corners as corners  # noqa: E402

#: Corners of the two orders closer than this (px) count as the same; a bound well below the
#: corners' noise (≈ 0.1 px RMS from the truth).
MAX_PX = 1e-3
ORDERS = ("upscaled first", "image first")


def capture_views(folder):
    """(label, camera, image, true corners (N, 2) or None) of each lamp-lit view's IR and colour
    image in a capture folder, the colour from its Bayer mosaic where it has no colour image."""
    from hardware.capture_folder import read_capture_folder
    from kinectnet.calibrate.internal import _load_rgb
    cap = read_capture_folder(folder)
    for f in cap.frames:
        if "ir" not in f.files:
            continue
        board = f.truth.board if f.truth is not None else None
        yield f"{f.sensor} {f.id} IR", "ir", cap.load(f, "ir"), None if board is None else board.corners_ir_px
        yield f"{f.sensor} {f.id} colour", "rgb", _load_rgb(cap, f), None if board is None else board.corners_rgb_px


def demo_views(settings_name: str):
    """:func:`capture_views` of the demo's internal capture with ``settings_name``'s views,
    rendered by the demo's stage into a temporary folder (removed afterwards)."""
    import dataclasses

    from kinectnet.experiment import FULL, QUICK
    from kinectnet.experiment.context import Context, resolve_vehicle
    from kinectnet.experiment.stages import internal_capture
    from scenes.rigs import get_rig
    settings = dataclasses.replace(FULL if settings_name == "full" else QUICK, keep_internal_capture=True)
    with tempfile.TemporaryDirectory() as tmp:
        ctx = Context(Path(tmp), get_rig("paper"), settings, [resolve_vehicle("car")], lambda p: None)
        internal_capture(ctx)
        yield from capture_views(ctx.internal_capture_dir)


def _search(image, pattern_size, order: str):
    """One search in ``order`` (the kept results forgotten first): (corners or None, CPU s)."""
    kept = corners.UPSCALED_FIRST_MAX_PX
    corners.UPSCALED_FIRST_MAX_PX = kept if order == ORDERS[0] else 0
    try:
        corners.forget_board_searches()
        t0 = time.thread_time()
        c = corners.find_board_corners(image, pattern_size)
        return c, time.thread_time() - t0
    finally:
        corners.UPSCALED_FIRST_MAX_PX = kept


def _rms(c, truth) -> float:
    """RMS distance (px) of corners ``c`` from ``truth``, in whichever numbering fits."""
    t = np.asarray(truth, dtype=np.float64)
    return min(float(np.sqrt(np.mean(np.sum((c - x) ** 2, 1)))) for x in (t, t[::-1]))


def compare(views, pattern_size=(8, 6), max_px: float = MAX_PX) -> dict:
    """Both orders on every view: per camera, counts, CPU seconds, the corners' distances between
    the orders, the squared distances from the truth, the labels found by one order only."""
    out = {}
    for i, (label, cam, image, truth) in enumerate(views):
        r = out.setdefault(cam, {"images": 0, "found": dict.fromkeys(ORDERS, 0), "cpu_s": dict.fromkeys(ORDERS, 0.0),
                                 "apart_px": [], "sq": {o: [] for o in ORDERS}, "one_only": {o: [] for o in ORDERS}})
        found = {}
        for order in (ORDERS if i % 2 == 0 else ORDERS[::-1]):
            found[order], s = _search(image, pattern_size, order)
            r["cpu_s"][order] += s
        r["images"] += 1
        for order, c in found.items():
            r["found"][order] += c is not None
            if c is not None and truth is not None:
                r["sq"][order].append(_rms(c, truth) ** 2)
        a, b = (found[o] for o in ORDERS)
        if (a is None) != (b is None):
            r["one_only"][ORDERS[0] if b is None else ORDERS[1]].append(label)
        elif a is not None:
            r["apart_px"].append(float(np.abs(corners.canonical_order(a, pattern_size)
                                              - corners.canonical_order(b, pattern_size)).max()))
    corners.forget_board_searches()
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--settings", choices=("quick", "full"), default="quick",
                   help="the demo's settings whose internal views are rendered (default quick)")
    p.add_argument("--capture", help="an internal capture folder to search instead")
    p.add_argument("--max-px", type=float, default=MAX_PX, help=f"corners closer are the same (default {MAX_PX})")
    a = p.parse_args(argv)
    views = capture_views(a.capture) if a.capture else demo_views(a.settings)
    res = compare(views, max_px=a.max_px)
    up, im = ORDERS
    print(f"{'camera':<8s} {'searched':>8s} {'found up':>9s} {'found im':>9s} {'cpu s up':>9s} {'cpu s im':>9s} "
          f"{'ratio':>6s} {'median px':>10s} {'max px':>8s} {'apart':>6s} {'rms up':>8s} {'rms im':>8s}")
    ok = True
    for cam, r in res.items():
        d = np.asarray(r["apart_px"])
        rms = {o: float(np.sqrt(np.mean(r["sq"][o]))) if r["sq"][o] else float("nan") for o in ORDERS}
        print(f"{cam:<8s} {r['images']:>8d} {r['found'][up]:>9d} {r['found'][im]:>9d} {r['cpu_s'][up]:>9.2f} "
              f"{r['cpu_s'][im]:>9.2f} {r['cpu_s'][up] / r['cpu_s'][im]:>6.2f} "
              f"{np.median(d) if d.size else float('nan'):>10.1e} {d.max() if d.size else float('nan'):>8.1e} "
              f"{int(np.sum(d > a.max_px)):>6d} {rms[up]:>8.4f} {rms[im]:>8.4f}")
        for who, labels in r["one_only"].items():
            for label in labels:
                print(f"  a board found {who} only: {label}")
        ok &= r["found"][up] >= r["found"][im]
    print("the upscaled-first order finds a board in as many images" if ok else
          "FEWER boards found upscaled first (above)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
