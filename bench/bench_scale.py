"""Benchmark (not a test): how the network calibration's time grows with the rig (issue 18, "Scale").

The ring rig (:func:`scenes.ring_rig.ring_rig`) of 6, 12 and 24 sensors, neighbours 3.2 m apart at
every size (:func:`scenes.ring_rig.ring_radius_m`), so its overlap graph is one cycle of n pairs and
the work grows with n. Per size, two rows:

``rendered`` — the demo's two network stages, in this process, with the library functions they call,
at ``--per-pair`` placements per pair (3 by default, ``kinectnet demo --quick``'s; the full demo's 16
took 221 s of capture and 171 s of calibration for the six-ring alone on the 2-core development
machine under other sessions' load, so 6 + 12 + 24 sensors at 16 would take ≈ 45 minutes there):

* capture s — ``network_capture``: the overlap graph from the rig (:func:`kinectnet.network.overlap_pairs`),
  ``--per-pair`` placements per pair rendered (both sensors' projector-on IR, raw depth and colour,
  both projectors on; a placement kept when both find the board in colour) and the capture folder
  written (:func:`kinectnet.network.write_network_capture`);
* calibration s — ``kinectnet calibrate network`` on that folder: reading it and decoding the PNGs
  (:func:`kinectnet.network.read_network_views`), then :func:`kinectnet.network.run_network`
  (colour corners, each pair's bundle adjustment and the paper's method, the chain, the loops,
  the joint solve, the rig YAML), the capture's rig as the internal calibration (no ``--internal``:
  the poses are solved, the intrinsics held);
* solve s — the joint solve alone (:func:`calib.board_network.solve_board_network`) on that
  capture's colour corners; err — its largest sensor position error against the truth (mm).

``synthetic`` — the joint solve alone at ``--solve-per-pair`` placements per pair (16: issue 18's
"24 sensors × 16 placements per pair"): the board poses drawn as the capture draws them
(:func:`kinectnet.pair_views.pair_board_poses`), the true corners projected into both sensors'
colour cameras with 0.12 px white noise; nothing rendered.

Per row, ``dense / sparse``: the same solve with the normal equations made dense as before issue 18
(``np.linalg.solve`` of the whole damped H per step, ``pinv`` of the whole H for the covariance)
over the sparse one (Schur complement over the board poses), both timed here, one after the other,
on the same observations; ``max |Δt|`` how far the two solutions' sensor positions are apart (m).
The solve's figures are the median of ``--repeat`` solves. ``per sensor`` is (capture + calibration)
/ n for a rendered row and solve / n for a synthetic one.

Not the whole demo: ``kinectnet demo`` also calibrates each sensor's internals (100 views each:
per sensor, so n times one sensor's, see bench_internal.py) and scans the vehicles, and a ring wide
enough for 24 sensors 3.2 m apart (12.3 m radius) has no vehicle in range of its sensors. The figures
are wall clock on the machine it runs on; the load average is printed before and after (other work
on the machine slows every row alike only if it stays the same throughout). The dense solve's
``np.linalg.solve`` and ``pinv`` run on OpenBLAS's threads, which a machine busy with other work
stalls far more than the sparse path's small solves: run it with ``OPENBLAS_NUM_THREADS=1`` too
(printed in the header) to see how much of the ratio is that.

Run: ``python bench/bench_scale.py [--sizes 6 12 24] [--per-pair 3] [--solve-per-pair 16]
[--repeat 3] [--synthetic-only] [--no-dense]``.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import calib.board_network as board_network  # noqa: E402
from calib.board_network import BoardObservation, solve_board_network  # noqa: E402
from calib.corners import board_object_points  # noqa: E402
from calib.network_calibration import detect_colour_observations  # noqa: E402
from calib.transforms import invert_T, transform_points  # noqa: E402
from kinectnet.network import (PLACEMENT_TILT_DEG, overlap_pairs, read_network_views, render_placements,  # noqa: E402
                               run_network, write_network_capture)
from kinectnet.pair_views import pair_board_poses  # noqa: E402
from scenes.ring_rig import ring_radius_m, ring_rig  # noqa: E402
from scenes.targets import PAPER_BOARD  # noqa: E402


@contextlib.contextmanager
def dense_normal_equations():
    """The solve with its normal equations dense, as before issue 18 (for the ratio column)."""
    saved = board_network._damped_step, board_network._inverse_blocks
    board_network._damped_step, board_network._inverse_blocks = (board_network.dense_step,
                                                                     board_network.dense_inverse_blocks)
    try:
        yield
    finally:
        board_network._damped_step, board_network._inverse_blocks = saved


def synthetic_observations(rig, pairs, per_pair: int, sigma_px: float, seed: int) -> list[BoardObservation]:
    """Each pair's board poses as the capture draws them, the true inner corners projected into
    both sensors' colour cameras with ``sigma_px`` white noise (px)."""
    rng = np.random.default_rng(seed)
    P = board_object_points(PAPER_BOARD.pattern_size, PAPER_BOARD.square_size_m)
    obs = []
    for a, b in pairs:
        for T_world_board in pair_board_poses(rig, a, b, per_pair, rng, tilt_deg=PLACEMENT_TILT_DEG):
            placement = f"{len(obs) // 2:04d}"
            for s in (a, b):
                k = rig.kinect(s)
                uv = k.rgb.project(transform_points(k.T_rgb_ir @ invert_T(rig.T_world_sensor(s)) @ T_world_board, P))
                obs.append(BoardObservation(s, placement, "rgb", uv + rng.normal(scale=sigma_px, size=uv.shape)))
    return obs


def solve_figures(rig, obs, dense: bool, repeat: int) -> dict:
    """The joint solve on ``obs``: median seconds of ``repeat`` runs, the largest position error
    against the rig (mm), and (with ``dense``) the dense solve's median seconds, each dense run
    right after a sparse one (so that load from other work falls on both alike), and how far its
    positions are from the sparse solve's (m)."""
    P = board_object_points(PAPER_BOARD.pattern_size, PAPER_BOARD.square_size_m)
    kin = {s: rig.kinect(s) for s in rig.names}
    t_sparse, t_dense = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        sol = solve_board_network(kin, obs, P, rig.reference)
        t_sparse.append(time.perf_counter() - t0)
        if dense:
            with dense_normal_equations():
                t0 = time.perf_counter()
                ref = solve_board_network(kin, obs, P, rig.reference)
                t_dense.append(time.perf_counter() - t0)
    out = {"solve": statistics.median(t_sparse),
           "err_mm": 1000 * max(np.linalg.norm(sol.T_ref_sensor[s][:3, 3] - rig.T_a_b(rig.reference, s)[:3, 3])
                                for s in rig.names)}
    if dense:
        out["dense"] = statistics.median(t_dense)
        out["dt_m"] = max(np.abs(sol.T_ref_sensor[s][:3, 3] - ref.T_ref_sensor[s][:3, 3]).max() for s in rig.names)
    return out


def rendered_row(n: int, per_pair: int, dense: bool, repeat: int, tmp: Path) -> dict:
    """The demo's network stages on the ring of ``n`` (see the module docstring)."""
    rig = ring_rig(n)
    cap_dir = tmp / f"ring{n}"
    t0 = time.perf_counter()
    pairs = overlap_pairs(rig)
    placements = render_placements(rig, per_pair, 0, pairs=pairs)
    write_network_capture(cap_dir, rig, placements)
    capture = time.perf_counter() - t0
    del placements
    t0 = time.perf_counter()
    views, cap, (pattern, square) = read_network_views(cap_dir)
    run_network(views, {s: cap.rig.kinect(s) for s in cap.rig.names}, cap.rig.reference, pattern, square, cap.rig,
                truth=cap.rig, out=tmp / f"rig{n}.yaml", overwrite=True)
    calibration = time.perf_counter() - t0
    obs = detect_colour_observations(views, pattern)
    del views
    row = {"kind": "rendered", "n": n, "pairs": len(pairs), "placements": len({o.placement for o in obs}),
           "observations": len(obs), "capture": capture, "calibration": calibration,
           **solve_figures(rig, obs, dense, repeat)}
    row["per_sensor"] = (capture + calibration) / n
    return row


def synthetic_row(n: int, per_pair: int, dense: bool, repeat: int) -> dict:
    """The joint solve alone on synthetic corners (see the module docstring)."""
    rig = ring_rig(n)
    pairs = overlap_pairs(rig)
    obs = synthetic_observations(rig, pairs, per_pair, 0.12, seed=n)
    row = {"kind": "synthetic", "n": n, "pairs": len(pairs), "placements": len({o.placement for o in obs}),
           "observations": len(obs), **solve_figures(rig, obs, dense, repeat)}
    row["per_sensor"] = row["solve"] / n
    return row


def _fmt(v, spec):
    width = int(spec.split(".")[0])
    return f"{'—':>{width}}" if v is None else format(v, spec)


def print_table(rows) -> None:
    head = (f"{'row':10} {'sensors':>7} {'pairs':>5} {'placements':>10} {'observations':>12} {'capture s':>9} "
            f"{'calibration s':>13} {'solve s':>8} {'per sensor s':>12} {'err mm':>7} {'dense s':>8} "
            f"{'dense/sparse':>12} {'max |Δt| m':>10}")
    print(head)
    print("-" * len(head))
    for r in rows:
        ratio = r["dense"] / r["solve"] if "dense" in r else None
        print(f"{r['kind']:10} {r['n']:7d} {r['pairs']:5d} {r['placements']:10d} {r['observations']:12d} "
              f"{_fmt(r.get('capture'), '9.1f')} {_fmt(r.get('calibration'), '13.1f')} {r['solve']:8.2f} "
              f"{r['per_sensor']:12.2f} {r['err_mm']:7.2f} {_fmt(r.get('dense'), '8.2f')} {_fmt(ratio, '12.1f')} "
              f"{_fmt(r.get('dt_m'), '10.1e')}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[6, 12, 24], help="ring sizes (sensors)")
    ap.add_argument("--per-pair", type=int, default=3, help="rendered placements per pair (demo --quick's)")
    ap.add_argument("--solve-per-pair", type=int, default=16, help="synthetic placements per pair (solve only)")
    ap.add_argument("--repeat", type=int, default=3, help="joint solves per row (median)")
    ap.add_argument("--synthetic-only", action="store_true", help="skip the rendered rows")
    ap.add_argument("--no-dense", action="store_true", help="skip the dense solves (the ratio column)")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    load0 = os.getloadavg()
    rows = []
    with tempfile.TemporaryDirectory(prefix="kinectnet-bench-scale-") as tmp:
        for n in args.sizes:
            print(f"ring of {n} (radius {ring_radius_m(n):.3f} m): synthetic solve …", file=sys.stderr, flush=True)
            rows.append(synthetic_row(n, args.solve_per_pair, not args.no_dense, args.repeat))
            if not args.synthetic_only:
                print(f"ring of {n}: render and calibrate, {args.per_pair} per pair …", file=sys.stderr, flush=True)
                rows.append(rendered_row(n, args.per_pair, not args.no_dense, args.repeat, Path(tmp)))
    load1 = os.getloadavg()
    print(f"network calibration of the ring rig by size: rendered {args.per_pair}, synthetic {args.solve_per_pair} "
          f"placements per pair ({os.cpu_count()} CPU cores, OPENBLAS_NUM_THREADS "
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}; load average {load0[0]:.1f} before, "
          f"{load1[0]:.1f} after; {time.perf_counter() - t_start:.0f} s in all)")
    print_table(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
