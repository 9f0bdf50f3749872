"""The technician's commands (docs/hardware.md) timed on the simulated USB rig: the paper's five
sensors through the PyUSB driver and emulated Kinects on the wall clock, the demo's quick
settings (16 views per sensor, 3 placements per pair, 3 floor frames, 30 pose draws), or the
suite's smallest (``--small``). Prints each command's seconds and the measured car with its 1σ.

    .venv/bin/python bench/bench_technician.py [--small] [--out DIR]

The commands are the test's (tests/kinectnet/test_technician_path.py: read from the
documentation's block, in its order), so what is timed is what is documented.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kinectnet.cli import main  # noqa: E402
from tests.kinectnet.test_technician_path import (QUICK_COUNTS, SMALL_COUNTS, documented_commands,  # noqa: E402
                                                  simulated)


def run(root: Path, counts: dict, seed: int = 0) -> list[tuple[str, float]]:
    seconds = []
    for argv in documented_commands():
        cmd = simulated(argv, root, counts, seed)
        t = time.perf_counter()
        if main(cmd) != 0:
            raise SystemExit(f"failed: kinectnet {' '.join(cmd)}")
        seconds.append((" ".join(cmd[:2]) if cmd[0] != "fuse" else "fuse", time.perf_counter() - t))
    return seconds


def main_bench() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--small", action="store_true", help="the suite's counts instead of the demo's quick ones")
    ap.add_argument("--out", help="keep the run here (default: a temporary folder)")
    ap.add_argument("--seed", type=int, default=0, help="seeds the simulated captures (default: 0)")
    a = ap.parse_args()
    counts = SMALL_COUNTS if a.small else QUICK_COUNTS
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(a.out) if a.out else Path(tmp)
        seconds = run(root, counts, a.seed)
        doc = json.loads((root / "result" / "measurement.json").read_text())
    print(f"\nsimulated USB rig (wall clock), counts {counts}, seed {a.seed}")
    print(f"{'command':<20} {'seconds':>8}")
    for name, s in seconds:
        print(f"{name:<20} {s:8.1f}")
    print(f"{'all':<20} {sum(s for _, s in seconds):8.1f}\n")
    print(f"{'':<10} {'measured mm':>12} {'±1σ mm':>8} {'truth mm':>9} {'error %':>8}")
    for q, d in doc["dimensions"].items():
        print(f"{q:<10} {d['mm']:12.1f} {d['sigma_mm']:8.1f} {d['truth_mm']:9.1f} {d['error_pct']:8.2f}")


if __name__ == "__main__":
    main_bench()
