"""Benchmark (not a test): the paper's rig calibrated from the planner's board placements against
random ones (issue 19 item 1).

For each seed:

1. ``kinectnet plan --rig paper --vehicle car --no-predict --out PLAN`` (once): the recommended
   placements per calibrated pair (``plan.json``'s ``board_placements``, planner/placements.py);
2. ``kinectnet capture network --rig paper --simulate --seed S --placements PLAN --per-pair 16``:
   the simulated operator holds the board where the plan says (``planned``);
3. ``kinectnet capture network --rig paper --simulate --seed S --per-pair 16``: the board where the
   simulated operator draws it at random in each overlap (``random``, what the capture does
   without a plan);
4. for n in ``--counts`` (random; default 4 6 8 12 16) and ``--planned-counts`` (default 4 6 8,
   and 16: all the plan's, 10–13 per pair): the first n placements of each pair of each capture,
   calibrated as ``kinectnet calibrate network`` does (:func:`kinectnet.network.run_network` on the
   capture's views, the true internal models; the paper's method not run: ``--paper-tries 0``),
   and each pair's exact-method pose (T_a_b) compared with the truth.

Printed: per seed, method and count, each pair's error (mm, degrees) and whether every pair meets
issue 4's per-pair bound (3 mm and 0.1°; tests/kinectnet/test_network.py); then per method and
count how many seeds met it. Wall clock is printed, not compared.

Run: ``python bench/bench_placements.py [--seeds 0 1 2] [--counts 4 6 8 12 16] [--work DIR]`` (a seed: ≈ 7 min
on 2 cores; captures in ``--work`` are reused).
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from calib.transforms import pose_error
from kinectnet.cli import main
from kinectnet.network import read_network_views, run_network
from planner.placements import PAIR_BOUND_DEG as PAIR_DEG
from planner.placements import PAIR_BOUND_MM as PAIR_MM


def _by_pair(views) -> dict:
    """pair (sorted) → placement ids in capture order."""
    sensors: dict[str, set] = {}
    for v in views:
        sensors.setdefault(v.placement, set()).add(v.sensor)
    out: dict = {}
    for pid in sorted(sensors):
        out.setdefault(tuple(sorted(sensors[pid])), []).append(pid)
    return out


def _calibrate(capture: Path, n: int) -> dict:
    """Per pair (a, b) of the calibration: (error mm, error degrees, placements used)."""
    views, cap, (pattern, square) = read_network_views(capture)
    rig = cap.rig
    keep = {pid for pids in _by_pair(views).values() for pid in pids[:n]}
    sub = [v for v in views if v.placement in keep]
    run = run_network(sub, {s: rig.kinect(s) for s in rig.names}, rig.reference, pattern, square, rig,
                      truth=rig, paper_max_tried=0)
    cal = run.calibration
    out = {}
    for (a, b), pp in cal.pairs.items():
        dt, dr = pose_error(pp.T_a_b, rig.T_a_b(a, b))
        out[tuple(sorted((a, b)))] = (1e3 * dt, dr, len(cal.pair_placements[(a, b)]))
    return out


def _capture(out: Path, seed: int, per_pair: int, plan: Path | None) -> float:
    t0 = time.perf_counter()
    args = ["capture", "network", "--rig", "paper", "--simulate", "--seed", str(seed), "--per-pair", str(per_pair),
            "--out", str(out)]
    if plan is not None:
        args += ["--placements", str(plan)]
    rc = main(args)
    if rc != 0:
        raise SystemExit(f"capture failed ({rc}): {' '.join(args)}")
    return time.perf_counter() - t0


def main_bench(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--counts", type=int, nargs="+", default=[4, 6, 8, 12, 16], help="random placements per pair")
    ap.add_argument("--planned-counts", type=int, nargs="+", default=[4, 6, 8, 16],
                    help="planned placements per pair (at most the plan's own count, 10–13 on the paper rig)")
    ap.add_argument("--work", type=Path, default=None, help="keep the plan and the captures here")
    a = ap.parse_args(argv)
    work = a.work or Path(tempfile.mkdtemp(prefix="bench_placements_"))
    work.mkdir(parents=True, exist_ok=True)
    plan = work / "plan"
    if not (plan / "plan.json").is_file():
        import contextlib
        import io
        with contextlib.redirect_stdout(io.StringIO()):          # the report: in PLAN/report.md
            # exit 1 is the verdict "misses a constraint" (the paper's end sensors see beyond 3 m):
            # the plan is written all the same
            main(["plan", "--rig", "paper", "--vehicle", "car", "--no-predict", "--out", str(plan)])
        if not (plan / "plan.json").is_file():
            raise SystemExit(f"kinectnet plan wrote no {plan / 'plan.json'}")
    top = max(a.counts)
    rows, met = [], {}
    for seed in a.seeds:
        for method, src in (("planned", plan), ("random", None)):
            cap = work / f"{method}_seed{seed}"
            took = _capture(cap, seed, top, src) if not (cap / "frames.yaml").is_file() else float("nan")
            for n in (a.planned_counts if method == "planned" else a.counts):
                t0 = time.perf_counter()
                errs = _calibrate(cap, n)
                ok = all(mm <= PAIR_MM and deg <= PAIR_DEG for mm, deg, _ in errs.values())
                met.setdefault((method, n), []).append(ok)
                worst = max(errs.values(), key=lambda e: e[0])
                rows.append((seed, method, n, errs, ok, worst, took, time.perf_counter() - t0))
                print(f"seed {seed} {method:7} n={n:2d}: " + ", ".join(
                    f"({p[0]}, {p[1]}) [{k}] {mm:.2f} mm {deg:.3f}°" for p, (mm, deg, k) in sorted(errs.items()))
                    + f"  -> {'meets' if ok else 'misses'} 3 mm / 0.1°  (capture {took:.0f} s, calibration "
                      f"{rows[-1][-1]:.0f} s)", flush=True)
    print()
    print(f"| placements | per pair | seeds meeting {PAIR_MM:g} mm / {PAIR_DEG:g}° on every pair | worst pair, each "
          f"seed (mm) |")
    print("|---|---|---|---|")
    for method, counts in (("planned", a.planned_counts), ("random", a.counts)):
        for n in counts:
            mine = [r for r in rows if r[1] == method and r[2] == n]
            used = sorted({k for r in mine for _, _, k in r[3].values()})
            oks = met.get((method, n), [])
            per = f"{used[0]}" if len(used) == 1 else f"{used[0]}–{used[-1]}"
            print(f"| {method} | {per} | {sum(oks)} of {len(oks)} | "
                  + ", ".join(f"{r[5][0]:.2f}" for r in mine) + " |")
    print(f"\nwork folder: {work}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main_bench())
