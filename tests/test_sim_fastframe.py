"""sim/fastframe.py packs and reads frames exactly as pymavlink does, and the SITL's fast
setpoint path (a lone unsigned SET_POSITION_TARGET_LOCAL_NED) acts as the generic one."""

import math
import socket
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from sim import SitlConfig, SitlServer
from sim.fastframe import Framer, read_lone
from sim.testing import handle_received, peers

SETPOINT = mav2.MAVLink_set_position_target_local_ned_message


class _Capture:
    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.frames.append(bytes(buf))


def _messages(m: mav2.MAVLink) -> list[mav2.MAVLink_message]:
    """The SITL's streamed and reply messages without array fields, with zero and nonzero
    trailing bytes (MAVLink 2 trims those) and all-zero payloads."""
    return [
        m.attitude_encode(123456, 0.1, -0.2, 0.0, 0.0, 0.0, 0.0),
        m.attitude_encode(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        m.local_position_ned_encode(40, 1.5, -2.25, -3.0, 0.125, 0.0, -1e-3),
        m.global_position_int_encode(20, 473977420, 85455940, 488000, -2000, 10, -20, 0, 0),
        m.gps_raw_int_encode(40_000_000, 3, 473977420, 85455940, 488000, 80, 120, 93, 0, 12),
        m.vfr_hud_encode(0.93, 0.93, 0, 50, 2.0, -0.01),
        m.sys_status_encode(1, 2, 3, 200, 16200, -1, 100, 0, 0, 0, 0, 0, 0),
        m.extended_sys_state_encode(0, 2),
        m.heartbeat_encode(2, 12, 129, 6 << 16, 4),
        m.command_ack_encode(31010, 0, 0, 2_000_000, 255, 190),
        m.command_ack_encode(0, 0, 0, 0, 0, 0),
        m.timesync_encode(-5, 7),
    ]


def test_framer_writes_pymavlinks_bytes_and_sequence():
    cap = _Capture()
    ref = mav2.MAVLink(cap, srcSystem=1, srcComponent=1)
    fast = Framer(mav2.MAVLink(None, srcSystem=1, srcComponent=1))
    msgs = _messages(ref)
    ours = []
    for k in range(300):  # past a sequence wrap at 255
        msg = msgs[k % len(msgs)]
        ref.send(msg)
        ours.append(fast.pack(msg))
    assert ours == cap.frames
    assert fast.mav.seq == ref.seq == 300 % 256
    assert fast.mav.total_packets_sent == 300
    assert fast.mav.total_bytes_sent == ref.total_bytes_sent


def test_framer_leaves_array_messages_to_pymavlink():
    mav = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    fast = Framer(mav)
    for msg in (mav.statustext_encode(6, b"armed"),
                mav.battery_status_encode(0, 0, 0, 2500, [4050] * 10, -1, -1, -1, 100),
                mav.param_value_encode(b"MPC_XY_P", 0.95, 9, 24, 9)):
        assert fast.pack(msg) is None
    assert mav.seq == 0 and mav.total_packets_sent == 0


def _setpoint_frame(mav: mav2.MAVLink, **kw) -> bytes:
    args = dict(time_boot_ms=20, target_system=1, target_component=1, coordinate_frame=1,
                type_mask=0x0C00, x=1.0, y=-2.0, z=-2.5, vx=0.5, vy=0.0, vz=0.0, afx=0.25,
                afy=0.0, afz=0.0, yaw=0.0, yaw_rate=0.0)
    args.update(kw)
    return bytes(SETPOINT(**args).pack(mav))


def test_read_lone_reads_as_pymavlink_and_refuses_anything_else():
    mav = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
    frame = _setpoint_frame(mav, x=1e-3, afz=0.0)  # trailing zero bytes trimmed
    parser = mav2.MAVLink(None)
    ref = parser.parse_buffer(frame)[0]
    fields, sysid, compid = read_lone(frame, SETPOINT)
    assert fields == tuple(getattr(ref, n) for n in SETPOINT.ordered_fieldnames)
    assert (sysid, compid) == (255, 190)
    bad_crc = bytearray(frame)
    bad_crc[-2] ^= 0x01
    signed = bytearray(frame)
    signed[2] = mav2.MAVLINK_IFLAG_SIGNED
    for data in (bytes(bad_crc), frame[:-1], frame + b"\0", frame + frame, bytes(signed),
                 bytes(mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav)),
                 bytes(SETPOINT(20, 1, 1, 1, 0x0C00, *[0.0] * 11).pack(mav, force_mavlink1=True)),
                 b"", b"\xfd"):
        assert read_lone(data, SETPOINT) is None


def _sitl() -> tuple[SitlServer, socket.socket]:
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    srv = SitlServer(SitlConfig(listen_port=0, targets=[("127.0.0.1", gcs.getsockname()[1])],
                                lockstep=True))
    return srv, gcs


def _deliver(srv: SitlServer, gcs: socket.socket, data: bytes) -> None:
    gcs.sendto(data, ("127.0.0.1", srv.port))
    deadline = time.monotonic() + 2.0
    before = srv.counters.get("rx_datagrams", 0)
    while srv.counters.get("rx_datagrams", 0) == before and time.monotonic() < deadline:
        handle_received(srv)
    assert srv.counters.get("rx_datagrams", 0) == before + 1


@pytest.mark.parametrize("kw, counter", [
    ({}, "setpoints"),
    ({"target_system": 7}, "not_for_us"),
    ({"vx": math.nan}, "bad_setpoint"),
    ({"type_mask": 0x0FFF}, "bad_setpoint"),
])
def test_lone_setpoint_is_handled_as_the_generic_path(kw, counter):
    """The same setpoint alone (fast path) and after a heartbeat in one datagram (pymavlink's
    parser) gives the same counters and the same stored setpoint."""
    mav = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
    results = []
    for lone in (True, False):
        srv, gcs = _sitl()
        try:
            data = _setpoint_frame(mav, **kw)
            if not lone:
                data = bytes(mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav)) + data
            _deliver(srv, gcs, data)
            sp = srv.fc.setpoint
            counters = dict(srv.counters)
            results.append((counters.get(counter), counters.get("malformed"),
                            counters["rx_frames"] - (0 if lone else 1),
                            None if sp is None else sp.terms,
                            None if sp is None else [a.tolist() for a in (
                                sp.pos_ned_m, sp.vel_ned_mps, sp.acc_ned_mps2, sp.use_pos,
                                sp.use_vel, sp.use_acc)]))
            assert peers(srv) == [] and srv.counters["rx_datagrams"] == 1
        finally:
            srv.stop()
            gcs.close()
    assert results[0] == results[1]
    assert results[0][0] == 1 and results[0][1] is None
    if counter == "setpoints":
        assert results[0][3].pos == (1.0, -2.0, -2.5)
        assert np.all(results[0][4][3])
