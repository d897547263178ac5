"""Thousands of seeded malformed frames leave the SITL running, counting, and unmoved."""

import math
import socket
import time

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from sim.fuzz import MALFORMED_KINDS, hostile_datagrams
from sim.testing import command, recv, sitl_with_gcs

N_DATAGRAMS = 4000


def test_fuzz_leaves_vehicle_running_and_unmoved():
    rng = np.random.default_rng(20240601)
    with sitl_with_gcs(speed=2.0, start_ned_m=(1.0, 2.0, -4.0)) as (srv, link):
        assert command(link, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        time.sleep(0.2)
        before = srv.truth()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            for k, (_kind, data) in enumerate(hostile_datagrams(rng, N_DATAGRAMS,
                                                                 kinds=MALFORMED_KINDS)):
                tx.sendto(data, ("127.0.0.1", srv.port))
                if k % 200 == 199:
                    time.sleep(0.01)
        time.sleep(0.5)
        after = srv.truth()
        assert srv.running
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
