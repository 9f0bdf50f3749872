"""Isochronous transfers kept queued: what a Kinect's streams need, as libfreenect does it.

A host controller moves isochronous data only while a transfer is queued on the endpoint; the
device sends a packet every 125 µs microframe regardless, and one that finds no transfer is gone
(``shared/notes/kinect-v1-usb.md``, "Keep transfers queued"). So a stream keeps ``transfers``
transfers of ``packets`` packets queued (:data:`TRANSFERS` × :data:`PACKETS`: 64 × 32; libfreenect,
in C, 16 × 16) and resubmits each the
moment it completes, from the completion callback, before anything else is done with its data:
the copy is handed to a queue, and parsing and unpacking happen on another thread
(:class:`hardware.pyusb_driver.KinectUSB`'s reader).

:class:`IsoTransport` holds that life cycle: queue every transfer on :meth:`~IsoTransport.start`;
on each completion copy the packets out, zero the buffer, resubmit, then pass the copy on; on
:meth:`~IsoTransport.stop` cancel and wait for every transfer to come back. Two subclasses do the
submitting:

- :class:`LibusbIsoTransport`: libusb-1.0's asynchronous API through ctypes, on the very library
  and device handle PyUSB opened (:mod:`usb.backend.libusb1`): control transfers stay PyUSB's, the
  interface is claimed once, and no second copy of libusb is loaded (python-libusb1 would load its
  own and need its own handle, whose claim of interface 0 the kernel refuses while PyUSB holds it).
- the emulator's (:class:`hardware.usb_emulator.EmulatedIsoTransport`), whose device side runs on
  the wall clock.

A copy is laid out as PyUSB's synchronous read lays it: packet ``i`` at ``i × 1920`` bytes, the
rest of its slot zero, so :class:`hardware.reassembly.FrameAssembler` reads both alike.
"""
from __future__ import annotations

import ctypes
import threading
from dataclasses import dataclass
from typing import Callable

from calib.errors import ArgumentError
from hardware.protocol import ISO_SLOT_BYTES

__all__ = ["IsoCompletion", "IsoCounters", "IsoTransport", "LibusbIsoTransport", "TRANSFERS", "PACKETS",
           "async_transport"]

# Queued per stream, and packets in each: 256 ms of microframes. libfreenect, in C, queues 16 × 16
# (32 ms); a Python host's completion callbacks need the GIL, and its threads stall now and then
# for tens of milliseconds (a full garbage collection: 40–56 ms measured while streaming; the
# GIL's hand-offs between threads on two cores: completions waited up to 100 ms for the event
# thread with three emulated Kinects in one process). Measured with the wall-clock emulator:
# under the test suite's load 16 × 16 lost 121–526 packets in 10 s, 32 × 32 none in steady
# streaming; beside a busy core, three Kinects, one switching, 32 × 32 lost 14 packets in one of
# three 5 s runs, 64 × 32 none (docs/hardware.md). 4 MB per stream.
TRANSFERS = 64
PACKETS = 32


@dataclass(frozen=True)
class IsoCompletion:
    """One completed transfer, copied out.

    data : bytes
        ``packets × 1920`` bytes, packet ``i`` at ``i × 1920``, the rest zero.
    lengths : tuple of int
        Each packet's actual length (0: nothing in that microframe).
    status : str
        ``completed``, or why it ended: ``no_device`` (unplugged), ``error``, ``stall``.
    index : int
        Completions of this transport before it (their order on the endpoint).
    """

    data: bytes
    lengths: tuple
    status: str
    index: int


@dataclass
class IsoCounters:
    """Transfers of one stream since it started."""

    submitted: int = 0
    completed: int = 0
    failed: int = 0            # completed with an error status
    resubmit_errors: int = 0   # resubmission refused (the device gone)
    in_flight: int = 0


@dataclass
class _Transfer:
    index: int
    buffer: object = None
    handle: object = None     # the subclass's own (a libusb transfer, an emulated one)


class IsoTransport:
    """``transfers`` isochronous transfers of ``packets`` packets on one IN endpoint, each
    resubmitted as soon as it completes.

    Parameters
    ----------
    endpoint : int
        The endpoint address (0x81 video, 0x82 depth).
    transfers, packets : int
        Transfers kept queued, and packets in each.

    Subclasses implement :meth:`_submit` (queue one transfer; its completion calls
    :meth:`_completed` with the packets' bytes and lengths), :meth:`_cancel` and
    :meth:`_run_events` (deliver completions until stopped).
    """

    def __init__(self, endpoint: int, transfers: int = TRANSFERS, packets: int = PACKETS):
        if transfers < 1 or packets < 1:
            raise ArgumentError(f"iso transport: expected ≥ 1 transfers and packets, found {transfers}, {packets}")
        self.endpoint = endpoint
        self.n_transfers, self.packets = int(transfers), int(packets)
        self.counters = IsoCounters()
        self._on_complete: Callable[[IsoCompletion], None] | None = None
        self._stopping = threading.Event()
        self._lock = threading.Lock()
        self._all_back = threading.Condition(self._lock)
        self._transfers: list[_Transfer] = []
        self._events: threading.Thread | None = None
        self._index = 0
        #: Whether the consumer may make the event thread wait (an emulator on demand, where the
        #: host paces the device); a real device never waits, so neither may its consumer.
        self.paced_by_host = False

    # --- the life cycle ----------------------------------------------------------------------------
    def start(self, on_complete: Callable[[IsoCompletion], None]) -> None:
        """Queue every transfer and start delivering completions to ``on_complete`` (called on
        the transport's event thread: it must be quick, a queue's put)."""
        self._on_complete = on_complete
        self._stopping.clear()
        self._transfers = [self._make(i) for i in range(self.n_transfers)]
        self._events = threading.Thread(target=self._run_events, name=f"iso-events-{self.endpoint:#04x}",
                                        daemon=True)
        self._events.start()
        for t in self._transfers:
            self._submit_counted(t)

    def stop(self, timeout_s: float = 2.0) -> None:
        """Cancel the queued transfers and wait for them to come back (or ``timeout_s``)."""
        self._stopping.set()
        for t in self._transfers:
            self._cancel(t)
        with self._all_back:
            self._all_back.wait_for(lambda: self.counters.in_flight <= 0, timeout=timeout_s)
        if self._events is not None:
            self._events.join(timeout=timeout_s)
        self._free()

    # --- what subclasses call and implement --------------------------------------------------------
    def _submit_counted(self, t: _Transfer) -> bool:
        with self._lock:
            self.counters.in_flight += 1
        try:
            self._submit(t)
        except Exception:
            with self._all_back:
                self.counters.in_flight -= 1
                self.counters.resubmit_errors += 1
                self._all_back.notify_all()
            return False
        self.counters.submitted += 1
        return True

    def _completed(self, t: _Transfer, data: bytes, lengths: tuple, status: str) -> None:
        """A transfer came back: resubmit it first (unless stopping or failed), then pass its
        copy on. ``data`` must already be a copy: the buffer is reused at once."""
        with self._all_back:
            self.counters.in_flight -= 1
            self.counters.completed += 1
            if status != "completed":
                self.counters.failed += 1
            index, self._index = self._index, self._index + 1
            self._all_back.notify_all()
        if status in ("completed", "error") and not self._stopping.is_set():
            self._submit_counted(t)
        if status != "cancelled" and self._on_complete is not None:
            self._on_complete(IsoCompletion(data, lengths, status, index))

    def _make(self, index: int) -> _Transfer:
        return _Transfer(index)

    def _submit(self, t: _Transfer) -> None:
        raise NotImplementedError

    def _cancel(self, t: _Transfer) -> None:
        raise NotImplementedError

    def _run_events(self) -> None:
        raise NotImplementedError

    def _free(self) -> None:
        pass


# --- libusb-1.0, through the library and handle PyUSB opened -------------------------------------------
_LIBUSB_TRANSFER_TYPE_ISOCHRONOUS = 1
_STATUS = {0: "completed", 1: "error", 2: "timed_out", 3: "cancelled", 4: "stall", 5: "no_device", 6: "overflow"}


class _Timeval(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_usec", ctypes.c_long)]


class LibusbIsoTransport(IsoTransport):
    """:class:`IsoTransport` on libusb-1.0's asynchronous API, for a device PyUSB opened with its
    libusb1 backend (the ``libusb-package`` wheel's library).

    Parameters
    ----------
    device : usb.core.Device
        Opened, its interface claimed.
    endpoint, transfers, packets : see :class:`IsoTransport`
    """

    def __init__(self, device, endpoint: int, transfers: int = TRANSFERS, packets: int = PACKETS):
        super().__init__(endpoint, transfers, packets)
        import usb.backend.libusb1 as lb
        self._lb = lb
        backend = device._ctx.backend
        device._ctx.managed_open()
        self._handle = device._ctx.handle
        self._ctx = backend.ctx
        self._lib = backend.lib
        lib = self._lib
        lib.libusb_cancel_transfer.argtypes = [ctypes.POINTER(lb._libusb_transfer)]
        lib.libusb_handle_events_timeout_completed.argtypes = [ctypes.c_void_p, ctypes.POINTER(_Timeval),
                                                               ctypes.POINTER(ctypes.c_int)]
        # one C callback for every transfer of this transport (kept alive with it)
        self._cb = lb._libusb_transfer_cb_fn_p(self._callback)
        self._by_address: dict[int, _Transfer] = {}

    def _make(self, index: int) -> _Transfer:
        lb, lib = self._lb, self._lib
        n = self.packets * ISO_SLOT_BYTES
        buf = (ctypes.c_ubyte * n)()
        tr = lib.libusb_alloc_transfer(self.packets)
        if not tr:
            raise MemoryError("libusb_alloc_transfer failed")
        lb.libusb_fill_iso_transfer(tr, self._handle.handle, self.endpoint, ctypes.cast(buf,
                                                                                        ctypes.POINTER(ctypes.c_ubyte)),
                                    n, self.packets, self._cb, None, 0)
        lb.libusb_set_iso_packet_lengths(tr, ISO_SLOT_BYTES)
        t = _Transfer(index, buf, tr)
        self._by_address[ctypes.addressof(tr.contents)] = t
        return t

    def _submit(self, t: _Transfer) -> None:
        r = self._lib.libusb_submit_transfer(t.handle)
        if r < 0:
            raise OSError(-r, f"libusb_submit_transfer: error {r}")

    def _cancel(self, t: _Transfer) -> None:
        self._lib.libusb_cancel_transfer(t.handle)    # not in flight: LIBUSB_ERROR_NOT_FOUND, harmless

    def _callback(self, tr_p) -> None:
        tr = tr_p.contents
        t = self._by_address[ctypes.addressof(tr)]
        packets = self._lb._get_iso_packet_list(tr)
        lengths = tuple(int(p.actual_length) for p in packets)
        data = bytes(t.buffer)                                  # the copy; the buffer is reused
        ctypes.memset(t.buffer, 0, len(t.buffer))                # empty slots must read as zero
        self._completed(t, data, lengths, _STATUS.get(int(tr.status), "error"))

    def _run_events(self) -> None:
        tv = _Timeval(0, 100_000)
        while not (self._stopping.is_set() and self.counters.in_flight <= 0):
            self._lib.libusb_handle_events_timeout_completed(self._ctx, ctypes.byref(tv), None)

    def _free(self) -> None:
        if self.counters.in_flight <= 0:
            for t in self._transfers:
                self._lib.libusb_free_transfer(t.handle)
            self._transfers, self._by_address = [], {}


def async_transport(device, endpoint: int, transfers: int = TRANSFERS, packets: int = PACKETS) -> IsoTransport:
    """The asynchronous iso transport for a PyUSB device: the backend's own where it has one (the
    emulator's ``async_iso``), else libusb-1.0's.

    Raises
    ------
    NotImplementedError
        The backend is neither (libusb0, OpenUSB: no asynchronous isochronous transfers).
    """
    backend = device._ctx.backend
    own = getattr(backend, "async_iso", None)
    if own is not None:
        device._ctx.managed_open()
        return own(device._ctx.handle, endpoint, transfers, packets)
    import usb.backend.libusb1 as lb
    if isinstance(backend, lb._LibUSB):
        return LibusbIsoTransport(device, endpoint, transfers, packets)
    raise NotImplementedError(f"PyUSB backend {type(backend).__name__} has no asynchronous isochronous transfers; "
                              f"the Kinect's streams need libusb-1.0 (the libusb-package wheel)")
