"""The ground's half of the lockstep protocol (sim/README.md, *Lockstep*), on the reader thread.

Frame by frame: let the flight's threads settle on the LockstepClock, grant the vehicle the
next frame (COMMAND_LONG MAV_CMD_USER_1, param1 = the vehicle ms to run to), collect every
datagram until the vehicle's step marker (COMMAND_ACK for 31010, result_param2 = the ms
reached), then move ground time to the marker's time and deliver the frame's datagrams, in
order, stamped with it. Before the first marker the pump probes with a grant to time 0 (which
a lockstep SITL answers with a marker and no step); a vehicle that answers the probe with
UNSUPPORTED is not in lockstep. A grant without a marker is sent again every RESEND_WALL_S
(the SITL answers a repeated grant with a marker only); after STALL_WALL_S without one the
vehicle counts as gone and the clock runs on the wall (so the watchdog sees the link lost).
Grants and markers are the simulation's clock, not the flight's link: they are neither
recorded nor delivered to subscribers, nor counted as traffic from the vehicle (the log's
`lockstep` metadata counts them). The pump drives the Link's Receiver through its public
interface (`read`, `deliver`, `stop`, `read_error`) and sends grants with
`Sender.send_control_packed`.
"""

from __future__ import annotations

import struct
import time
from typing import TYPE_CHECKING, Any

from ras_mav.errors import LinkError
from ras_mav.link import _protocol as protocol
from ras_mav.lockstep import LockstepClock

if TYPE_CHECKING:
    from ras_mav.link.codec import Codec
    from ras_mav.link.receive import Receiver
    from ras_mav.link.send import Sender
    from ras_mav.link.transport import Link

LOCKSTEP_CMD = 31010  # MAV_CMD_USER_1
RESEND_WALL_S = 0.5
STALL_WALL_S = 10.0
_MSG_COMMAND_LONG = 76
_MSG_COMMAND_ACK = 77
_RESULT_ACCEPTED = 0
_COMMAND_LONG_BODY = struct.Struct("<fffffffHBBB")  # COMMAND_LONG's payload, wire order
_COMMAND_LONG_CRC_EXTRA = bytes((protocol.MAVLINK.MAVLink_command_long_message.crc_extra,))
_HEADER = struct.Struct("<BBBBBBBHB")  # MAVLink 2: magic, len, flags x2, seq, sys, comp, id
_CRC = struct.Struct("<H")


def is_control(raw: bytes) -> bool:
    """A lockstep grant or marker, from a datagram's raw MAVLink 2 bytes (the relay passes
    these untouched: they are the simulation's clock, not the link under test)."""
    if len(raw) < 12 or raw[0] != 0xFD:
        return False
    msgid = raw[7] | raw[8] << 8 | raw[9] << 16
    if msgid == _MSG_COMMAND_LONG:
        at = 28  # param1-7 (float32) come first in the wire order
    elif msgid == _MSG_COMMAND_ACK:
        at = 0
    else:
        return False
    if raw[1] < at + 2:
        return False
    return int(raw[10 + at] | raw[11 + at] << 8) == LOCKSTEP_CMD


def grant_bytes(codec: Codec, sysid: int, compid: int, confirmation: int,
                until_ms: int) -> bytes:
    """A grant's bytes, as pymavlink packs COMMAND_LONG (MAV_CMD_USER_1, param1 = until_ms)
    with the codec's next sequence number: built here with one struct for an unsigned
    link (one per frame, its pymavlink packing was a tenth of the reader's CPU), by
    pymavlink when the link signs."""
    mav = codec.mav
    if mav.signing.sign_outgoing:
        return codec.pack(mav.command_long_encode(
            sysid, compid, LOCKSTEP_CMD, confirmation, float(until_ms),
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    body = _COMMAND_LONG_BODY.pack(float(until_ms), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                   LOCKSTEP_CMD, sysid, compid, confirmation)
    body = body.rstrip(b"\0") or body[:1]  # MAVLink 2 trims the payload's trailing zeros
    head = _HEADER.pack(0xFD, len(body), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
                        _MSG_COMMAND_LONG, 0)
    crc = protocol.MAVLINK.x25crc(head[1:] + body + _COMMAND_LONG_CRC_EXTRA)
    mav.seq = (mav.seq + 1) % 256
    return head + body + _CRC.pack(crc.crc)


def wait_for_lock(link: Link, timeout_s: float) -> None:
    """Before flying on a LockstepClock: wait (wall time) for the vehicle's first step
    marker; LinkError if it refuses lockstep or none comes within timeout_s."""
    clock = link.clock
    if not isinstance(clock, LockstepClock) or clock.wait_locked(timeout_s):
        return
    why = clock.failure or f"no lockstep step marker from a vehicle within {timeout_s:g} s"
    raise LinkError(f"{link.url}: {why}")


def lockstep_line(clock: LockstepClock) -> str:
    """One line on how the lockstep went (for the operator)."""
    return (f"lockstep: {clock.frames} frames of {clock.frame_ms} ms, vehicle time "
            f"{clock.now_ms / 1000:.2f} s in {clock.wall_ground_s:.2f} s of ground work and "
            f"{clock.wall_vehicle_s:.2f} s waiting for the vehicle (wall), "
            f"{clock.resends} grants resent, {clock.state}")


def lockstep_metadata(clock: LockstepClock) -> dict[str, str]:
    """The log's `lockstep` metadata record (the grants and markers are not recorded)."""
    return {"frame_ms": str(clock.frame_ms), "frames": str(clock.frames),
            "resends": str(clock.resends), "vehicle_time_s": f"{clock.now_ms / 1000:.3f}",
            "state": clock.state}


def _marker(msg: Any) -> bool:
    return bool(msg.get_type() == "COMMAND_ACK" and msg.command == LOCKSTEP_CMD)


class Pump:
    """Runs on the Link's reader thread in place of the Receiver's plain read loop."""

    def __init__(self, rx: Receiver, tx: Sender, clock: LockstepClock) -> None:
        self.rx, self.tx, self.clock = rx, tx, clock
        self._vehicle = (0, 0)  # sysid, compid the grants go to (the marker's sender)
        self._confirmation = 0

    def run(self) -> None:
        try:
            self._run()
        except (OSError, ValueError) as exc:
            self.rx.read_error = str(exc)
            self.clock.free_run(f"read error: {exc}")
            self._free_loop()

    def _run(self) -> None:
        clock = self.clock
        got = self._first_marker()
        if got is None:
            return
        items, t_ms = got
        clock.lock(t_ms)
        self.tx.hold()  # from here on a frame's writes go out with its grant
        try:
            self._deliver(items)
            self._locked_loop()
        finally:
            self.tx.release()

    def _locked_loop(self) -> None:
        clock, stop = self.clock, self.rx.stop
        while True:
            t0 = time.monotonic()
            if not clock.settle(stop):
                return
            t1 = time.monotonic()
            target = clock.now_ms + clock.frame_ms
            frame = self._frame(target)
            clock.wall_ground_s += t1 - t0
            clock.wall_vehicle_s += time.monotonic() - t1
            if frame is None:
                if stop.is_set():
                    return
                clock.free_run(f"no step marker for {STALL_WALL_S:g} s after a grant")
                self.tx.release()
                self._free_loop()
                return
            items, t_ms = frame
            clock.advance_to(t_ms)
            self._deliver(items)

    def _first_marker(self) -> tuple[list[Any], int] | None:
        """Datagrams until the first step marker (probing once the vehicle is heard)."""
        items: list[Any] = []
        heard, last_probe = False, -1e9
        stop = self.rx.stop
        while not stop.is_set() and not self.clock.closed:
            if heard and time.monotonic() - last_probe >= RESEND_WALL_S:
                self._grant(0)
                last_probe = time.monotonic()
            for item in self.rx.read(0.05):
                heard = True
                items.append(item)
                if isinstance(item, bytes) or not _marker(item):
                    continue
                if item.result != _RESULT_ACCEPTED:
                    self.clock.fail(f"the vehicle answered the lockstep step with "
                                    f"{protocol.RESULT_NAMES.get(item.result, item.result)} "
                                    "(is it a lockstep SITL: `ras-mav sitl --lockstep`?)")
                    return None
                h = item.get_header()
                self._vehicle = (h.srcSystem, h.srcComponent)
                return items, int(item.result_param2)
        return None

    def _frame(self, target_ms: int) -> tuple[list[Any], int] | None:
        """Grant up to target_ms; the frame's datagrams and the marker's time (None: stopped
        or stalled)."""
        self._confirmation = 0
        self._grant(target_ms)
        items: list[Any] = []
        start = last = time.monotonic()
        stop, now_ms = self.rx.stop, self.clock.now_ms
        while not stop.is_set():
            for item in self.rx.read(RESEND_WALL_S):
                items.append(item)
                if (not isinstance(item, bytes) and _marker(item)
                        and item.result == _RESULT_ACCEPTED and item.result_param2 > now_ms):
                    return items, int(item.result_param2)
            wall = time.monotonic()
            if wall - start >= STALL_WALL_S:
                return None
            if wall - last >= RESEND_WALL_S:
                self.clock.resends += 1
                self._confirmation += 1
                self._grant(target_ms)
                last = wall
        return None

    def _free_loop(self) -> None:
        """After a stall: frames of FRAME_MS wall time, datagrams delivered at each end."""
        clock, stop = self.clock, self.rx.stop
        while clock.settle(stop):
            end = time.monotonic() + clock.frame_ms / 1000.0
            items: list[Any] = []
            while not stop.is_set() and time.monotonic() < end:
                items += self.rx.read(max(0.0, end - time.monotonic()))
            clock.advance_to(clock.now_ms + clock.frame_ms)
            self._deliver(items)

    def _grant(self, until_ms: int) -> None:
        sysid, compid = self._vehicle
        confirmation = self._confirmation % 256
        self.tx.send_control_packed(
            lambda codec: grant_bytes(codec, sysid, compid, confirmation, until_ms))

    def _deliver(self, items: list[Any]) -> None:
        """The frame's datagrams to the flight, stamped with its end; markers stay here."""
        self.rx.deliver([item for item in items if isinstance(item, bytes) or not _marker(item)],
                        self.clock.monotonic_ns())
