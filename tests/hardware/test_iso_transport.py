"""hardware.iso_transport: the life cycle IsoTransport keeps — every transfer queued at start, each
resubmitted on completion before its copy is passed on, failures counted, stop cancelling and
waiting for all to come back — played by a transport whose completions the test hands out."""
from types import SimpleNamespace

import pytest

from calib.errors import ArgumentError
from hardware.iso_transport import PACKETS, TRANSFERS, IsoTransport, async_transport


class Scripted(IsoTransport):
    """Transfers go to ``queued`` when submitted; :meth:`complete` hands one back. Cancelling
    completes a transfer as 'cancelled' (what libusb does)."""

    def __init__(self, transfers=4, packets=2):
        super().__init__(0x82, transfers, packets)
        self.queued = []
        self.refuse = False

    def _submit(self, t):
        if self.refuse:
            raise OSError(19, "No such device")
        self.queued.append(t)

    def _cancel(self, t):
        if t in self.queued:
            self.complete(t, "cancelled")

    def _run_events(self):                       # the event thread: until stop() says so
        self._stopping.wait()

    def complete(self, t, status="completed"):
        self.queued.remove(t)
        self._completed(t, bytes(1920 * self.packets), (0,) * self.packets, status)


def started(**kw):
    got = []
    tr = Scripted(**kw)
    tr.start(lambda c: got.append((c, list(tr.queued), tr.counters.in_flight)))
    return tr, got


def test_every_transfer_is_queued_at_start_and_resubmitted_before_its_copy_is_passed_on():
    tr, got = started(transfers=4)
    assert [t.index for t in tr.queued] == [0, 1, 2, 3]
    assert (tr.counters.submitted, tr.counters.in_flight) == (4, 4)
    first = tr.queued[1]
    tr.complete(first)
    tr.complete(tr.queued[0])
    (c0, queued_then, in_flight_then), (c1, _, _) = got
    assert first in queued_then and in_flight_then == 4           # queued again before the callback ran
    assert (c0.index, c1.index, c0.status, len(c0.data), c0.lengths) == (0, 1, "completed", 3840, (0, 0))
    assert (tr.counters.submitted, tr.counters.completed, tr.counters.in_flight) == (6, 2, 4)
    tr.stop()


def test_a_transfer_that_failed_is_counted_and_resubmitted_only_after_an_error():
    tr, got = started(transfers=3)
    a, b, c = tr.queued
    tr.complete(a, "error")                      # a bad microframe: the stream goes on
    tr.complete(b, "no_device")                  # unplugged: not resubmitted, but said
    assert a in tr.queued and b not in tr.queued
    assert [g[0].status for g in got] == ["error", "no_device"]
    assert (tr.counters.failed, tr.counters.in_flight) == (2, 2)
    tr.refuse = True
    tr.complete(c)                               # its resubmission refused
    assert (tr.counters.resubmit_errors, tr.counters.in_flight) == (1, 1)
    tr.stop()


def test_stop_cancels_every_transfer_and_waits_for_them_without_passing_them_on():
    tr, got = started(transfers=5)
    tr.complete(tr.queued[2])
    tr.stop(timeout_s=1.0)
    assert tr.queued == [] and tr.counters.in_flight == 0
    assert len(got) == 1 and tr.counters.completed == 6 and tr.counters.submitted == 6   # none again
    assert not tr._events.is_alive()


def test_a_transport_needs_a_transfer_and_a_packet():
    assert TRANSFERS >= 16 and PACKETS >= 16     # at least libfreenect's 16 × 16 (notes §3, "Keep transfers queued")
    with pytest.raises(ArgumentError, match="iso transport: expected ≥ 1 transfers and packets, found 0, 32"):
        Scripted(transfers=0, packets=32)
    with pytest.raises(ArgumentError, match="found 4, 0"):
        Scripted(transfers=4, packets=0)


def test_a_pyusb_backend_without_asynchronous_iso_transfers_is_named():
    class OpenUSBLike:
        pass
    dev = SimpleNamespace(_ctx=SimpleNamespace(backend=OpenUSBLike()))
    with pytest.raises(NotImplementedError, match=r"PyUSB backend OpenUSBLike has no asynchronous isochronous "
                                                  r"transfers; the Kinect's streams need libusb-1\.0"):
        async_transport(dev, 0x82)
