"""Each Kinect's depth calibrated from board views (calib.depth_calibration), on a real set.

    python bench/bench_depth_calibration.py [--real DIR] [--bootstrap 50]

On the real subset (``bench/fetch_real_kinect.py``; DIR defaults to ``$KINECTNET_REAL_KINECT_DIR``):
the board's pose in the depth camera from its colour corners (the published colour intrinsics and
dR, dt), the board interior's raw disparity, and

1. the fit on all views — the depth model alone and with the disparity distortion — against the
   published ``dc`` (fitted by Herrera et al. jointly with a per-pixel distortion map), and the
   two models' z compared where they are comparable: at the image centre over the working range;
2. the board-plane error (median |z − board plane| per distance band, ``kinectnet.fidelity``)
   with libfreenect's nominal model, the published model without and with its distortion map,
   and this fit — each view's figure from a fit that left that view out (leave-one-out), so the
   figure is not the fit's own residual.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from calib.depth_calibration import calibrate_depth, observation_from_view  # noqa: E402
from hardware.herrera_set import read_herrera_set  # noqa: E402
from calib.kinect import DepthModel  # noqa: E402
from kinectnet.fidelity import (BoardDepthView, band_table, format_table, interior_rect, view_figures,  # noqa: E402
                                views_from_herrera_set)

#: libfreenect's nominal depth model, 1/z = dc0 + dc1·d (its raw_to_mm: 1 / (−0.0030711·d + 3.3309)).
LIBFREENECT_DC = (3.3309495161, -0.0030711016)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--real", type=Path, default=os.environ.get("KINECTNET_REAL_KINECT_DIR"),
                    help="the real subset (default: $KINECTNET_REAL_KINECT_DIR)")
    ap.add_argument("--bootstrap", type=int, default=50, help="view resamplings for the fit's σ (default: 50)")
    ap.add_argument("--degree", type=int, default=3, help="degree of the distortion polynomial (default: 3)")
    args = ap.parse_args(argv)
    if args.real is None:
        ap.error("no real subset: pass --real DIR or set KINECTNET_REAL_KINECT_DIR (bench/fetch_real_kinect.py)")
    hs = read_herrera_set(args.real)
    cal = hs.calibration
    views, skipped = views_from_herrera_set(hs)
    for s in skipped:
        print(f"skipped {s.name}: {s.reason}", file=sys.stderr)
    raws = {v.name: hs.view(v.name.split(":", 1)[1]).raw() for v in views}
    obs = [observation_from_view(v.name, raws[v.name], cal.depth_camera, v.T_cam_board, interior_rect(v.pattern_rect_m))
           for v in views]
    pub = np.asarray(cal.dc, dtype=np.float64)
    print(f"{len(views)} views, {', '.join(f'{o.distance_m:.2f}' for o in obs)} m; published dc = "
          f"({pub[0]:.5f}, {pub[1]:.7f})\n")
    print("| fit | dc0 | dc1 | dc0 vs published | dc1 vs published | f·b, px·m | doff, kdu | residual, kdu | α1, 1/kdu | s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    fits = {}
    for name, deg in (("depth model only", -1), (f"with distortion (degree {args.degree})", args.degree)):
        t0 = time.perf_counter()
        c = calibrate_depth(obs, deg, bootstrap=args.bootstrap)
        fits[deg] = c
        rel = (c.dc / pub - 1) * 100
        print(f"| {name} | {c.dc[0]:.5f} ± {c.dc_sigma[0]:.5f} | {c.dc[1]:.7f} ± {c.dc_sigma[1]:.7f} | "
              f"{rel[0]:+.2f} % | {rel[1]:+.2f} % | {c.fb:.3f} | {c.doff:.1f} | {c.residual_kdu:.2f} | "
              f"{c.alpha1:.5f} | {time.perf_counter() - t0:.1f} |")
    # the models' z at the image centre over the working range (the distortion's mean is folded
    # into dc differently by the two fits, so dc alone is not the comparable quantity)
    w, h = cal.depth_camera.size
    centre = np.full((h, w), 2047, np.uint16)
    print("\nz at the image centre, this fit (with its distortion) against the published model (with its map):")
    for d in (500, 600, 700, 800, 900, 950, 1000):
        centre[h // 2, w // 2] = d
        z_pub = float(cal.z_from_raw(centre, undistort=True)[h // 2, w // 2])
        z_fit = float(fits[args.degree].z_from_raw(centre)[h // 2, w // 2])
        print(f"  d = {d:4d} kdu: published {z_pub:.3f} m, fit {z_fit:.3f} m, {100 * (z_fit / z_pub - 1):+.2f} %")
    # leave-one-out board-plane error
    libfreenect = DepthModel.from_dc(*LIBFREENECT_DC, cal.depth_camera.fx, min_range_m=0.4, max_range_m=10.0)
    columns = {"libfreenect nominal": [], "published, no map": [], "published with map": [],
               "fit, model only (LOO)": [], "fit with distortion (LOO)": []}
    for i, v in enumerate(views):
        raw = raws[v.name]
        rest = obs[:i] + obs[i + 1:]
        zs = {"libfreenect nominal": libfreenect.z_from_raw(raw),
              "published, no map": cal.z_from_raw(raw, undistort=False),
              "published with map": cal.z_from_raw(raw, undistort=True),
              "fit, model only (LOO)": calibrate_depth(rest, -1, bootstrap=0).z_from_raw(raw),
              "fit with distortion (LOO)": calibrate_depth(rest, args.degree, bootstrap=0).z_from_raw(raw)}
        for k, z in zs.items():
            columns[k].append(view_figures(BoardDepthView(v.name, z, v.camera, v.T_cam_board, v.pattern_rect_m)))
    table = format_table({k: band_table(f) for k, f in columns.items()})
    print("\nBoard-plane error on the real subset:\n")
    print("\n".join(line for line in table.splitlines()
                    if line.startswith("| figure") or line.startswith("|---") or "board plane" in line))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
