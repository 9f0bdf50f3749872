"""Benchmark (not a test): how fast the host side of the USB driver turns packets into frames,
and (``--end-to-end``) the paper's calibration through the whole USB stack.

Per stream (depth 11-bit, IR 10-bit, Bayer), in one process, the median of ``--repeats`` runs:

* ``copy``: the packed frame's bytes copied once (``bytearray(buffer)``) — the floor any host
  pays, the baseline of the last column (how many copies' time the reassembly and unpacking take);
* ``unpack``: :func:`hardware.packing.unpack_11bit` / ``unpack_10bit`` (Bayer: a reshape);
* ``reassemble``: :class:`hardware.reassembly.FrameAssembler` on the frame's packets laid out in
  1920-byte slots as PyUSB returns them (header parsing, sequence checks, payload copies);
* ``reassemble + unpack``: what the driver's reader thread does per frame;
* ``driver via emulator``: ``KinectUSB.read_frame`` against :mod:`hardware.usb_emulator` — the
  whole path through PyUSB's API, the reader thread and the queue, *plus the emulated device's
  own work* (packing each frame, building its packets), so a lower bound for the host alone.

Frames per second; the aim is ≥ 200 depth frames/s (a Python host keeping up with several
Kinects at 30 fps).

``--end-to-end``: the paper's rig (five sensors) calibrated twice — internal (``--views`` per
sensor) and network (``--per-pair`` placements per overlapping pair) — once on the simulated
devices and once on the same devices behind emulated USB Kinects and the PyUSB driver; prints
whether every frame and the calibrations are identical, and the times.

Run: ``python bench/bench_hardware.py [--frames N] [--repeats N] [--end-to-end [--views N] [--per-pair N]]``.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hardware.packing import pack_10bit, pack_11bit, unpack_10bit, unpack_11bit
from hardware.protocol import HEADER_BYTES, ISO_SLOT_BYTES, LAYOUTS, pack_packet_header
from hardware.reassembly import FrameAssembler

SHAPES = {"depth": (480, 640), "ir": (488, 640), "rgb_bayer": (480, 640)}


def _frames(stream: str, n: int, rng) -> list[np.ndarray]:
    hi = {"depth": 2048, "ir": 1024, "rgb_bayer": 256}[stream]
    dt = np.uint8 if stream == "rgb_bayer" else np.uint16
    return [rng.integers(0, hi, SHAPES[stream]).astype(dt) for _ in range(n)]


def _packed(stream: str, a: np.ndarray) -> bytes:
    return pack_11bit(a) if stream == "depth" else pack_10bit(a) if stream == "ir" else a.tobytes()


def _slots(stream: str, packed: bytes, seq0: int) -> bytes:
    L = LAYOUTS[stream]
    buf = bytearray(ISO_SLOT_BYTES * L.packets)
    for k in range(L.packets):
        pay = packed[k * L.payload_bytes:(k + 1) * L.payload_bytes]
        flag = L.sof if k == 0 else L.eof if k == L.packets - 1 else L.mof
        pkt = pack_packet_header(flag, seq0 + k, HEADER_BYTES + len(pay), k) + pay
        buf[k * ISO_SLOT_BYTES:k * ISO_SLOT_BYTES + len(pkt)] = pkt
    return bytes(buf)


def _rate(fn, n: int, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return n / statistics.median(times)


def host_rates(n_frames: int, repeats: int) -> list[tuple[str, dict]]:
    from hardware.pyusb_driver import KinectUSB
    from hardware.usb_emulator import ArrayDevice, EmulatedKinect, EmulatorBackend
    rng = np.random.default_rng(0)
    rows = []
    frames = {s: _frames(s, 4, rng) for s in SHAPES}
    for s in SHAPES:
        packed = [_packed(s, a) for a in frames[s]]
        L = LAYOUTS[s]
        slot_bufs = [_slots(s, packed[i % 4], (i * L.packets) & 0xFF) for i in range(n_frames)]
        unpack = {"depth": lambda b: unpack_11bit(b, SHAPES["depth"]), "ir": lambda b: unpack_10bit(b, SHAPES["ir"]),
                  "rgb_bayer": lambda b: np.frombuffer(b, np.uint8).reshape(SHAPES["rgb_bayer"]).copy()}[s]
        r = {}
        r["copy"] = _rate(lambda: [bytearray(packed[i % 4]) for i in range(n_frames)], n_frames, repeats)
        r["unpack"] = _rate(lambda: [unpack(packed[i % 4]) for i in range(n_frames)], n_frames, repeats)

        def reassemble(with_unpack: bool):
            a = FrameAssembler(L)
            for b in slot_bufs:
                for f in a.feed(b):
                    if with_unpack:
                        unpack(f.data)
            assert a.counters.frames == n_frames and a.counters.frames_incomplete == 0
        r["reassemble"] = _rate(lambda: reassemble(False), n_frames, repeats)
        r["reassemble + unpack"] = _rate(lambda: reassemble(True), n_frames, repeats)

        def driver():
            be = EmulatorBackend([EmulatedKinect(ArrayDevice(frames))])
            with KinectUSB(backend=be) as k:
                k.start(s)
                for _ in range(n_frames):
                    k.read_frame(s)
        r["driver via emulator"] = _rate(driver, n_frames, max(1, repeats // 2))
        rows.append((s, r))
    return rows


def end_to_end(views: int, per_pair: int) -> None:
    """The paper rig's internal + network calibration through simulated devices and through USB."""
    from calib.calibration_files import load_kinect_calibration
    from calib.transforms import pose_error
    from hardware.capture_folder import read_capture_folder
    from kinectnet.calibrate import run_internal
    from kinectnet.network import overlap_pairs, read_network_views, run_network
    from kinectnet.rig_capture import capture_internal, capture_network
    from kinectnet.sim_rig import SimulatedOperator, emulated_rig, simulated_rig
    from scenes.paper_rig import paper_rig
    rig = paper_rig()
    pairs = overlap_pairs(rig)
    tmp = Path(tempfile.mkdtemp(prefix="kinectnet-e2e-"))
    res, secs = {}, {}
    for path in ("simulated", "usb"):
        t = time.perf_counter()
        sims = simulated_rig(rig, seed=4)
        devices = sims if path == "simulated" else emulated_rig(sims)[0]
        op = SimulatedOperator(sims, rig, seed=9)
        for d in devices.values():
            d.open()
        try:
            capture_internal(devices, rig, tmp / path / "internal", views, op)
            capture_network(devices, rig, tmp / path / "network", pairs, per_pair, op)
        finally:
            for d in devices.values():
                d.close()
        tc = time.perf_counter() - t
        run_internal(tmp / path / "internal", tmp / path / "cal")
        kin = {s: load_kinect_calibration(tmp / path / "cal" / f"{s}.yaml")[0] for s in rig.names}
        v, _, (pattern, square) = read_network_views(tmp / path / "network")
        net = run_network(v, kin, rig.reference, pattern, square, rig)
        res[path] = (kin, net.rig)
        secs[path] = (tc, time.perf_counter() - t - tc)
    same_frames = True
    for part in ("internal", "network"):
        a, b = (read_capture_folder(tmp / p / part) for p in ("simulated", "usb"))
        for fa, fb in zip(a.frames, b.frames):
            for k in fa.files:
                same_frames &= bool(np.array_equal(a.load(fa, k), b.load(fb, k)))
        same_frames &= len(a.frames) == len(b.frames)
    print(f"end to end, paper rig, {views} views per sensor, {per_pair} placements per pair ({len(pairs)} pairs)")
    for p, (tc, tcal) in secs.items():
        print(f"  {p:9}  capture {tc:6.1f} s   calibration {tcal:6.1f} s")
    print(f"  every frame identical through USB: {same_frames}")
    print(f"  {'sensor':6}  {'IR fx sim':>10}  {'IR fx usb':>10}  {'pose: usb − sim':>18}  {'pose error vs truth':>22}")
    for s in rig.names:
        ks, ku = res["simulated"][0][s], res["usb"][0][s]
        Ts, Tu = res["simulated"][1].sensor(s).T_ref_sensor, res["usb"][1].sensor(s).T_ref_sensor
        dt, dr = pose_error(Tu, Ts)
        et, er = pose_error(Tu, rig.T_a_b(rig.reference, s))
        print(f"  {s:6}  {ks.ir.K[0, 0]:10.3f}  {ku.ir.K[0, 0]:10.3f}  {1000 * dt:8.3f} mm {dr:6.4f}°  "
              f"{1000 * et:10.2f} mm {er:7.3f}°")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--end-to-end", action="store_true")
    ap.add_argument("--views", type=int, default=12)
    ap.add_argument("--per-pair", type=int, default=3)
    a = ap.parse_args(argv)
    print(f"host side of the USB driver, frames per second ({a.frames} frames, median of {a.repeats})")
    cols = ("copy", "unpack", "reassemble", "reassemble + unpack", "driver via emulator")
    print(f"  {'stream':10}" + "".join(f"{c:>22}" for c in cols) + f"{'copy / (re+unpack)':>22}")
    for s, r in host_rates(a.frames, a.repeats):
        print(f"  {s:10}" + "".join(f"{r[c]:22.0f}" for c in cols) + f"{r['copy'] / r['reassemble + unpack']:22.1f}")
    if a.end_to_end:
        end_to_end(a.views, a.per_pair)
    return 0


if __name__ == "__main__":
    sys.exit(main())
