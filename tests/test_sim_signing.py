"""MAVLink 2 signing: unsigned and wrongly signed commands dropped, signed accepted, replays
rejected, outgoing frames signed."""

import time

import numpy as np
from pymavlink import mavutil

from sim.testing import command, drain, recv, sitl_with_gcs

MAV = mavutil.mavlink
KEY = np.random.default_rng(1234).bytes(32)


def _arm_frame(link, arm: float) -> bytes:
    msg = link.mav.command_long_encode(
        1, 1, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0, arm, 0, 0, 0, 0, 0, 0
    )
    return bytes(msg.pack(link.mav))


def test_signing_rejects_unsigned_and_replay():
    with sitl_with_gcs(speed=2.0, signing_key=KEY) as (srv, link):
        hb = recv(link, "HEARTBEAT", 3)
        assert hb is not None and hb.get_msgbuf()[2] & 0x01  # incompat flag: signed
        # unsigned arm: dropped, no ACK, still disarmed
        assert command(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout_s=1.0) is None
        assert not srv.fc.armed and srv.counters["unsigned_rejected"] >= 1
        link.setup_signing(KEY, sign_outgoing=True)
        # wrongly signed: flip one signature byte
        bad = bytearray(_arm_frame(link, 1))
        bad[-1] ^= 0xFF
        link.write(bytes(bad))
        time.sleep(0.2)
        assert not srv.fc.armed and srv.counters["bad_signature"] >= 1
        # signed arm accepted
        ack = command(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert ack is not None and ack.result == MAV.MAV_RESULT_ACCEPTED and srv.fc.armed
        old_arm = _arm_frame(link, 1)
        link.write(old_arm)
        time.sleep(0.1)
        ack = command(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        assert ack.result == MAV.MAV_RESULT_ACCEPTED and not srv.fc.armed
        # replaying the earlier (validly signed) arm frame must not arm it again
        drain(link)
        replays = srv.counters.get("replay", 0)
        link.write(old_arm)
        time.sleep(0.3)
        assert not srv.fc.armed
        assert srv.counters["replay"] == replays + 1


def test_wrong_key_rejected():
    with sitl_with_gcs(speed=2.0, signing_key=KEY) as (srv, link):
        link.setup_signing(bytes(32), sign_outgoing=True)
        assert command(link, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout_s=1.0) is None
        assert not srv.fc.armed and srv.counters["bad_signature"] >= 1
