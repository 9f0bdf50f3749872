"""Benchmark (not a test): how fast one simulated Kinect renders, beside a bare ray cast.

One sensor (K1 of the paper's rig) looks at the 9×7 board 1.5 m ahead, square to it, with the
floor and a wall 3.5 m ahead (the scene of ``kinectnet render``), lamps lit. Timed, each after
warm-up (Dr.Jit compiles its kernels on first use), as the median of several frames:

* the frame: ``KinectRenderer.render`` of projector-on IR + raw depth + RGB at 640 × 480 with the
  default ``RenderSettings``, and its stages called one by one (IR, depth from that IR, RGB);
* a bare ray cast of the same camera rays (one per pixel centre, through the same lens model:
  ``sim.raycast.camera_rays``), on the same geometry, with Mitsuba (what the renderer uses) and
  with Open3D's ``RaycastingScene`` (Embree), and the ratio of the frame time to the latter —
  the rows' medians, and the static frame and the Open3D cast again interleaved pair by pair
  (:func:`interleaved`: on a shared machine whose speed swings within minutes, the rows timed one
  after the other saw different moments);
* batches (``sim.batch.render_frames``): N = 1, 5, 16 frames, the scene a new object each frame
  (nothing kept between frames, as in a capture whose board moves), on 1 and 2 threads, frames/s;
* the static scene streamed: frames of the static scene two at a time (``render_frames`` on 2
  threads), in blocks of :data:`STREAM_BLOCK` each followed by an Open3D cast, per frame and as a
  ratio to the cast (:func:`interleaved`) — a sensor's frame rate where a frame's one-core steps
  run beside the next frame's; and a simulated device (``hardware.sim_device.SimulatedDevice``)
  whose depth and colour streams are read in turn, back to back, with no frame rendered ahead
  and with one (``frames_ahead``), in alternating blocks each followed by a cast: frames (depth +
  colour) per second, and the ratio to the cast;
* the fidelity beside the speed: the numerics fingerprint against the one stored for this CPU
  model (equal: the renderer's output is the same bits as when it was stored, so every fidelity
  figure is as it was), the plane's depth against issue 2's bounds at 1, 2 and 3 m, and the flat
  wall's plane-fit σ against Khoshelham's model (``bench/bench_fidelity.py``; 1.02 × in
  docs/fidelity.md).

Run: ``make bench`` or ``python bench/bench_render.py [--frames N] [--warmup N] [--no-fidelity]``.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

from pathlib import Path

import numpy as np

from calib.transforms import make_T
from fusion.open3d_backend import open3d
from kinectnet.scenarios import WALL_DISTANCE_M, board_scene_objects
from scenes.paper_rig import paper_rig
from scenes.scene import Scene, lamps_beside
from scenes.targets import PAPER_BOARD
from scenes.triangles import scene_triangles
from sim.mitsuba_backend import variant
from sim.raycast import MitsubaScene, camera_rays
from sim.batch import FrameJob, render_frames
from sim.renderer import KinectRenderer, RenderSettings

SENSOR = "K1"
BATCH_SIZES = (1, 5, 16)
#: Frames per block of the streamed rows (each block one timing).
STREAM_BLOCK = 6
BOARD_DISTANCE_M = 1.5
STREAMS = ("ir_projector", "depth", "rgb")


def median_s(fn, n: int, warmup: int) -> float:
    """Median wall time (s) of ``fn(i)`` over ``n`` calls after ``warmup`` calls."""
    for i in range(warmup):
        fn(i)
    times = []
    for i in range(n):
        t0 = time.perf_counter()
        fn(warmup + i)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_scene():
    """The benchmark's sensor and scene: (its KinectModel, T_world_ir (4, 4), Scene)."""
    rig = paper_rig()
    T_world_ir = rig.T_world_sensor(SENSOR)
    board = PAPER_BOARD
    T_ir_board = make_T(np.eye(3), np.array([0.0, 0.0, BOARD_DISTANCE_M]) - board.center_m)
    scene = Scene(board_scene_objects(T_world_ir, T_world_ir @ T_ir_board, board), lamps_beside(T_world_ir))
    return rig.kinect(SENSOR), T_world_ir, scene


def open3d_cast(kinect, T_world_ir, scene):
    """A bare ray cast of the IR camera's pixel-centre rays (world frame) on ``scene``'s triangles
    with Open3D's ``RaycastingScene``: (the cast as a function of nothing, its rays (R, 6), the
    unit directions (R, 3), the lens model's mask)."""
    o3d = open3d()
    rays_cam, ok = camera_rays(kinect.ir, 1)
    dirs = (rays_cam[0] @ T_world_ir[:3, :3].T.astype(np.float32)).astype(np.float32)
    origin = T_world_ir[:3, 3]
    vertices, faces, _ = scene_triangles(scene)
    rscene = o3d.t.geometry.RaycastingScene()
    rscene.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(faces.astype(np.uint32)))
    rays = o3d.core.Tensor(np.hstack([np.broadcast_to(origin.astype(np.float32), dirs.shape), dirs]))
    return (lambda: rscene.cast_rays(rays)), rays, dirs, ok


def reference_cast_ms(n: int = 15) -> float:
    """The median time (ms) of the bare Open3D cast of the benchmark's scene (:func:`open3d_cast`)
    over ``n`` casts after 2: the machine's speed at that moment, a yardstick for timings taken at
    another (``bench/bench_demo.py`` prints it beside the experiment's)."""
    cast = open3d_cast(*bench_scene())[0]
    return 1e3 * median_s(lambda i: cast(), n, 2)


def interleaved(frame_fn, cast_fn, n: int, warmup: int) -> tuple[float, float, float]:
    """Medians (s, s, ratio) of ``frame_fn(i)``, of ``cast_fn(i)`` and of each frame's time over
    the cast's right after it, over ``n`` frame–cast pairs after ``warmup`` of each: the two in
    the same seconds of the machine, whose speed swings between runs (a shared machine: by 1.5–2 ×
    within minutes), where the frame and the cast timed one row after the other saw different
    moments."""
    for i in range(warmup):
        frame_fn(i)
        cast_fn(i)
    frames, casts = [], []
    for i in range(n):
        t0 = time.perf_counter()
        frame_fn(warmup + i)
        t1 = time.perf_counter()
        cast_fn(warmup + i)
        frames.append(t1 - t0)
        casts.append(time.perf_counter() - t1)
    return (statistics.median(frames), statistics.median(casts),
            statistics.median(f / c for f, c in zip(frames, casts)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=7, help="timed frames per row (median; default 7)")
    ap.add_argument("--warmup", type=int, default=2, help="untimed frames first (default 2)")
    ap.add_argument("--no-fidelity", action="store_true", help="leave out the fidelity figures (≈ 30 s)")
    ap.add_argument("--variant", choices=("auto", "llvm_ad_rgb", "cuda_ad_rgb"), default=None,
                    help="the Mitsuba variant (KINECTNET_VARIANT; default: auto, the GPU where there is one)")
    args = ap.parse_args(argv)
    if args.variant:
        os.environ["KINECTNET_VARIANT"] = args.variant     # read when the first frame starts Mitsuba
    n, w = max(args.frames, 1), max(args.warmup, 1)

    kinect, T_world_ir, scene = bench_scene()
    settings = RenderSettings()
    renderer = KinectRenderer(kinect, settings, name=SENSOR)

    t0 = time.perf_counter()
    renderer.matcher  # noqa: B018 — the chip's reference image, rendered once per sensor
    reference_s = time.perf_counter() - t0

    frame_s = median_s(lambda i: renderer.render(scene, T_world_ir, STREAMS, seed=i), n, w)
    # A scene that moves is a new Scene object each frame: Mitsuba loads it (and builds its BVH)
    # every time, where a static scene is loaded once and kept.
    # (seeds of their own: a renderer keeps its last depths by IR image, and a frame of another
    # row's seed would be answered from them)
    moving_s = median_s(lambda i: renderer.render(Scene(scene.objects, scene.lamps, scene.ambient_nir,
                                                        scene.ambient_rgb), T_world_ir, STREAMS, seed=1000 + i), n, w)
    ir_img = renderer.render_ir(scene, T_world_ir, True, rng=np.random.default_rng(0))[0]
    ir_s = median_s(lambda i: renderer.render_ir(scene, T_world_ir, True, rng=np.random.default_rng(i)), n, w)
    depth_s = median_s(lambda i: renderer.render_depth(ir_img, memo=False), n, w)
    rgb_s = median_s(lambda i: renderer.render_rgb(scene, T_world_ir, rng=np.random.default_rng(i)), n, w)

    # The same rays for both bare casts: unit directions in the world from the IR camera centre.
    o3d = open3d()
    o3d_cast, _, dirs, ok = open3d_cast(kinect, T_world_ir, scene)
    origin = T_world_ir[:3, 3]
    n_rays = len(dirs)

    t0 = time.perf_counter()
    mscene = MitsubaScene(scene, "nir")
    mitsuba_build_s = time.perf_counter() - t0
    hits_mi = mscene.cast(origin, dirs)
    mitsuba_cast_s = median_s(lambda i: mscene.cast(origin, dirs), n, w)

    t_o3d = o3d_cast()["t_hit"].numpy()
    o3d_cast_s = median_s(lambda i: o3d_cast(), n, w)

    # the static frame again, each right before an Open3D cast (seeds of their own, as above)
    pair_frame_s, pair_cast_s, pair_ratio = interleaved(
        lambda i: renderer.render(scene, T_world_ir, STREAMS, seed=2000 + i), lambda i: o3d_cast(), n, w)

    # Sanity: both casters see the same surfaces at the same distances.
    both = np.isfinite(t_o3d) & np.isfinite(hits_mi.t) & ok[0]
    agree = float(np.mean(np.abs(t_o3d[both] - hits_mi.t[both]) < 1e-4)) if both.any() else float("nan")
    same_hit = float(np.mean(np.isfinite(t_o3d) == np.isfinite(hits_mi.t)))

    def new_scene(i):
        return Scene(scene.objects, scene.lamps, scene.ambient_nir, scene.ambient_rgb)

    batch = {}
    fresh_seeds = iter(range(10_000, 1_000_000))      # every batch frame its own IR image (see above)
    for N in BATCH_SIZES:
        for workers in (1, 2):
            list(render_frames([FrameJob(renderer, new_scene(i), T_world_ir, STREAMS, seed=next(fresh_seeds))
                                for i in range(w)], workers=workers))
            t0 = time.perf_counter()
            list(render_frames([FrameJob(renderer, new_scene(i), T_world_ir, STREAMS, seed=next(fresh_seeds))
                                for i in range(N)], workers=workers))
            batch[N, workers] = (time.perf_counter() - t0) / N

    # the static scene streamed: blocks of frames two at a time, each block before a cast
    stream_seeds = iter(range(3000, 1_000_000))

    def streamed_block(i):
        list(render_frames([FrameJob(renderer, scene, T_world_ir, STREAMS, seed=next(stream_seeds))
                            for _ in range(STREAM_BLOCK)], workers=2))

    block_s, stream_cast_s, stream_ratio = interleaved(streamed_block, lambda i: o3d_cast(), n, w)
    streamed_s, stream_ratio = block_s / STREAM_BLOCK, stream_ratio / STREAM_BLOCK
    device_fps = device_streams(renderer, scene, lambda: o3d_cast(), n, w)

    rows = [
        ("frame: IR (projector) + raw depth + RGB, static scene", frame_s),
        ("frame, static scene streamed two at a time", streamed_s),
        ("frame, the scene new each frame (moving scene)", moving_s),
        ("  stage: IR, projector on", ir_s),
        ("  stage: raw depth from that IR", depth_s),
        ("  stage: RGB (Bayer + demosaic)", rgb_s),
        (f"bare ray cast, Mitsuba ({n_rays} rays)", mitsuba_cast_s),
        (f"bare ray cast, Open3D RaycastingScene ({n_rays} rays)", o3d_cast_s),
    ]
    width = max(len(r[0]) for r in rows)
    print(f"kinectnet render benchmark: sensor {SENSOR} of the paper rig, {kinect.ir.width}×{kinect.ir.height}, "
          f"default RenderSettings")
    print(f"scene: board {BOARD_DISTANCE_M} m ahead, floor, wall at {WALL_DISTANCE_M} m, 2 lamps; "
          f"median of {n} after {w} warm-up")
    print(f"machine: {os.cpu_count()} CPU cores; Mitsuba {variant()}; Open3D {o3d.__version__}")
    print()
    print(f"{'what':<{width}}  {'median ms':>10}  {'per second':>10}")
    print(f"{'-' * width}  {'-' * 10}  {'-' * 10}")
    for name, s in rows:
        print(f"{name:<{width}}  {1e3 * s:>10.1f}  {1 / s:>10.2f}")
    print()
    print("batches (sim.batch.render_frames), the scene new each frame, frames per second:")
    print(f"{'N frames':>10}  {'1 thread':>10}  {'2 threads':>10}  {'2 / 1':>6}")
    for N in BATCH_SIZES:
        one, two = 1 / batch[N, 1], 1 / batch[N, 2]
        print(f"{N:>10}  {one:>10.2f}  {two:>10.2f}  {two / one:>6.2f}")
    print()
    print(f"frames per second (projector IR + raw depth + RGB): {1 / frame_s:.2f} static scene, "
          f"{1 / moving_s:.2f} moving, {1 / batch[BATCH_SIZES[-1], 2]:.2f} in batches of {BATCH_SIZES[-1]} "
          f"(issue 18 goal: >= 30)")
    print(f"ratio frame / Open3D bare ray cast: {frame_s / o3d_cast_s:.1f}x static, {moving_s / o3d_cast_s:.1f}x "
          f"moving, {batch[BATCH_SIZES[-1], 2] / o3d_cast_s:.1f}x in batches (issue 18 goal: <= 3x)")
    print(f"the static frame and the Open3D cast interleaved, {n} pairs: frame {1e3 * pair_frame_s:.1f} ms "
          f"({1 / pair_frame_s:.2f} per second), cast {1e3 * pair_cast_s:.1f} ms, ratio {pair_ratio:.1f}x "
          f"(the median of the pairs' ratios)")
    print(f"the static scene streamed two at a time, {n} blocks of {STREAM_BLOCK} frames each before an Open3D "
          f"cast: {1e3 * streamed_s:.1f} ms a frame ({1 / streamed_s:.2f} per second), cast "
          f"{1e3 * stream_cast_s:.1f} ms, ratio {stream_ratio:.1f}x (the median of the blocks' ratios)")
    print(f"a simulated device's depth and colour streams read in turn, {n} alternating blocks of "
          f"{STREAM_BLOCK} each before an Open3D cast: {device_fps[0]:.2f} frames per second rendered on reading, "
          f"{device_fps[1]:.2f} with one frame ahead ({device_fps[1] / device_fps[0]:.2f} x; ratio to the cast "
          f"{device_fps[2]:.1f}x)")
    print(f"ratio frame / Mitsuba bare ray cast: {frame_s / mitsuba_cast_s:.1f}x")
    print(f"one-off: depth chip reference image {1e3 * reference_s:.0f} ms; Mitsuba scene build "
          f"{1e3 * mitsuba_build_s:.0f} ms")
    print(f"check: rays hitting in both casters {100 * same_hit:.2f} %; of those, distances within 0.1 mm "
          f"{100 * agree:.2f} %")
    if not args.no_fidelity:
        print()
        print_fidelity(renderer)
    return 0


def device_streams(renderer: KinectRenderer, scene: Scene, cast_fn, n: int, warmup: int) -> tuple[float, float, float]:
    """A simulated device of the benchmark's sensor whose depth and colour streams are read in
    turn, back to back (a frame: one of each), rendered on reading and with one frame ahead
    (``frames_ahead`` 0 and 1), in alternating blocks of :data:`STREAM_BLOCK` frames, each
    followed by ``cast_fn()``: the medians over ``n`` blocks of each after ``warmup`` of frames
    per second (rendered on reading, one ahead) and of the ratio of a frame one ahead to the cast
    after its block."""
    from hardware.sim_device import SimulatedDevice
    rig = paper_rig()
    # seeds of their own: the renderer keeps its last depths by IR image (see main)
    devices = [SimulatedDevice(rig, SENSOR, scene, seed=7 + k, renderer=renderer, frames_ahead=k) for k in (0, 1)]
    times: list[list[float]] = [[], []]
    ratios = []
    for d in devices:
        d.open()
        d.start("depth")
        d.start("rgb_bayer")
    try:
        for i in range(warmup + n):
            for d, t in zip(devices, times):
                t0 = time.perf_counter()
                for _ in range(STREAM_BLOCK):
                    d.read_frame("depth")
                    d.read_frame("rgb_bayer")
                t1 = time.perf_counter()
                cast_fn()
                if i >= warmup:
                    t.append((t1 - t0) / STREAM_BLOCK)
                    if d.frames_ahead:
                        ratios.append(t[-1] / (time.perf_counter() - t1))
    finally:
        for d in devices:
            d.close()
    return 1 / statistics.median(times[0]), 1 / statistics.median(times[1]), statistics.median(ratios)


def print_fidelity(renderer: KinectRenderer) -> None:
    """The fidelity figures beside the speed (see the module docstring)."""
    from bench_fidelity import wall_sigma_ratio
    from scenes.geometry import wall
    from scenes.materials import WALL_PAINT
    from sim.numerics_fingerprint import compare, cpu_model, fingerprint, stored_fingerprint_file

    stored_file = stored_fingerprint_file(Path(__file__).resolve().parents[1] / "tests" / "data")
    print("fidelity:")
    if stored_file.is_file():
        moved = compare(fingerprint(), json.loads(stored_file.read_text(encoding="utf-8")))
        print(f"  numerics fingerprint ({cpu_model()}): " + ("the same bits as stored (every fidelity figure as it "
                                                               "was)" if not moved else "MOVED: " + "; ".join(moved)))
    else:
        print(f"  numerics fingerprint: none stored for this CPU model ({cpu_model()})")
    k = renderer.kinect
    dm = k.depth
    b = 40
    for z in (1.0, 2.0, 3.0):
        f = renderer.render(Scene((wall([0, 0, z], [0, 0, -1], 10, 10, material=WALL_PAINT),)), np.eye(4),
                            ("depth",), seed=1)
        zz = dm.z_from_raw(k.undo_depth_offset(f.raw_depth))[b:-b, b:-b]
        valid = np.isfinite(zz)
        err = (zz - f.z_true[b:-b, b:-b])[valid]
        lo, hi = np.percentile(err, [0.1, 99.9])
        sigma = err[(err >= lo) & (err <= hi)].std()
        print(f"  plane at {z:.1f} m: {100 * valid.mean():.1f} % with depth (bound > 97 %), σ {1e3 * sigma:.2f} mm = "
              f"{sigma / (1.425e-3 * z * z):.2f} × Khoshelham's 1.425e-3·z² (bound 0.5–2)")
    print(f"  flat matte wall at 2.67 m turned 25°, plane-fit σ / model, median of 3 renders: "
          f"{wall_sigma_ratio(renderer, np.eye(4), 3):.2f} × (docs/fidelity.md: 1.02 ×, the real unit 1.02 ×)")


if __name__ == "__main__":
    sys.exit(main())
