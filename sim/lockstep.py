"""Lockstep: the vehicle's clock advances only when the ground grants it time.

The ground drives time (see README, *Lockstep*). A grant is a COMMAND_LONG with command
MAV_CMD_USER_1 (31010) whose param1 is the vehicle time to run to, in whole milliseconds.
On a grant the SITL runs every physics tick that ends at or before that time, sends all the
telemetry due at each tick, and then a step marker: a COMMAND_ACK for command 31010,
ACCEPTED, with result_param2 = the vehicle time reached, ms. Frames received before the grant
are applied at the time the step starts. A grant for a time already reached is answered with
a marker and no step (the ground's resend after a loss, or its probe). Until the first grant
the SITL sends its time-0 telemetry once and then a marker every KEEPALIVE_WALL_S of wall
time, so that a ground that opens its port late still finds it.
"""

from __future__ import annotations

import select
import socket
import time
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mav2

from .fastframe import read_lone

if TYPE_CHECKING:
    from .server import SitlServer

LOCKSTEP_CMD = mav2.MAV_CMD_USER_1  # 31010
KEEPALIVE_WALL_S = 0.02  # marker resend while no grant comes (the ground's wait to start)
IDLE_WALL_S = 0.2  # once granted: how often an idle loop looks at its periodic work
MAX_GRANT_MS = 2**24  # param1 is a float32: whole milliseconds are exact up to here (4.6 h)
_US = (0, 1)  # a grant's target system and component: ours (1/1) or broadcast


def read_grant(data: bytes) -> tuple[float, int, int] | None:
    """(until_ms, sender sysid, compid) if `data` is exactly one valid unsigned MAVLink 2
    grant to us (length, CRC, command, target checked); None for anything else. A grant
    comes once per frame: it is read without pymavlink's generic parser (fastframe.py)."""
    frame = read_lone(data, mav2.MAVLink_command_long_message)
    if frame is None:
        return None
    (until, *_, command, target_system, target_component, _confirmation), sysid, compid = frame
    if command != LOCKSTEP_CMD or target_system not in _US or target_component not in _US:
        return None
    return until, sysid, compid


def tick_ms(physics_hz: float) -> int:
    """The physics period in whole milliseconds; ValueError if it is not one."""
    ms = 1000.0 / physics_hz
    if abs(ms - round(ms)) > 1e-9 or round(ms) < 1:
        raise ValueError(
            f"lockstep needs a physics period of whole milliseconds (--physics-hz 1000/k), "
            f"found {physics_hz:g} Hz"
        )
    return int(round(ms))


class LockstepLoop:
    """Runs the vehicle only as far as the ground grants (the server's lock held per step)."""

    def __init__(self, srv: SitlServer) -> None:
        self.srv = srv
        self.tick_ms = tick_ms(srv.config.physics_hz)
        self.granted = False  # a grant has come (keepalive markers stop)
        self.answered = False  # a grant was answered since this wake
        self.grants = 0
        self._last_marker_wall = 0.0
        self._wake_r, self._wake_w = socket.socketpair()  # stop() ends the wait at once

    @property
    def now_ms(self) -> int:
        return self.srv.physics_steps * self.tick_ms

    def run(self, stop_wall: float | None) -> None:
        srv = self.srv
        with srv._lock:
            srv._send_due()  # time 0: the first heartbeat and telemetry
            self._marker(None)
        try:
            self._serve(stop_wall)
        finally:
            self._wake_r.close()
            self._wake_w.close()

    def _serve(self, stop_wall: float | None) -> None:
        srv = self.srv
        while not srv._stop.is_set():
            if stop_wall is not None and time.monotonic() >= stop_wall:
                return
            try:
                ready, _, _ = select.select([srv._sock, self._wake_r], [], [],
                                            IDLE_WALL_S if self.granted else KEEPALIVE_WALL_S)
            except (OSError, ValueError):
                return
            if srv._sock in ready:
                # up to a grant: its marker is sent, and the ground waits for it before it
                # sends more (anything already behind it is read at the next wake)
                self.answered = False
                srv._drain(self._datagram, lambda: self.answered)
            with srv._lock:
                srv._periodic()
            if not self.granted and time.monotonic() - self._last_marker_wall >= KEEPALIVE_WALL_S:
                self._marker(None)

    def wake(self) -> None:
        try:
            self._wake_w.send(b"x")
        except OSError:
            pass

    def _datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        """A received datagram (the server's lock held): a lone unsigned grant at once,
        counted as the generic path counts it; anything else through the generic path."""
        srv = self.srv
        grant = read_grant(data) if srv.config.signing_key is None else None
        if grant is None:
            srv.rx.datagram(data, addr)
            return
        srv.count("rx_datagrams")
        srv.count("rx_frames")
        srv.learn_peer(addr)
        self.grant_to(*grant, addr)

    def grant(self, msg: mav2.MAVLink_command_long_message, addr: tuple[str, int]) -> None:
        """A grant parsed by the generic path (rx, the server's lock held)."""
        self.grant_to(msg.param1, msg.get_srcSystem(), msg.get_srcComponent(), addr)

    def grant_to(self, until: float, sysid: int, compid: int, addr: tuple[str, int]) -> None:
        """A grant to `until` ms from `addr` (the server's lock held): step, then the
        marker."""
        srv = self.srv
        self.granted = self.answered = True
        self.grants += 1
        srv.count("lockstep_grants")
        if not until == until or until < 0 or until > MAX_GRANT_MS:  # nan or out of range
            srv.count("bad_grant")
            refused = srv._tx.command_ack_encode(
                LOCKSTEP_CMD, mav2.MAV_RESULT_DENIED, 0, self.now_ms, sysid, compid
            )
            srv.send(refused, addr)
            return
        target_steps = int(until) // self.tick_ms
        while srv.physics_steps < target_steps:
            srv._physics_step()
            srv._send_due()
        self._marker(addr, sysid, compid)

    def _marker(self, addr: tuple[str, int] | None, sysid: int = 0, compid: int = 0) -> None:
        srv = self.srv
        ack = srv._tx.command_ack_encode(
            LOCKSTEP_CMD, mav2.MAV_RESULT_ACCEPTED, 0, self.now_ms, sysid, compid
        )
        srv.send(ack, addr)
        self._last_marker_wall = time.monotonic()
