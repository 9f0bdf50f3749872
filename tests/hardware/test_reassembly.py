"""hardware.reassembly: FrameAssembler builds frames from isochronous packet slots, drops every frame
with a lost or bad packet and counts it, resyncs after a long gap (notes §3, libfreenect cameras.c)."""
import numpy as np

from hardware.device import StreamCounters
from hardware.protocol import LAYOUTS, pack_packet_header
from hardware.reassembly import FrameAssembler


def _packets(frame_bytes: bytes, layout, seq0=0, ts=1000):
    out = []
    for k in range(layout.packets):
        pay = frame_bytes[k * layout.payload_bytes:(k + 1) * layout.payload_bytes]
        flag = layout.sof if k == 0 else layout.eof if k == layout.packets - 1 else layout.mof
        out.append(pack_packet_header(flag, seq0 + k, 12 + len(pay), ts + k) + pay)
    return out


def _slots(pkts):
    buf = bytearray(1920 * len(pkts))
    for i, p in enumerate(pkts):
        buf[i * 1920:i * 1920 + len(p)] = p
    return bytes(buf)


def test_reassembly_drops_frames_with_lost_or_bad_packets_and_counts_them():
    L = LAYOUTS["rgb_bayer"]
    rng = np.random.default_rng(1)
    frames = [rng.integers(0, 256, L.frame_bytes, dtype=np.uint8).tobytes() for _ in range(5)]
    pkts = []
    for i, f in enumerate(frames):
        pkts += _packets(f, L, seq0=i * L.packets, ts=10_000 * i)
    del pkts[1 * L.packets + 40]                              # frame 1: a packet lost
    bad = bytearray(pkts[3 * L.packets - 1 + 7])              # frame 3: bad magic (index shifted by the deletion)
    bad[:2] = b"XX"
    pkts[3 * L.packets - 1 + 7] = bytes(bad)
    c = StreamCounters()
    got = FrameAssembler(L, c).feed(_slots(pkts))
    assert [g.data for g in got] == [frames[0], frames[2], frames[4]]
    assert [g.timestamp for g in got] == [10_000 * i + L.packets - 1 for i in (0, 2, 4)]
    # the bad packet, dropped, also leaves a gap in the sequence: lost 2 (one of them the bad one)
    assert (c.frames, c.frames_incomplete, c.packets_lost, c.packets_bad) == (3, 2, 2, 1)


def test_reassembly_resyncs_after_a_long_gap_and_waits_for_a_start():
    L = LAYOUTS["rgb_bayer"]
    f = bytes(range(256)) * (L.frame_bytes // 256)
    head = _packets(f, L, 0)[100:]                     # joins mid-frame: skipped up to a start
    b = _packets(f, L, 2 * L.packets)
    b = b[:60] + b[110:]                               # 50 lost mid-frame: > 5, resync
    c = StreamCounters()
    got = FrameAssembler(L, c).feed(_slots(head + _packets(f, L, L.packets) + b + _packets(f, L, 3 * L.packets)))
    assert [g.data for g in got] == [f, f]
    assert [g.timestamp for g in got] == [1000 + L.packets - 1] * 2
    assert (c.frames, c.frames_incomplete, c.packets_lost) == (2, 1, 50)


def _frames(L, n, seed):
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, L.frame_bytes, dtype=np.uint8).tobytes() for _ in range(n)]


def test_transfers_of_32_slots_with_empty_microframes_between_frames_give_every_frame():
    """What streaming delivers: 32-slot transfers, a frame's packets in consecutive slots and
    empty (zeroed) slots between frames; the frames whole, in order, with their end-of-frame
    packets' timestamps, and an empty slot counted as nothing."""
    L = LAYOUTS["depth"]
    frames = _frames(L, 4, 2)
    pkts = []
    for i, f in enumerate(frames):
        pkts += _packets(f, L, seq0=i * L.packets, ts=50_000 * i) + [b""] * 25
    buf = _slots(pkts)
    c = StreamCounters()
    a = FrameAssembler(L, c)
    got = []
    for k in range(0, len(pkts), 32):
        got += a.feed(buf[k * 1920:(k + 32) * 1920])
    assert [g.data for g in got] == frames
    assert [g.timestamp for g in got] == [50_000 * i + L.packets - 1 for i in range(4)]
    assert (c.packets, c.frames, c.frames_incomplete, c.packets_lost, c.packets_bad) == (4 * L.packets, 4, 0, 0, 0)


def test_two_packets_swapped_cost_their_frame_only():
    L = LAYOUTS["rgb_bayer"]
    frames = _frames(L, 3, 3)
    pkts = []
    for i, f in enumerate(frames):
        pkts += _packets(f, L, seq0=i * L.packets)
    k = L.packets + 50                                       # frame 1's packets 50 and 51 arrive reordered
    pkts[k], pkts[k + 1] = pkts[k + 1], pkts[k]
    c = StreamCounters()
    got = FrameAssembler(L, c).feed(_slots(pkts))
    assert [g.data for g in got] == [frames[0], frames[2]]
    assert (c.frames, c.frames_incomplete) == (2, 1)


def test_a_packet_too_large_for_its_place_or_of_another_stream_is_bad():
    L = LAYOUTS["rgb_bayer"]
    frames = _frames(L, 3, 4)
    pkts = []
    for i, f in enumerate(frames):
        pkts += _packets(f, L, seq0=i * L.packets)
    # frame 0's last packet says (and carries) a whole 1908-byte payload where 12 belong
    last = pkts[L.packets - 1]
    pkts[L.packets - 1] = last[:6] + (1920).to_bytes(2, "big") + last[8:12] + bytes(1908)
    # frame 2's packet 10 has a depth flag (0x72) in the video stream
    p = bytearray(pkts[2 * L.packets + 10])
    p[3] = 0x72
    pkts[2 * L.packets + 10] = bytes(p)
    c = StreamCounters()
    got = FrameAssembler(L, c).feed(_slots(pkts))
    assert [g.data for g in got] == [frames[1]]
    assert (c.frames, c.frames_incomplete, c.packets_bad) == (1, 2, 2)


def test_a_short_payload_leaves_its_frame_incomplete():
    L = LAYOUTS["depth"]
    frames = _frames(L, 2, 5)
    pkts = _packets(frames[0], L) + _packets(frames[1], L, seq0=L.packets)
    short = pkts[7][:12 + 1000]                              # 1000 of its 1748 payload bytes
    pkts[7] = short[:6] + len(short).to_bytes(2, "big") + short[8:]
    c = StreamCounters()
    got = FrameAssembler(L, c).feed(_slots(pkts))
    assert [g.data for g in got] == [frames[1]]
    assert (c.frames, c.frames_incomplete, c.packets_bad, c.packets_lost) == (1, 1, 0, 0)
