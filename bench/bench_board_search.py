"""The paper method's board search in projector-lit IR, bounded and as it was: same corners, and the time.

    .venv/bin/python bench/bench_board_search.py                       # the demo's quick and full placements
    .venv/bin/python bench/bench_board_search.py --settings quick
    .venv/bin/python bench/bench_board_search.py --capture out/demo/capture/network

Every projector-lit IR image of the demo's network capture (rendered here as the demo's
``network_capture`` stage renders it, for the quick and the full settings, or read from a capture
folder) is searched by :func:`calib.external_plane.find_projector_lit_corners` twice — bounded (the
default) and ``bounded=False`` (the search as it was) — one right after the other, in this process.
The two must find the same corners, bit for bit, or none both; the bench prints how many images
were searched, found and not found, the time per search of each kind, and exits 1 on any
difference. Timings compare within one run (the machine may be shared).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from calib.external_plane import find_projector_lit_corners  # noqa: E402


def demo_images(settings_name: str, stream: str = "ir"):
    """(label, image) of every sensor of every placement the demo renders with ``settings_name``:
    its projector-lit IR (``stream`` "ir") or its colour ("rgb")."""
    from kinectnet.experiment import FULL, QUICK
    from kinectnet.network import overlap_pairs, render_placements
    from scenes.rigs import get_rig
    settings = {"quick": QUICK, "full": FULL}[settings_name]
    rig = get_rig("paper")
    placements = render_placements(rig, settings.per_pair, settings.seed, pairs=overlap_pairs(rig))
    for p in placements:
        for s, f in p.frames.items():
            yield f"{settings_name} placement {p.index:03d} {s}", getattr(f, stream)


def capture_images(folder: str, stream: str = "ir"):
    """(label, image) of every view of a network capture folder that has ``stream`` ("ir", "rgb")."""
    from kinectnet.network import read_network_views
    views, _, _ = read_network_views(folder)
    for v in views:
        if getattr(v, stream) is not None:
            yield f"{folder} placement {v.placement} {v.sensor}", getattr(v, stream)


def compare(images, pattern_size=(8, 6)) -> dict:
    """Both searches on every image: counts, seconds per kind, and the labels that differ."""
    out = {"images": 0, "found": 0, "not_found": 0, "differ": [],
           "seconds": {("found", "bounded"): 0.0, ("found", "unbounded"): 0.0,
                       ("not_found", "bounded"): 0.0, ("not_found", "unbounded"): 0.0}}
    for label, ir in images:
        t0 = time.perf_counter()
        a = find_projector_lit_corners(ir, pattern_size, bounded=False)
        t1 = time.perf_counter()
        b = find_projector_lit_corners(ir, pattern_size, bounded=True)
        t2 = time.perf_counter()
        same = (a is None and b is None) or (a is not None and b is not None and a.shape == b.shape
                                             and np.array_equal(a, b))
        kind = "found" if a is not None else "not_found"
        out["images"] += 1
        out[kind] += 1
        out["seconds"][(kind, "unbounded")] += t1 - t0
        out["seconds"][(kind, "bounded")] += t2 - t1
        if not same:
            out["differ"].append(label)
        print(f"  {label}: {'found' if a is not None else 'not found'}"
              f"{'' if same else ' — DIFFERENT when bounded'}  {t1 - t0:6.2f} s → {t2 - t1:6.2f} s",
              file=sys.stderr, flush=True)
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--settings", choices=("quick", "full"), action="append",
                   help="the demo's placements to render and search (default: both)")
    p.add_argument("--capture", action="append", default=[], help="a network capture folder to search instead")
    args = p.parse_args(argv)
    sources = [(c, capture_images(c)) for c in args.capture]
    if not sources:
        sources = [(s, demo_images(s)) for s in (args.settings or ["quick", "full"])]
    print(f"the paper method's board search in projector-lit IR, bounded vs as it was ({os.cpu_count()} CPU cores)")
    head = f"{'images':30}{'searched':>9}{'found':>7}{'not':>5}{'differ':>7}" \
           f"{'found s/img':>14}{'not found s/img':>18}"
    rows, bad = [], 0
    for name, images in sources:
        print(f"searching the {name} images …", file=sys.stderr, flush=True)
        r = compare(images)
        rows.append((name, r))
        bad += len(r["differ"])
    print(head)
    print("-" * len(head))
    for name, r in rows:
        sec = r["seconds"]

        def per(kind, r=r, sec=sec):
            n = r[kind]
            return (f"{sec[(kind, 'unbounded')] / n:5.2f} → {sec[(kind, 'bounded')] / n:4.2f}" if n else "—")
        print(f"{name[-30:]:30}{r['images']:9d}{r['found']:7d}{r['not_found']:5d}{len(r['differ']):7d}"
              f"{per('found'):>14}{per('not_found'):>18}")
        for label in r["differ"]:
            print(f"  DIFFERENT: {label}")
    print("s/img: seconds per search, as it was → bounded (both run one after the other on each image)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
