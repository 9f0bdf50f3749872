"""Benchmark (not a test): how long the network calibration of the paper's rig takes (issue 4).

The paper's rig, ``--per-pair`` board placements in each of its four overlaps (both sensors'
projector-on IR, raw depth and colour, both projectors on), rendered first into a capture folder
(``kinectnet render --scene network``) and timed separately. Then timed, stage by stage, on the
decoded images:

* colour corners — :func:`calib.network_calibration.detect_colour_observations` on every view;
* exact, pairs — :func:`calib.board_network.solve_board_network` on each pair's placements;
* paper's method — :func:`calib.network_calibration.paper_pair` on each pair (median filter, IR
  corners, depth at the corners, ODR plane, Eqs. 11–15; up to 5 placements used, 10 tried);
* joint solve — one bundle adjustment over every placement of every sensor;

and ``kinectnet calibrate network`` end to end (:func:`kinectnet.network.run_network` after
reading the capture folder: all of the above, plus the chain, the loops and the rig YAML).
Each figure is the median of ``--repeat`` runs, wall clock, on the machine it runs on.

Run: ``python bench/bench_network.py [--per-pair 16] [--repeat 1] [--capture DIR]``.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

from calib.board_network import solve_board_network
from calib.corners import board_object_points, forget_board_searches
from calib.network_calibration import detect_colour_observations, paper_pair
from kinectnet.network import overlap_pairs, read_network_views, render_placements, run_network, write_network_capture
from scenes.paper_rig import paper_rig


def _timed(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        forget_board_searches()     # time the searches, not the kept results of the last run's
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-pair", type=int, default=16)
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--capture", help="an existing network capture folder (else one is rendered)")
    args = ap.parse_args(argv)
    rig = paper_rig()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        cap_dir = Path(args.capture) if args.capture else Path(tmp) / "capture"
        if not args.capture:
            t0 = time.perf_counter()
            pairs = overlap_pairs(rig)
            rows.append(("overlap graph from the rig (not calibration)", time.perf_counter() - t0))
            t0 = time.perf_counter()
            pl = render_placements(rig, args.per_pair, 0, pairs=pairs)
            write_network_capture(cap_dir, rig, pl)
            rows.append((f"render {len(pl)} placements, {sum(len(p.frames) for p in pl)} frames (not calibration)",
                         time.perf_counter() - t0))
        t_read, (views, cap, (pattern, square)) = _timed(lambda: read_network_views(cap_dir), 1)
        kin = {s: cap.rig.kinect(s) for s in cap.rig.names}
        P = board_object_points(pattern, square)
        t_c, obs = _timed(lambda: detect_colour_observations(views, pattern), args.repeat)
        pairs = sorted({tuple(sorted({o.sensor for o in obs if o.placement == p})) for p in {o.placement for o in obs}})

        def exact_pairs():
            return [solve_board_network({a: kin[a], b: kin[b]}, [o for o in obs if o.sensor in (a, b)
                                        and {a, b} <= {q.sensor for q in obs if q.placement == o.placement}], P, a)
                    for a, b in pairs]
        t_e, _ = _timed(exact_pairs, args.repeat)

        def paper_pairs():
            by = {s: {v.placement: v for v in views if v.sensor == s} for s in kin}
            return [paper_pair({p: v for p, v in by[a].items() if p in by[b]}, by[b], a, b, kin, pattern,
                               square_size_m=square) for a, b in pairs]
        t_p, _ = _timed(paper_pairs, args.repeat)
        t_j, _ = _timed(lambda: solve_board_network(kin, obs, P, cap.rig.reference), args.repeat)

        def end_to_end():
            v, c, (pt, sq) = read_network_views(cap_dir)
            return run_network(v, {s: c.rig.kinect(s) for s in c.rig.names}, c.rig.reference, pt, sq, c.rig,
                               truth=c.rig, out=Path(tmp) / "rig.yaml", overwrite=True)
        t_all, _ = _timed(end_to_end, args.repeat)
        rows += [("read the capture folder, decode the PNGs", t_read),
                 (f"colour corners, {len(views)} images", t_c),
                 (f"exact method, {len(pairs)} pair bundle adjustments", t_e),
                 (f"paper's method, {len(pairs)} pairs", t_p),
                 (f"joint solve, {len(kin)} sensors, {len({o.placement for o in obs})} placements", t_j),
                 ("kinectnet calibrate network, end to end", t_all)]
    w = max(len(r[0]) for r in rows)
    print(f"network calibration of the paper's rig, {args.per_pair} placements per pair "
          f"(median of {args.repeat})")
    for name, t in rows:
        print(f"  {name:<{w}}  {t:8.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
