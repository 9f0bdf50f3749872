"""Does a rig's USB keep up? Stream every device for a while and count what arrived whole.

:func:`stream_check` starts the given streams on every device, reads frames on one thread per
stream for ``seconds`` (as a capture would), and reports per stream the frames the driver
assembled whole, those it dropped as incomplete, the packets lost, and — where the caller can
say what each frame should be (an emulated device keeps what it sent) — any frame delivered that
differs from it (corrupt). A device can also switch its video stream between IR and colour as it
goes (they share an endpoint), the hardest case for the transfers.

The streaming figures (``bench/bench_hardware.py``, ``tests/hardware/test_streaming.py``) come
from here; on a real rig it tells a technician whether the host controller and the cables keep
up before a capture relies on them.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Mapping

import numpy as np

from hardware.device import Device

__all__ = ["StreamReport", "stream_check"]


@dataclass
class StreamReport:
    """One stream of one device over the check.

    frames_read : frames ``read_frame`` returned
    frames_whole, frames_incomplete : frames the driver assembled whole / dropped (never delivered)
    packets, packets_lost, packets_bad : the driver's packet counts
    corrupt : frames read that differ from what the device sent (None: nothing to compare with)
    errors : what the reading thread raised, if anything
    """

    device: str
    stream: str
    frames_read: int = 0
    frames_whole: int = 0
    frames_incomplete: int = 0
    packets: int = 0
    packets_lost: int = 0
    packets_bad: int = 0
    corrupt: int | None = None
    errors: list = field(default_factory=list)

    @property
    def whole_fraction(self) -> float:
        """Whole frames over all frames delivered (NaN when none came)."""
        n = self.frames_whole + self.frames_incomplete
        return self.frames_whole / n if n else float("nan")


def _read_loop(dev: Device, stream: str, stop: threading.Event, rep: StreamReport, expected) -> None:
    while not stop.is_set():
        try:
            f = dev.read_frame(stream, timeout_s=1.0)
        except Exception as e:          # a stream that stops: reported, not raised in a thread
            if stream not in dev.running:
                return                  # switched off meanwhile (the video endpoint's turn)
            rep.errors.append(f"{type(e).__name__}: {e}")
            return
        rep.frames_read += 1
        if expected is not None:
            want = expected(dev, stream, f)
            if want is not None:
                rep.corrupt = (rep.corrupt or 0) + (not np.array_equal(f.data, want))


def stream_check(devices: Mapping[str, Device], streams=("depth", "rgb_bayer"), seconds: float = 10.0, *,
                 switching: Mapping[str, float] | None = None,
                 expected: Callable[[Device, str, object], np.ndarray | None] | None = None) -> list[StreamReport]:
    """Stream ``streams`` on every device for ``seconds`` and report each stream.

    Parameters
    ----------
    devices : mapping name → Device
        Opened.
    streams : sequence of str
        Started on every device (depth and one video stream).
    seconds : float
    switching : mapping name → period (s), optional
        These devices switch their video stream between colour and IR every period.
    expected : callable, optional
        ``expected(device, stream, frame)`` → the array the device sent for that frame (or None
        where unknown): frames that differ are counted as corrupt.

    Returns
    -------
    list of StreamReport
        Per device and stream (a switching device's IR and colour each have one).
    """
    switching = dict(switching or {})
    reports: dict[tuple, StreamReport] = {}
    stop = threading.Event()
    threads = []

    def reader(name, dev, stream):
        rep = reports.setdefault((name, stream), StreamReport(name, stream))
        t = threading.Thread(target=_read_loop, args=(dev, stream, stop, rep, expected), daemon=True,
                             name=f"check-{name}-{stream}")
        t.start()
        threads.append(t)
        return t

    video_of = {}
    for name, dev in devices.items():
        for s in streams:
            dev.start(s)
            reader(name, dev, s)
            if s in ("ir", "rgb_bayer"):
                video_of[name] = s
    t_end = time.monotonic() + seconds
    next_switch = {n: time.monotonic() + p for n, p in switching.items()}
    while time.monotonic() < t_end:
        time.sleep(0.02)
        for name, t_sw in next_switch.items():
            if time.monotonic() >= t_sw and name in video_of:
                dev, old = devices[name], video_of[name]
                new = "ir" if old == "rgb_bayer" else "rgb_bayer"
                _collect(reports, name, dev, old)
                dev.stop(old)
                dev.start(new)
                video_of[name] = new
                reader(name, dev, new)
                next_switch[name] = time.monotonic() + switching[name]
    stop.set()
    for name, dev in devices.items():
        for s in list(dev.running):
            _collect(reports, name, dev, s)
    for t in threads:
        t.join(timeout=3.0)
    for dev in devices.values():
        for s in list(dev.running):
            dev.stop(s)
    return list(reports.values())


def _collect(reports: dict, name: str, dev: Device, stream: str) -> None:
    """Add the driver's counts of a stream (they start again with each start)."""
    c = dev.counters[stream]
    rep = reports.setdefault((name, stream), StreamReport(name, stream))
    rep.frames_whole += c.frames
    rep.frames_incomplete += c.frames_incomplete
    rep.packets += c.packets
    rep.packets_lost += c.packets_lost
    rep.packets_bad += c.packets_bad
