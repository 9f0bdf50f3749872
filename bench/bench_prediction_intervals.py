"""The planner's predicted errors against the full simulation, over many layouts and both vehicles:
the data its intervals are calibrated on (planner.prediction.INTERVAL_TAU_MM) and the coverage
they reach on layouts not used to calibrate them.

For each layout × vehicle: the light prediction (``planner.prediction.predict_errors`` with the
true poses, as the full simulation has them: ``link_sigma=None``) and ``--confirm``'s full
simulation (``planner.dask_search.confirm_layout``: dot pattern, correlation, fusion and
measurement) for a few seeds. Layouts: the paper's, the paper's moved at random, and random
layouts of the search's first generation, each linking every sensor to the reference (``_layouts``).

    .venv/bin/python bench/bench_prediction_intervals.py --collect OUT.json [--layouts 12] [--seeds 2]
    .venv/bin/python bench/bench_prediction_intervals.py --fit OUT.json       # b, τ per quantity, coverage
    .venv/bin/python bench/bench_prediction_intervals.py --fit tests/data/prediction_vs_full.json

Fit (``planner.prediction.fit_interval``): the outcome y of a full simulation against the
prediction's mean m and spread s (over its trials): y ∈ m + b ± z·√(s² + τ²), z = 1.2816 (a
two-sided 80 % normal interval), b the median of y − m, τ the smallest that holds 85 % of the
outcomes fitted on; the held-out coverage leaves each layout × vehicle case out in turn, fits on
the others and counts the case's own outcomes (``leave_one_layout_out``).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

QUANTITIES = ("height", "length", "wheelbase")


def _layouts(vehicle: str, vg, n: int, rng: np.random.Generator):
    """The paper's layout, then layouts that link every sensor to the reference: half the paper's
    moved (each sensor up to 0.4 m along the floor, 0.8–1.5 m high, yaw ±12°, pitch ±8°), half
    random ones of the search's first generation (7 sensors, heights 0.8–1.6 m, pitch ±10°, the
    −y side of the bay; a quarter of those link every sensor)."""
    from planner.analysis import analyse_layout
    from planner.search import SearchConstraints, SearchProblem, first_generation, mounts_on_contour
    from scenes.layout_file import SensorMount, rig_from_mounts
    from scenes.paper_rig import LAYOUT
    from scenes.rigs import get_rig
    out = [("paper", get_rig("paper"))]
    problem = SearchProblem(vehicle, SearchConstraints(7, (0.8, 1.6), (-10.0, 10.0)))
    tries = 0
    while len(out) < n and tries < 40 * n:
        tries += 1
        if len(out) % 2:
            mounts = [SensorMount(k, (x + rng.uniform(-0.4, 0.4), y + rng.uniform(-0.4, 0.4),
                                      rng.uniform(0.8, 1.5)), yaw + rng.uniform(-12, 12), rng.uniform(-8, 8))
                      for k, ((x, y), yaw) in LAYOUT.items()]
            kind, ref = "moved", "K1"
        else:
            mounts = mounts_on_contour(problem.geometry(), first_generation(problem, 2, rng)[1])
            kind, ref = "random", mounts[len(mounts) // 2].name
        rig = rig_from_mounts(mounts, ref, name=f"{kind}-{len(out)}")
        try:
            an = analyse_layout(rig, vg, interference=False)
        except Exception:              # a sensor inside the vehicle or below the floor: not a layout
            continue
        if not an.unlinked:
            out.append((rig.name, rig))
    return out


def collect(path: Path, n_layouts: int, seeds: int, trials: int) -> None:
    from planner.analysis import analyse_layout, vehicle_geometry
    from planner.dask_search import confirm_layout
    from planner.prediction import predict_errors
    rows = json.loads(path.read_text()) if path.exists() else []
    done = {(r["vehicle"], r["layout"]) for r in rows}
    rng = np.random.default_rng(20261224)
    for vehicle in ("car", "van"):
        vg = vehicle_geometry(vehicle)
        for name, rig in _layouts(vehicle, vg, n_layouts, rng):
            if (vehicle, name) in done:
                continue
            t0 = time.perf_counter()
            an = analyse_layout(rig, vg, interference=False)
            p = predict_errors(an, trials=trials, link_sigma=None, seed=1)
            full = [confirm_layout(rig, vg, seed=100 + s).errors_mm for s in range(seeds)]
            rows.append({"vehicle": vehicle, "layout": name, "sensors": len(rig.names),
                         "measurement_problems": list(an.measurement_problems),
                         "predicted": {q.name: {"mean_mm": q.mean_mm, "sd_mm": q.sd_mm, "failed": q.failed,
                                                "trials": trials} for q in p.quantities.values()},
                         "full_mm": {q: [f[q] for f in full] for q in QUANTITIES}})
            path.write_text(json.dumps(rows, indent=1))
            print(f"{vehicle} {name}: {time.perf_counter() - t0:.0f} s", file=sys.stderr)


def fit(path: Path) -> None:
    from planner.prediction import (INTERVAL_FIT_SHARE, fit_interval, interval_coverage, interval_outcomes,
                                    leave_one_layout_out)
    rows = json.loads(path.read_text())
    rows = rows["cases"] if isinstance(rows, dict) else rows      # tests/data/prediction_vs_full.json's form
    print(f"{len(rows)} layout × vehicle cases ({sum(r['vehicle'] == 'car' for r in rows)} car, "
          f"{sum(r['vehicle'] == 'van' for r in rows)} van); fitted at {100 * INTERVAL_FIT_SHARE:.0f} %")
    print("| quantity | cases | outcomes | b (mm) | τ (mm) | held out (leave one layout out) | "
          "the light simulation's own mean ± 1.28 sd | median |full − light| (mm) |")
    print("|---|---|---|---|---|---|---|---|")
    for q in QUANTITIES:
        d = interval_outcomes(rows, q)
        if not len(d):
            print(f"| {q} | 0 | 0 | | | | | |")
            continue
        b, tau = fit_interval(d[:, 1], d[:, 2], d[:, 3])
        held, n = leave_one_layout_out(rows, q)
        own = interval_coverage(d[:, 1], d[:, 2], d[:, 3], 0.0, 0.0)     # the trials' own spread alone
        print(f"| {q} | {len(np.unique(d[:, 0]))} | {n} | {b:+.2f} | {tau:.2f} | {100 * held:.0f} % | "
              f"{100 * own:.0f} % | {np.median(np.abs(d[:, 3] - d[:, 1])):.2f} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--collect", type=Path)
    ap.add_argument("--fit", type=Path)
    ap.add_argument("--layouts", type=int, default=12, help="per vehicle, the paper's included")
    ap.add_argument("--seeds", type=int, default=2, help="full simulations per layout")
    ap.add_argument("--trials", type=int, default=6, help="the prediction's noise draws")
    a = ap.parse_args(argv)
    if a.collect:
        collect(a.collect, a.layouts, a.seeds, a.trials)
    if a.fit or a.collect:
        fit(a.fit or a.collect)
    return 0


if __name__ == "__main__":
    sys.exit(main())
