"""Benchmark (not a test): candidate layouts evaluated per second by the layout search (issue 7),
in this process and on local Dask clusters, on the same candidates.

The candidates are one search generation's worth, drawn once (``planner.search``'s first
generation for the car, 5 sensors, the paper's constraints; ``--candidates`` of them). Each
evaluator evaluates all of them, after an untimed warm-up round (a Dask worker builds the
vehicle's samples and its Mitsuba scene, and Dr.Jit compiles its kernels, on first use); the
figure is the median of ``--repeat`` rounds, wall clock. The local clusters are started here
(workers × 1 thread each); their start-up time is printed apart. Rows also check that every
evaluator returns the very same results as the serial one.

The last line says which evaluator ``kinectnet plan search`` picks on this machine without
``--workers`` / ``--serial`` (serial on ≤ ``kinectnet.plan_cli.SERIAL_CORES`` cores) and whether
the table agrees.

Run: ``python bench/bench_plan.py [--candidates 48] [--repeat 3] [--workers 1 2]``.
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from planner.search import Candidate, SearchConstraints, SearchProblem, first_generation


def candidates(problem: SearchProblem, n: int, seed: int = 0) -> list[Candidate]:
    """``n`` candidates drawn as the search's first generation draws them."""
    genes = first_generation(problem, n, np.random.default_rng(seed))
    return [Candidate(i, tuple(tuple(float(v) for v in row) for row in g)) for i, g in enumerate(genes)]


def timed(evaluate, cands, repeat: int):
    evaluate(cands[:4])                                  # warm-up: geometry, Mitsuba, kernels
    times, results = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        results = evaluate(cands)
        times.append(time.perf_counter() - t)
    return statistics.median(times), results


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--candidates", type=int, default=48)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    a = ap.parse_args(argv)
    from planner.search import serial_evaluator
    from planner.dask_search import dask_evaluator, local_client
    problem = SearchProblem("car", SearchConstraints(5))
    cands = candidates(problem, a.candidates)
    rows = []
    t_serial, ref = timed(serial_evaluator(problem), cands, a.repeat)
    rows.append(("serial (this process)", "", t_serial, True))
    for w in a.workers:
        t0 = time.perf_counter()
        client = local_client(w)
        start = time.perf_counter() - t0
        try:
            t, res = timed(dask_evaluator(client, problem), cands, a.repeat)
        finally:
            client.close()
            client.cluster.close()
        rows.append((f"local Dask cluster, {w} worker{'s' if w > 1 else ''}", f"{start:.1f} s", t, res == ref))
    print(f"{a.candidates} candidate layouts (car, 5 sensors, {problem.spacing_m * 100:.0f} cm samples: "
          f"{len(problem.geometry())} points), median of {a.repeat} rounds\n")
    print("| evaluator | cluster start | s per round | layouts / s | vs serial | same results |")
    print("|---|---|---|---|---|---|")
    for name, start, t, same in rows:
        print(f"| {name} | {start or '–'} | {t:.2f} | {a.candidates / t:.1f} | {t_serial / t:.2f}× | {same} |")
    from kinectnet.plan_cli import DEFAULT_WORKERS, SERIAL_CORES, _cores
    picked = "serial" if _cores() <= SERIAL_CORES else f"a local Dask cluster of {DEFAULT_WORKERS} workers"
    fastest = min(rows, key=lambda r: r[2])[0]
    print(f"\n`kinectnet plan search` picks on these {_cores()} cores: {picked}; fastest here: {fastest}")


if __name__ == "__main__":
    main()
