"""The Link's parts on their own: Codec (pack, parse, sign), Wire (bytes over a real UDP
socket), Receiver and Sender (frames, counters, tap and subscribers), and the lockstep Pump
on them. Each test runs on 127.0.0.1 in well under a second and needs no SITL."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav2

from ras_mav.clock import WALL
from ras_mav.link.codec import Codec, parse_one
from ras_mav.link.frame import MavFrame, frame_of, is_signed
from ras_mav.link.lockstep import LOCKSTEP_CMD, Pump, grant_bytes
from ras_mav.link.receive import Receiver
from ras_mav.link.send import Sender
from ras_mav.link.signing import enable_signing
from ras_mav.link.wire import Wire
from ras_mav.lockstep import LockstepClock
from ras_mav.sitl_process import free_udp_port

KEY = bytes(range(32))


def _vehicle_bytes(n: int, sysid: int = 1) -> list[bytes]:
    """n HEARTBEAT frames as a vehicle would pack them."""
    mav = mav2.MAVLink(None, sysid, 1)
    out = []
    for _ in range(n):
        out.append(bytes(mav.heartbeat_encode(2, 12, 0, 0, 0).pack(mav)))
        mav.seq += 1  # pack() leaves the sequence number as it is
    return out


@pytest.fixture
def udp() -> Iterator[tuple[Wire, socket.socket]]:
    """A Wire listening on a free port (udpin) and a plain socket playing the vehicle."""
    port = free_udp_port()
    wire = Wire(mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", autoreconnect=False,
                                           retries=0))
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    vehicle.settimeout(1.0)
    vehicle.connect(("127.0.0.1", port))
    try:
        yield wire, vehicle
    finally:
        vehicle.close()
        wire.close()


def test_codec_pack_advances_the_sequence_and_wraps():
    codec = Codec()
    seqs = [parse_one(codec.pack(mav2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)))
            .get_header().seq for _ in range(258)]
    assert seqs[:3] == [0, 1, 2] and seqs[255:] == [255, 0, 1]


def test_codec_parses_each_datagram_on_its_own():
    """A datagram cut inside a frame cannot swallow the start of the next datagram: its
    bytes come back alone, and the next datagram's frame parses intact."""
    a, b = _vehicle_bytes(2)
    codec = Codec()
    assert codec.parse(a[:9], datagram=True) == []
    got = codec.parse(b, datagram=True)
    assert got[0] == a[:9] and [m.get_type() for m in got[1:]] == ["HEARTBEAT"]
    stream = Codec()  # the same bytes on a stream are one run: the cut frame eats into b
    stream.parse(a[:9], datagram=False)
    assert "HEARTBEAT" not in [m.get_type() for m in stream.parse(b, datagram=False)
                               if not isinstance(m, bytes)]


def test_codec_signs_and_refuses_unsigned_frames():
    ours, theirs = Codec(signing_key=KEY), Codec(1, 1, signing_key=KEY)
    buf = ours.pack(mav2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    assert is_signed(buf) and ours.signing_key_id == "630dcd29"
    assert [m.get_type() for m in theirs.parse(buf, datagram=True)] == ["HEARTBEAT"]
    unsigned = _vehicle_bytes(1)[0]
    assert not is_signed(unsigned)
    assert [m.get_type() for m in ours.parse(unsigned, datagram=True)] == ["BAD_DATA"]


def _generic(key: bytes | None, data: bytes) -> tuple[list[Any], tuple[int, int, int]]:
    """What pymavlink's own byte-by-byte parser makes of one datagram, and its counters."""
    mav = mav2.MAVLink(None, 245, 191)
    mav.robust_parsing = True
    if key is not None:
        enable_signing(mav, key)
    msgs = list(mav.parse_buffer(data) or [])
    return msgs, (mav.total_packets_received, mav.total_receive_errors,
                  mav.total_bytes_received)


def _same(a: list[Any], b: list[Any]) -> bool:
    def key(m: Any) -> Any:
        if isinstance(m, bytes):
            return ("bytes", m)
        return (m.get_type(), bytes(m.get_msgbuf()), getattr(m, "reason", None),
                m.to_dict(), m.get_header().__dict__ if m.get_type() != "BAD_DATA" else None)
    return [key(m) for m in a] == [key(m) for m in b]


def test_codec_fast_path_parses_a_datagram_as_pymavlink_does():
    """A datagram that is one whole frame is decoded at once: the same message (or BAD_DATA
    with the same reason) as pymavlink's byte-by-byte parser, for good, signed, corrupted,
    unknown, truncated, padded and doubled frames, and the parser's counters agree."""
    vehicle = mav2.MAVLink(None, 1, 1)
    good = [bytes(m.pack(vehicle)) for m in (
        mav2.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3),
        mav2.MAVLink_local_position_ned_message(1234, 1.5, -2.0, -3.25, 0.1, 0.0, -0.2),
        mav2.MAVLink_statustext_message(6, b"takeoff complete", 0, 0),
        mav2.MAVLink_command_ack_message(31010, 0, 0, 20, 245, 191))]
    signed = Codec(1, 1, signing_key=KEY).pack(mav2.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3))
    bad_crc = good[1][:-1] + bytes([good[1][-1] ^ 0xFF])
    unknown = bytearray(good[0])
    unknown[7] = 0xFE  # a message id this dialect does not know (the CRC no longer fits)
    flags = bytearray(good[0])
    flags[2] = 0x04  # an unknown incompatibility flag
    cases = [*good, signed, bad_crc, bytes(unknown), bytes(flags), good[0][:-3],
             good[0] + good[1], good[0] + b"\x00", b"\x01\x02garbage" + good[0]]
    for key in (None, KEY):
        for data in cases:
            codec = Codec(signing_key=key)
            want, counters = _generic(key, data)
            assert _same(codec.parse(data, datagram=True), want), data
            assert (codec.mav.total_packets_received, codec.mav.total_receive_errors,
                    codec.mav.total_bytes_received) == counters, data


def test_parse_one_of_garbage_is_none():
    assert parse_one(b"\xfd\x09garbage") is None and parse_one(b"") is None
    assert parse_one(_vehicle_bytes(1)[0]).get_type() == "HEARTBEAT"


def test_wire_reads_whole_datagrams_and_writes_back(udp):
    wire, vehicle = udp
    assert wire.datagrams and wire.waits
    assert wire.read(0.05) == b""  # nothing sent yet: the timeout, not a hang
    vehicle.send(b"one")
    vehicle.send(b"two two")
    assert [wire.read(1.0), wire.read(1.0)] == [b"one", b"two two"]
    wire.write(b"back")  # udpin answers the address it last heard from
    assert vehicle.recv(100) == b"back"


def test_receiver_counts_frames_and_feeds_tap_then_subscribers(udp):
    wire, vehicle = udp
    order: list[str] = []
    rx = Receiver(wire, Codec(), WALL, tap=lambda f: order.append(f"tap {f.index} {f.name}"))
    got: list[MavFrame] = []
    unsubscribe = rx.subscribe(lambda f: (order.append(f"sub {f.index}"), got.append(f)))
    good = _vehicle_bytes(2)
    vehicle.send(good[0] + good[1])
    vehicle.send(b"\x00\x01junk")
    items = rx.read(1.0) + rx.read(1.0)
    rx.deliver(items, t_ns=123)
    assert order == ["tap 0 HEARTBEAT", "sub 0", "tap 1 HEARTBEAT", "sub 1",
                     "tap 2 BAD_DATA", "sub 2"]
    assert [f.t_mono_ns for f in got] == [123] * 3 and got[1].seq == 1
    assert (rx.rx_count, rx.bad_count, rx.last_rx_mono_ns) == (3, 1, 123)
    unsubscribe()
    vehicle.send(good[0])
    rx.deliver(rx.read(1.0), t_ns=456)
    assert len(got) == 3 and order[-1] == "tap 3 HEARTBEAT"


def test_receiver_read_loop_delivers_until_stopped(udp):
    wire, vehicle = udp
    rx = Receiver(wire, Codec(), WALL)
    seen = threading.Event()
    rx.subscribe(lambda f: seen.set())
    thread = threading.Thread(target=rx.read_loop, daemon=True)
    thread.start()
    vehicle.send(_vehicle_bytes(1)[0])
    assert seen.wait(2.0) and rx.rx_count == 1 and rx.read_error is None
    rx.stop.set()
    thread.join(1.0)
    assert not thread.is_alive()


def test_sender_stamps_frames_and_keeps_control_messages_out_of_the_tap(udp):
    wire, vehicle = udp
    vehicle.send(b"hello")  # udpin learns where to send
    assert wire.read(1.0) == b"hello"
    tapped: list[MavFrame] = []
    tx = Sender(wire, Codec(), WALL, tap=tapped.append)
    before = time.monotonic_ns()
    frame = tx.send(mav2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    tx.send_control(mav2.MAVLink_command_long_message(1, 1, 31010, 0, 0, 0, 0, 0, 0, 0, 0))
    raw = tx.send_raw(b"not mavlink")
    assert frame.t_mono_ns >= before and (frame.direction, frame.index, frame.seq) == \
        ("tx", 0, 0)
    assert (raw.index, raw.name, raw.crc_ok, raw.raw) == (1, "BAD_DATA", False, b"not mavlink")
    assert tapped == [frame, raw] and tx.tx_count == 2
    sent = [vehicle.recv(300) for _ in range(3)]
    assert sent[0] == frame.raw and sent[2] == b"not mavlink"
    control = parse_one(sent[1])
    assert control.get_type() == "COMMAND_LONG" and control.get_header().seq == 1


def test_sender_holds_writes_for_the_next_control_send(udp):
    """While held (the lockstep Pump settles a frame), frames are tapped and stamped at once
    but leave only with the next control send, in order, before it; after `release` they
    leave at once."""
    wire, vehicle = udp
    vehicle.settimeout(0.2)
    vehicle.send(b"hello")
    assert wire.read(1.0) == b"hello"
    tapped: list[MavFrame] = []
    tx = Sender(wire, Codec(), WALL, tap=tapped.append)
    tx.hold()
    held = [tx.send(mav2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)) for _ in range(2)]
    assert tapped == held
    with pytest.raises(TimeoutError):
        vehicle.recv(300)  # nothing on the wire yet
    tx.send_control_packed(lambda codec: grant_bytes(codec, 1, 1, 0, 20))
    got = [vehicle.recv(300) for _ in range(3)]
    assert got[:2] == [f.raw for f in held]
    assert parse_one(got[2]).command == LOCKSTEP_CMD and parse_one(got[2]).get_header().seq == 2
    later = tx.send(mav2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    with pytest.raises(TimeoutError):
        vehicle.recv(300)  # still holding between frames
    tx.release()
    assert vehicle.recv(300) == later.raw
    after = tx.send(mav2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    assert vehicle.recv(300) == after.raw  # released: written at once


def test_lockstep_pump_delivers_each_frame_at_its_end_and_keeps_its_clock_to_itself(udp):
    """A hand-written lockstep vehicle answers each grant with a HEARTBEAT and its step
    marker; the pump (on the Receiver's and Sender's public parts) delivers the heartbeats
    stamped with their frame's end and keeps grants and markers out of the tap."""
    wire, vehicle = udp
    vehicle.settimeout(0.05)
    clock = LockstepClock()
    codec, tapped = Codec(), []
    rx, tx = Receiver(wire, codec, clock, tapped.append), Sender(wire, codec, clock, tapped.append)
    done = threading.Event()
    vm = mav2.MAVLink(None, 1, 1)

    def send(msg: Any) -> None:
        vehicle.send(bytes(msg.pack(vm)))
        vm.seq += 1

    def lockstep_vehicle() -> None:
        send(vm.heartbeat_encode(2, 12, 0, 0, 0))  # heard: the pump probes with a grant to 0
        while not done.is_set():
            try:
                data = vehicle.recv(300)
            except TimeoutError:
                continue
            for m in vm.parse_buffer(data) or []:
                if m.get_type() == "COMMAND_LONG" and m.command == LOCKSTEP_CMD:
                    send(vm.heartbeat_encode(2, 12, 0, 0, 0))
                    send(vm.command_ack_encode(LOCKSTEP_CMD, 0, 0, int(m.param1), 255, 190))

    threads = [threading.Thread(target=f, daemon=True)
               for f in (lockstep_vehicle, Pump(rx, tx, clock).run)]
    for t in threads:
        t.start()
    guard = threading.Timer(10.0, clock.close)  # a broken pump fails the test, never hangs it
    guard.start()
    try:
        clock.sleep(0.1)  # this thread takes part: vehicle time moves only frame by frame
        assert not clock.closed and clock.state == "lockstep" and clock.frames >= 5
    finally:
        guard.cancel()
        rx.stop.set()
        clock.close()
        done.set()
        for t in threads:
            t.join(2.0)
    assert {f.name for f in tapped} == {"HEARTBEAT"} and {f.direction for f in tapped} == {"rx"}
    times_ms = [f.t_mono_ns / 1e6 for f in tapped]
    assert times_ms == sorted(times_ms) and {t % clock.frame_ms for t in times_ms} == {0}
    assert times_ms[:2] == [0, 0] and times_ms[2] == clock.frame_ms
    assert rx.rx_count == len(tapped) and tx.tx_count == 0


def test_a_link_on_port_0_says_which_port_it_holds():
    """A fly case binds its port before the SITL and relay are told it, so that no other
    process (another worker's flight) can take it in between: a port picked free and bound
    later was taken once in a 228-flight campaign ("Address already in use")."""
    import socket

    from ras_mav.link.transport import bind_udp, link_on

    bound = bind_udp()
    with link_on(bound) as link:
        port = bound.port
        assert port > 0 and link.url == f"udpin:127.0.0.1:{port}"
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
            with pytest.raises(OSError):
                other.bind(("127.0.0.1", port))  # held
            mav = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
            hb = mav.heartbeat_encode(mav2.MAV_TYPE_QUADROTOR, mav2.MAV_AUTOPILOT_PX4, 0, 0, 0)
            got = threading.Event()
            link.subscribe(lambda f: got.set() if f.name == "HEARTBEAT" else None)
            other.sendto(hb.pack(mav), ("127.0.0.1", port))  # and it is the one listening
            assert got.wait(5.0)


def test_grant_bytes_are_pymavlinks_command_long():
    """The hand-built grant is byte for byte what pymavlink packs (trailing zeros trimmed,
    CRC with COMMAND_LONG's extra) and advances the sequence number as Codec.pack does; a
    signing link's grant is pymavlink's own, signed."""
    for until_ms in (0, 20, 1000, 44880, 2**24, 123456):
        for sysid, compid, confirmation in ((1, 1, 0), (0, 0, 0), (1, 1, 7), (200, 191, 255)):
            ours, ref = Codec(), Codec()
            ours.mav.seq = ref.mav.seq = until_ms % 256
            got = grant_bytes(ours, sysid, compid, confirmation, until_ms)
            want = ref.pack(ref.mav.command_long_encode(
                sysid, compid, LOCKSTEP_CMD, confirmation, float(until_ms),
                0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
            assert got == want and ours.mav.seq == ref.mav.seq
    signer = Codec(signing_key=KEY)
    msg = parse_one(grant_bytes(signer, 1, 1, 0, 40))
    assert is_signed(msg.get_msgbuf()) and msg.command == LOCKSTEP_CMD and msg.param1 == 40.0


def test_frame_fields_are_pymavlinks_to_dict():
    """MavFrame.fields() builds what to_dict() does (less its type tag), strings included:
    NUL-padded, cut short, and not valid UTF-8."""
    mav = mav2.MAVLink(None, 1, 1)
    msgs = [mav2.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3),
            mav2.MAVLink_statustext_message(6, b"takeoff complete", 0, 0),
            mav2.MAVLink_statustext_message(4, b"\xff\xfe bad \xc3", 7, 1),
            mav2.MAVLink_param_value_message(b"MIS_TAKEOFF_ALT", 2.5, 9, 1000, 3),
            mav2.MAVLink_gps_raw_int_message(1, 3, 473977420, 85455940, 488000, 80, 100,
                                             0, 0, 10),
            mav2.MAVLink_command_ack_message(31010, 0, 0, 20, 245, 191)]
    for msg in msgs:
        parsed = parse_one(bytes(msg.pack(mav)))
        want = parsed.to_dict()
        del want["mavpackettype"]
        got = frame_of(0, "rx", bytes(parsed.get_msgbuf()), parsed, 0).fields()
        assert got == want and list(got) == list(want)


def test_free_ports_come_from_below_the_ephemeral_range(tmp_path):
    """A picked port is one nobody is handed by a bind to port 0 (a SITL's `--listen 0` took
    the ground's picked port once): below the system's ephemeral range, bindable, and a new
    one on each call."""
    import socket as sk

    from ras_mav.sitl_process import free_tcp_port
    from sim.ports import LOWEST_PORT, ephemeral_low

    low = ephemeral_low()
    ports = [free_udp_port() for _ in range(20)]
    assert len(set(ports)) == 20 and all(LOWEST_PORT <= p < low for p in ports)
    with sk.socket(sk.AF_INET, sk.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", ports[-1]))
    with sk.socket(sk.AF_INET, sk.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", free_tcp_port()))
    (tmp_path / "range").write_text("40000\t60999\n")
    assert ephemeral_low(str(tmp_path / "range")) == 40000
    assert ephemeral_low(str(tmp_path / "missing")) == 32768
