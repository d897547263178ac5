"""Thousands of seeded malformed frames leave the SITL running, counting, and unmoved."""

import math
import socket
import time

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from sim.testing import command, recv, sitl_with_gcs

N_DATAGRAMS = 4000


def _valid(mav, kind, rng):
    if kind == "other_sysid":
        return mav.command_long_encode(
            int(rng.integers(2, 255)), 1, mav2.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0
        )
    if kind == "unknown_cmd":
        return mav.command_long_encode(1, 1, int(rng.integers(30000, 31000)), 0, *rng.random(7))
    vals = [float(x) for x in rng.normal(0.0, 1.0, 9)]
    bad = [math.nan, math.inf, -math.inf, 1e12, -1e12][int(rng.integers(5))]
    vals[int(rng.integers(3, 6))] = bad  # a velocity field the mask below uses
    return mav.set_position_target_local_ned_encode(0, 1, 1, 1, 0x0DC7, *vals, 0.0, 0.0)


def _frames(rng):
    """Yield (category, datagram) pairs."""
    mav = mav2.MAVLink(None, srcSystem=200, srcComponent=1)
    land = bytes(
        mav.command_long_encode(1, 1, mav2.MAV_CMD_NAV_LAND, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav)
    )
    kinds = [
        "random",
        "bad_crc",
        "truncated",
        "unknown_msgid",
        "other_sysid",
        "bad_setpoint",
        "unknown_cmd",
        "v1_garbage",
        "multi",
    ]
    for i in range(N_DATAGRAMS):
        kind = kinds[i % len(kinds)]
        if kind == "random":
            yield kind, rng.bytes(int(rng.integers(1, 300)))
        elif kind == "bad_crc":
            buf = bytearray(land)
            j = int(rng.integers(10, len(buf)))
            buf[j] ^= int(rng.integers(1, 256))
            yield kind, bytes(buf)
        elif kind == "truncated":
            yield kind, land[: int(rng.integers(1, len(land) - 1))]
        elif kind == "unknown_msgid":
            n = int(rng.integers(0, 40))
            msgid = int(rng.integers(20000, 1 << 24))
            hdr = bytes(
                [0xFD, n, 0, 0, i & 0xFF, 7, 1, msgid & 0xFF, (msgid >> 8) & 0xFF, msgid >> 16]
            )
            yield kind, hdr + rng.bytes(n + 2)
        elif kind == "v1_garbage":
            n = int(rng.integers(0, 40))
            yield kind, bytes([0xFE, n, 0, 7, 1, int(rng.integers(0, 256))]) + rng.bytes(n + 2)
        elif kind == "multi":
            buf = bytearray(land)
            buf[-1] ^= 0x55
            yield kind, bytes(buf) + rng.bytes(20) + bytes(buf)
        else:
            yield kind, bytes(_valid(mav, kind, rng).pack(mav))


def test_fuzz_leaves_vehicle_running_and_unmoved():
    rng = np.random.default_rng(20240601)
    with sitl_with_gcs(speed=2.0, start_ned_m=(1.0, 2.0, -4.0)) as (srv, link):
        assert command(link, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        time.sleep(0.2)
        before = srv.truth()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            for k, (_kind, data) in enumerate(_frames(rng)):
                tx.sendto(data, ("127.0.0.1", srv.port))
                if k % 200 == 199:
                    time.sleep(0.01)
        time.sleep(0.5)
        after = srv.truth()
        assert srv._thread is not None and srv._thread.is_alive()
        assert recv(link, "HEARTBEAT", 3) is not None
        assert after.armed and after.mode == "LOITER" and after.t_s > before.t_s
        assert np.array_equal(after.pos_ned_m, before.pos_ned_m)
        assert np.array_equal(after.pos_ned_m, [1.0, 2.0, -4.0])
        c = srv.counters
        for name in ("bad_crc", "truncated", "unknown_msgid", "not_for_us", "bad_setpoint"):
            assert c.get(name, 0) > 50, (name, c)
        assert c["rx_datagrams"] >= N_DATAGRAMS * 0.95
        # still obeys a real command afterwards
        assert command(link, mav2.MAV_CMD_NAV_LAND, math.nan).result == 0
        assert srv.wait_for(lambda s: s.mode == "LAND", 2.0)
