"""hardware.usb_emulator: the emulated Kinect's side of the wire, without the driver — the USB
devices each model presents, commands answered after a poll, isochronous packets as the
protocol notes lay them out (../shared/notes/kinect-v1-usb.md §1–§5), faults on the wire."""
import array
import errno
import struct

import numpy as np
import pytest
import usb.core
import usb.util

from hardware.emulated_rig import cycle_frames
from hardware.packing import pack_10bit, pack_11bit
from hardware.protocol import (EP_DEPTH, EP_VIDEO, LAYOUTS, Opcode, Reg, decode_reply, encode_command,
                               parse_packet_headers)
from hardware.usb_emulator import ArrayDevice, EmulatedKinect, EmulatorBackend, Faults

SERIAL = "A00366A08793039A"
SLOT = 1920
PERIOD = 267        # microframes (125 µs) of a frame period (1/30 s), rounded


@pytest.fixture(scope="module")
def frames():
    """Two distinct frames of each stream (random values in each stream's range)."""
    return cycle_frames(16, n=2)


def command(emu, cmd, tag, *words):
    """Send a 'GM' command over control OUT and poll control IN for its reply, as the host does;
    returns (payload of the reply, polls answered empty before it)."""
    data = encode_command(cmd, tag, struct.pack(f"<{len(words)}H", *words))
    assert emu.camera_control(0x40, 0, 0, 0, data) == len(data)
    empty = 0
    while (r := emu.camera_control(0xC0, 0, 0, 0, None)) == b"":
        empty += 1
        assert empty < 10
    return decode_reply(r, cmd, tag), empty


def read_slots(emu, ep, n):
    """An iso read of ``n`` zeroed 1920-byte slots: (slots (n, 1920) uint8, the length returned)."""
    buf = array.array("B", bytes(n * SLOT))
    total = emu.iso_read(ep, buf, 1000)
    return np.frombuffer(buf, np.uint8).reshape(n, SLOT), total


# --- the USB devices ------------------------------------------------------------------------------------
def test_each_model_presents_the_devices_the_notes_list(frames):
    """Notes §1: a 1414 is camera 045E:02AE (bcdDevice 0x010B), motor 02B0 and audio 02AD; a
    1473 has no motor and another bcdDevice; a K4W is camera 02BF and audio 02BE. The camera's
    iso endpoints 0x81 and 0x82 have wMaxPacketSize 0x0BC0, bInterval 1."""
    kinects = [EmulatedKinect(ArrayDevice(frames, serial=SERIAL), model=m, hub_port=i + 1)
               for i, m in enumerate(("1414", "1473", "K4W"))]
    found = usb.core.find(find_all=True, backend=EmulatorBackend(kinects))
    ids = sorted((d.port_numbers[0], d.idVendor, d.idProduct, d.bcdDevice) for d in found)
    assert [i[:3] for i in ids] == [(1, 0x045E, 0x02AD), (1, 0x045E, 0x02AE), (1, 0x045E, 0x02B0),
                                    (2, 0x045E, 0x02AD), (2, 0x045E, 0x02AE),
                                    (3, 0x045E, 0x02BE), (3, 0x045E, 0x02BF)]
    assert ids[1][3] == 0x010B and ids[4][3] != 0x010B
    cam = usb.core.find(backend=EmulatorBackend(kinects[:1]), idProduct=0x02AE)
    eps = {e.bEndpointAddress: (e.wMaxPacketSize, e.bInterval, e.bmAttributes & 3) for e in cam[0][(0, 0)]}
    assert eps == {0x81: (0x0BC0, 1, 1), 0x82: (0x0BC0, 1, 1)}         # bmAttributes 1: isochronous
    assert usb.util.get_string(cam, cam.iSerialNumber) == SERIAL


def test_a_1473_camera_reports_the_zero_serial_and_its_audio_device_the_units(frames):
    emu = EmulatedKinect(ArrayDevice(frames), serial="C00000000000473A", model="1473")
    be = EmulatorBackend([emu])
    cam = usb.core.find(backend=be, idProduct=0x02AE)
    audio = usb.core.find(backend=be, idProduct=0x02AD)
    assert usb.util.get_string(cam, cam.iSerialNumber) == "0000000000000000"
    assert usb.util.get_string(audio, audio.iSerialNumber) == "C00000000000473A"


# --- control commands ------------------------------------------------------------------------------------
def test_commands_are_answered_after_a_poll_with_the_devices_state(frames):
    emu = EmulatedKinect(ArrayDevice(frames), reply_polls=2)
    reply, empty = command(emu, Opcode.WRITE_REGISTER, 5, Reg.IR_BRIGHTNESS, 7)
    assert (reply, empty) == (b"\x00\x00", 2)                            # ACK, after two empty polls
    assert emu.registers[Reg.IR_BRIGHTNESS] == 7
    reply, _ = command(emu, Opcode.READ_REGISTER, 6, Reg.IR_BRIGHTNESS)
    assert struct.unpack("<2H", reply) == (0, 7)                         # [status, value]
    fixed, _ = command(emu, Opcode.FIXED_PARAMS, 7, 0, 0, 0, 0, 0)
    p = emu.depth_parameters
    assert len(fixed) == 322
    assert struct.unpack_from("<4f", fixed, 94) == pytest.approx(
        (p.dcmos_emitter_dist_cm, p.dcmos_rcmos_dist_cm, p.reference_distance_mm, p.reference_pixel_size_mm),
        rel=1e-6)
    shift, _ = command(emu, Opcode.ALGORITHM_PARAMS, 8, 0, 0, 0, 0, 0)
    assert struct.unpack("<2H", shift) == (0, p.const_shift)
    newer = EmulatedKinect(ArrayDevice(frames), model="1473")
    assert len(command(newer, Opcode.FIXED_PARAMS, 1, 0, 0, 0, 0, 0)[0]) == 334
    assert [c for c, _ in emu.commands] == [Opcode.WRITE_REGISTER, Opcode.READ_REGISTER, Opcode.FIXED_PARAMS,
                                            Opcode.ALGORITHM_PARAMS]


def test_a_malformed_command_stalls_the_control_pipe(frames):
    emu = EmulatedKinect(ArrayDevice(frames))
    good = encode_command(Opcode.WRITE_REGISTER, 1, struct.pack("<2H", 0x06, 2))
    with pytest.raises(usb.core.USBError, match=r"camera: malformed command: command magic b'XM'") as e:
        emu.camera_control(0x40, 0, 0, 0, b"XM" + good[2:])
    assert e.value.errno == errno.EPIPE
    with pytest.raises(usb.core.USBError, match="header says 4 payload bytes, found 2"):
        emu.camera_control(0x40, 0, 0, 0, good[:-2])
    assert emu.commands == [] and emu.registers == {}                   # nothing was done


# --- isochronous packets ------------------------------------------------------------------------------------
@pytest.mark.parametrize("stream, ep, start, pack", [
    ("depth", EP_DEPTH, ((Reg.DEPTH_STREAM, 2),), pack_11bit),
    ("ir", EP_VIDEO, ((Reg.VIDEO_STREAM, 3),), pack_10bit),
    ("rgb_bayer", EP_VIDEO, ((Reg.VIDEO_STREAM, 1),), lambda a: a.tobytes()),
])
def test_a_started_stream_sends_its_frames_in_packets_as_the_notes_say(frames, stream, ep, start, pack):
    """Notes §3: 'RB' magic, flags base|1, |2 … |5, sequence numbers +1 a packet across frames,
    size big-endian with the header, the frame's packed bytes in the payloads; the read returns
    the sum of the packets' lengths (PyUSB's caveat)."""
    emu = EmulatedKinect(ArrayDevice(frames), keep_frames=True)
    for tag, (reg, value) in enumerate(start):
        command(emu, Opcode.WRITE_REGISTER, tag, reg, value)
    L = LAYOUTS[stream]
    n = PERIOD + L.packets                                              # a frame, the empty rest of its period, a frame
    slots, total = read_slots(emu, ep, n)
    h = parse_packet_headers(slots)
    used = np.flatnonzero(h["magic_ok"])
    assert len(used) == 2 * L.packets
    assert total == int(h["size"][used].sum()) == 2 * (L.frame_bytes + 12 * L.packets)
    assert h["seq"][used].tolist() == [k & 0xFF for k in range(2 * L.packets)]
    first = used[:L.packets]
    assert h["flag"][first].tolist() == [L.sof] + [L.mof] * (L.packets - 2) + [L.eof]
    assert h["size"][first].tolist() == [12 + L.payload_bytes] * (L.packets - 1) + [12 + L.last_payload_bytes]
    assert used.tolist() == list(range(L.packets)) + list(range(PERIOD, n))
    assert not slots[L.packets:PERIOD].any()                             # the rest of the period empty
    for i, idx in enumerate((used[:L.packets], used[L.packets:])):
        payload = b"".join(slots[j, 12:h["size"][j]].tobytes() for j in idx)
        assert payload == pack(frames[stream][i]), (stream, i)
        # a frame is known by its end-of-frame packet's timestamp
        assert emu.sent_frames[stream][int(h["timestamp"][idx[-1]])] is frames[stream][i]
    assert np.all(np.diff(h["timestamp"][used]) > 0)


def test_only_a_started_streams_endpoint_sends_and_a_stopped_one_goes_quiet(frames):
    emu = EmulatedKinect(ArrayDevice(frames))
    assert read_slots(emu, EP_DEPTH, 32)[1] == 0                        # nothing started
    command(emu, Opcode.WRITE_REGISTER, 0, Reg.DEPTH_STREAM, 2)
    slots, total = read_slots(emu, EP_VIDEO, 32)
    assert total == 0 and not slots.any()                               # depth runs, video does not
    assert read_slots(emu, EP_DEPTH, 32)[1] == 32 * 1760
    command(emu, Opcode.WRITE_REGISTER, 1, Reg.DEPTH_STREAM, 0)
    assert read_slots(emu, EP_DEPTH, 32)[1] == 0 and emu.source.running == ()


def test_lost_packets_leave_empty_slots_and_use_up_their_sequence_numbers(frames):
    emu = EmulatedKinect(ArrayDevice(frames), faults=Faults(loss_rate=0.05, bad_magic_rate=0.02, seed=4))
    command(emu, Opcode.WRITE_REGISTER, 0, Reg.DEPTH_STREAM, 2)
    L = LAYOUTS["depth"]
    slots, total = read_slots(emu, EP_DEPTH, L.packets)                 # one frame's packets, back to back
    h = parse_packet_headers(slots)
    sent = np.flatnonzero(slots[:, 3] != 0)                             # every packet that arrived, good or bad
    empty = L.packets - len(sent)
    bad = int((~h["magic_ok"][sent]).sum())
    assert empty > 0 and bad > 0
    assert h["seq"][sent].tolist() == sent.tolist()                     # slot k holds sequence number k, or nothing
    assert total == int(h["size"][sent].sum())
    assert bytes(slots[sent[~h["magic_ok"][sent]][0], :2]) == b"XX"


def test_the_motor_reports_its_state_as_the_notes_lay_it_out(frames):
    """Notes §5: tilt wValue = int16(2 × degrees); state: accelerometer X/Y/Z big-endian int16
    at bytes 2, 4, 6, tilt int8 at byte 8 (half degrees); LED code 2 red."""
    src = ArrayDevice(frames, accel_counts=(3, 819, -40))
    emu = EmulatedKinect(src)
    emu.motor_control(0x40, 0x31, (-25) & 0xFFFF, 0, None)
    emu.motor_control(0x40, 0x06, 2, 0, None)
    state = emu.motor_control(0xC0, 0x32, 0, 0, None)
    assert len(state) == 10
    assert struct.unpack_from(">3h", state, 2) == (3, 819, -40) and struct.unpack_from("b", state, 8) == (-25,)
    assert (src.tilt_deg, src.led) == (-12.5, "red")
    with pytest.raises(usb.core.USBError, match=r"LED code 5") as e:
        emu.motor_control(0x40, 0x06, 5, 0, None)
    assert e.value.errno == errno.EPIPE


def test_an_unknown_model_or_clock_is_refused(frames):
    with pytest.raises(ValueError, match=r"model must be one of \('1414', '1473', 'K4W'\), found '1517'"):
        EmulatedKinect(ArrayDevice(frames), model="1517")
    with pytest.raises(ValueError, match=r"clock must be 'demand' or 'wall', found 'bus'"):
        EmulatedKinect(ArrayDevice(frames), clock="bus")


def test_on_the_wall_clock_a_simulated_source_renders_each_frame_when_read():
    """The wall clock's bus, packing and driver run in real time beside the renders: a
    simulated source no longer renders frames ahead there; on demand it still does."""
    from hardware.sim_device import SimulatedDevice
    from scenes.geometry import floor
    from scenes.paper_rig import paper_rig
    from scenes.scene import Scene
    rig, scene = paper_rig(), Scene((floor(),), ())
    for clock, ahead in (("demand", 1), ("wall", 0)):
        sim = SimulatedDevice(rig, "K1", scene, frames_ahead=1)
        EmulatedKinect(sim, clock=clock)
        assert sim.frames_ahead == ahead, clock
