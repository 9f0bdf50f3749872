"""How far results move when the numerical libraries run other code for another CPU.

Each row runs in a process of its own with one library given other code than the pinned one
(``calib.cpu_dispatch``) — the code another machine of the project's kind would run — and
compares with the pinned row: the fixed scene's fingerprint (``sim.numerics_fingerprint``:
pixels and corners) and two figures the suite asserts against bounds, the empty bay's floor tilt
(3 depth frames per sensor, tests/fusion/test_floor_file.py's seeds) and the car's height
measured from it (tests/fusion_scans.py's scan). The rows:

* ``pinned``: what every machine with AVX2 runs (the default);
* ``native``: ``KINECTNET_CPU_DISPATCH=native``, every library's own choice for this CPU;
* ``drjit 16-wide``: Dr.Jit's kernels compiled 16 wide (an AVX-512 machine's width; this CPU
  runs them as two AVX2 halves, so the AVX-512 instructions themselves are not exercised);
* ``numpy AVX2 off``, ``OpenBLAS Sandy Bridge``, ``OpenCV AVX2 off``: the other libraries' other
  kernels that this CPU can run.

    .venv/bin/python bench/bench_numerics.py              # every row (≈ 40 s each)
    .venv/bin/python bench/bench_numerics.py --fingerprint-only
    .venv/bin/python bench/bench_numerics.py --write-fingerprint   # tests/data/numerics_fingerprint_<CPU model>.json

docs/numerics.md has the table of the development machine.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

_AVX2 = ("+avx,+avx2,+bmi,+bmi2,+cx16,+f16c,+fma,+fxsr,+lzcnt,+mmx,+movbe,+popcnt,+sahf,+sse,+sse2,+sse3,+sse4.1,"
         "+sse4.2,+ssse3,+xsave")
VARIANTS = (
    ("pinned", {}),
    ("native", {"KINECTNET_CPU_DISPATCH": "native"}),
    ("drjit 16-wide", {"KINECTNET_DRJIT_TARGET": f"haswell;{_AVX2};16"}),
    ("numpy AVX2 off", {"NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"}),
    ("OpenBLAS Sandy Bridge", {"OPENBLAS_CORETYPE": "Sandybridge"}),
    ("OpenCV AVX2 off", {"OPENCV_CPU_DISABLE": "AVX2,FMA3"}),
)


def measure(figures: bool) -> dict:
    """This process's fingerprint and (with ``figures``) the floor's tilt and the car's height."""
    import numpy as np

    from sim.numerics_fingerprint import fingerprint
    out = {"fingerprint": fingerprint()}
    if figures:
        from calib.transforms import invert_T
        from fusion.cloud import fuse_frames
        from fusion.floor_file import calibrate_floor
        from fusion.measure import measure_vehicle
        from scenes.paper_rig import paper_rig
        from scenes.vehicles import CAR, scan_scene, vehicle_truth
        from sim.renderer import KinectRenderer
        rig = paper_rig()
        rend = {s: KinectRenderer(rig.kinect(s), name=s) for s in rig.names}
        bay = scan_scene([])
        frames = {s: [rend[s].render(bay, rig.T_world_sensor(s), ("depth",), seed=1000 + 10 * k + i).raw_depth
                      for k in range(3)] for i, s in enumerate(rig.names)}
        fc = calibrate_floor(frames, rig)
        up = invert_T(rig.T_world_ref)[:3, :3] @ [0.0, 0.0, 1.0]
        out["floor_tilt_deg"] = float(np.degrees(np.arccos(np.clip(fc.plane.normal @ up, -1, 1))))
        scene = scan_scene(CAR)
        scan = {s: rend[s].render(scene, rig.T_world_sensor(s), ("depth", "rgb"), seed=i) for i,
                s in enumerate(rig.names)}
        m = measure_vehicle(fuse_frames(scan, rig), floor=fc.plane)
        out["car_height_mm"] = float(m.height_mm)
        out["car_height_truth_mm"] = float(vehicle_truth(CAR).height_mm)
    return out


def _run(env_extra: dict, figures: bool) -> tuple[dict, float]:
    env = dict(os.environ, **env_extra)
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, __file__, "--child"] + ([] if figures else ["--fingerprint-only"]),
                       env=env, capture_output=True, text=True, cwd=ROOT)
    if p.returncode != 0:
        raise SystemExit(f"row failed ({env_extra}):\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1]), time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fingerprint-only", action="store_true", help="only the fixed scene, no floor and car")
    ap.add_argument("--write-fingerprint", type=Path, metavar="FILE", nargs="?", const=Path(),
                    help="write this machine's pinned fingerprint to FILE and stop (default: tests/data/"
                         "numerics_fingerprint_<this CPU's model>.json, which the fingerprint test reads)")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.write_fingerprint is not None:
        from sim.numerics_fingerprint import fingerprint, stored_fingerprint_file
        fp = fingerprint()
        if a.write_fingerprint == Path():
            a.write_fingerprint = stored_fingerprint_file(ROOT / "tests" / "data")
        if not fp["numerics"]["drjit"].get("state", "").startswith("pinned"):
            raise SystemExit(f"the numerics are not pinned here ({fp['numerics']}): no fingerprint to store")
        a.write_fingerprint.write_text(json.dumps(fp, indent=1) + "\n", encoding="utf-8")
        print(f"wrote {a.write_fingerprint}")
        return 0
    if a.child:
        print(json.dumps(measure(not a.fingerprint_only)))
        return 0
    from sim.numerics_fingerprint import compare
    rows = []
    for name, env in VARIANTS:
        res, dt = _run(env, not a.fingerprint_only)
        rows.append((name, res, dt))
        print(f"  {name}: {dt:.0f} s", file=sys.stderr, flush=True)
    base = rows[0][1]
    fp0 = base["fingerprint"]
    print(f"{'row':24} {'Dr.Jit target':22} {'images that differ from pinned':44} {'floor tilt °':>13} "
          f"{'car height mm':>14}")
    for name, res, _ in rows:
        fp = res["fingerprint"]
        t = fp["numerics"]["drjit"]
        diff = [k for k, v in fp["digests"].items() if v != fp0["digests"][k]]
        moved = compare(fp, fp0)
        corner = [m for m in moved if "corners" in m]
        what = ", ".join(diff) if diff else "none (bit for bit)"
        if corner:
            what += "; " + "; ".join(c.split(":")[0] + " moved" for c in corner)
        tilt = f"{res['floor_tilt_deg']:.4f}" if "floor_tilt_deg" in res else "—"
        h = f"{res['car_height_mm']:.2f}" if "car_height_mm" in res else "—"
        print(f"{name:24} {t['cpu'] + ' × ' + str(t['width']):22} {what[:44]:44} {tilt:>13} {h:>14}")
    if "floor_tilt_deg" in base:
        print(f"\ncar height truth {base['car_height_truth_mm']:.0f} mm; pinned row: floor tilt "
              f"{base['floor_tilt_deg']:.4f}°, "
              f"height {base['car_height_mm']:.2f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
