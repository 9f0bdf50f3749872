"""How long the paper's whole experiment takes (``make demo`` and ``kinectnet demo --quick``).

    .venv/bin/python bench/bench_demo.py              # --quick, then the full run
    .venv/bin/python bench/bench_demo.py --only quick

Runs :func:`kinectnet.experiment.run_experiment` in this process into temporary folders (the
same code ``kinectnet demo`` runs, without the progress bars) and prints each stage's wall time
(as ``stages.json`` records it), the total, and the full run's time as a multiple of the quick
run's (both measured here, in the same process, on the same machine). Beside each figure: the
previous one (:data:`PREVIOUS`, with the commit and the machine it was measured on) and the ratio
new / previous — figures from another time on a machine others may share, so a guide, not a
measurement; rerun the previous commit in the same session to compare. And the machine's speed
at the time, before and after each run: the bare Open3D ray cast of ``bench/bench_render.py``'s
scene (:func:`bench_render.reference_cast_ms`; on the machine of :data:`PREVIOUS_AT` 8.5 ms at
its quickest moments, 12–15 ms at slow ones), and each run's total in those casts — a figure
that moves less with the machine than the seconds do. Nothing is asserted.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_render import reference_cast_ms  # noqa: E402
from calib.corners import forget_board_searches  # noqa: E402
from calib.yaml_checks import forget_written_documents  # noqa: E402
from kinectnet.experiment import FULL, QUICK, STAGES_FILE, run_experiment  # noqa: E402

#: Where the previous figures come from.
PREVIOUS_AT = ("commit 270bfd2 (before issue 18's seventh pass), AMD Zen 5, 2 cores (a shared machine), 2026-12-24, "
               "at the machine's quick hour (its slow hours ran the same code 1.5 x longer)")
#: The previous figures, wall seconds per stage (``stages.json``) and in all; ``scans + fusion``: the
#: ``scan_<vehicle>`` and ``fusion_<vehicle>`` stages together. One ``run_experiment`` each, right
#: before this pass's own in the same hour (docs/speed.md, seventh pass); issue 18's first baseline,
#: 336b68c: quick 61.3 s, full 181.3 s on the same kind of machine; ad679f1 (before its fourth
#: pass): quick 40.0 s, full 118.8 s.
PREVIOUS = {
    "quick": {"internal_capture": 6.20, "internal_calibration": 1.47, "network_capture": 6.16,
              "network_calibration": 2.16, "floor": 1.54, "scan_car": 4.08, "fusion_car": 5.36, "scan_van": 4.65,
              "fusion_van": 4.93, "scans + fusion": 19.02, "total": 37.9},
    "full": {"internal_capture": 31.07, "internal_calibration": 16.24, "network_capture": 29.36,
             "network_calibration": 7.15, "floor": 3.89, "scan_car": 4.29, "fusion_car": 5.30, "scan_van": 4.55,
             "fusion_van": 5.32, "scans + fusion": 19.46, "total": 108.9},
}


def timed(settings, label: str) -> dict:
    # searches kept from the run before (same seed: it may have rendered some of the same images) would flatter this one
    forget_board_searches()
    forget_written_documents()      # and the capture indexes it wrote (their text would be the same)
    with tempfile.TemporaryDirectory(prefix=f"kinectnet-bench-{label}-") as d:
        t0 = time.perf_counter()
        res = run_experiment(Path(d) / "run", settings=settings)
        total = time.perf_counter() - t0
        # the seconds the run's stages.json records (the report stage's too)
        book = json.loads((res.out / STAGES_FILE).read_text(encoding="utf-8"))
        return {"total": total, "stages": {k: v["seconds"] for k, v in book["done"].items()}}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", choices=("quick", "full"), help="time only one of the two runs")
    args = p.parse_args(argv)
    runs = {}
    for label, settings in (("quick", QUICK), ("full", FULL)):
        if args.only and args.only != label:
            continue
        print(f"running the {label} experiment …", file=sys.stderr, flush=True)
        before = reference_cast_ms()
        runs[label] = timed(settings, label)
        runs[label]["cast_ms"] = (before, reference_cast_ms())
    stages = list(dict.fromkeys(s for r in runs.values() for s in r["stages"]))
    for r in runs.values():
        r["stages"]["scans + fusion"] = sum(v for k, v in r["stages"].items() if k.startswith(("scan_", "fusion_")))
        r["stages"]["total"] = r["total"]
    rows = stages + ["scans + fusion", "total"]
    print(f"kinectnet demo, wall seconds per stage ({os.cpu_count()} CPU cores); before: {PREVIOUS_AT}")
    head = f"{'stage':24}" + "".join(f"{k + ' now':>12}{'before':>9}{'ratio':>7}" for k in runs)
    print(head)
    print("-" * len(head))
    for s in rows:
        line = f"{'total (run_experiment)' if s == 'total' else s:24}"
        for label, r in runs.items():
            now, before = r["stages"].get(s, float("nan")), PREVIOUS[label].get(s)
            line += f"{now:12.1f}" + (f"{before:9.1f}{now / before:7.2f}" if before else f"{'—':>9}{'':7}")
        print(line)
    if len(runs) == 2:
        print(f"full / quick: {runs['full']['total'] / runs['quick']['total']:.1f}×")
    for label, r in runs.items():
        a, b = r["cast_ms"]
        casts = f"{1e3 * r['total'] / ((a + b) / 2):,.0f}".replace(",", " ")
        print(f"the machine's speed, {label} run: the reference cast {a:.1f} ms before, {b:.1f} ms after; the run "
              f"{r['total']:.1f} s = {casts} casts")
    return 0


if __name__ == "__main__":
    sys.exit(main())
