"""How long the paper's whole experiment takes (``make demo`` and ``kinectnet demo --quick``).

    .venv/bin/python bench/bench_demo.py              # --quick, then the full run
    .venv/bin/python bench/bench_demo.py --only quick

Runs :func:`kinectnet.experiment.run_experiment` in this process into temporary folders (the
same code ``kinectnet demo`` runs, without the progress bars) and prints each stage's wall time,
the total, and the full run's time as a multiple of the quick run's (both measured here, in the
same process, on the same machine). Nothing is asserted.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kinectnet.experiment import FULL, QUICK, run_experiment  # noqa: E402


def timed(settings, label: str) -> dict:
    with tempfile.TemporaryDirectory(prefix=f"kinectnet-bench-{label}-") as d:
        t0 = time.perf_counter()
        res = run_experiment(Path(d) / "run", settings=settings)
        total = time.perf_counter() - t0
        return {"total": total, "stages": dict(res.results["stage_seconds"])}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", choices=("quick", "full"), help="time only one of the two runs")
    args = p.parse_args(argv)
    runs = {}
    for label, settings in (("quick", QUICK), ("full", FULL)):
        if args.only and args.only != label:
            continue
        print(f"running the {label} experiment …", file=sys.stderr, flush=True)
        runs[label] = timed(settings, label)
    stages = list(dict.fromkeys(s for r in runs.values() for s in r["stages"]))
    print(f"kinectnet demo, wall seconds per stage ({os.cpu_count()} CPU cores)")
    head = f"{'stage':24}" + "".join(f"{k:>10}" for k in runs)
    print(head)
    print("-" * len(head))
    for s in stages:
        print(f"{s:24}" + "".join(f"{r['stages'].get(s, float('nan')):10.1f}" for r in runs.values()))
    print(f"{'total (run_experiment)':24}" + "".join(f"{r['total']:10.1f}" for r in runs.values()))
    if len(runs) == 2:
        print(f"full / quick: {runs['full']['total'] / runs['quick']['total']:.1f}×")
    return 0


if __name__ == "__main__":
    sys.exit(main())
