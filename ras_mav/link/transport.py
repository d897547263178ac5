"""open_link(url) -> Link: MAVLink 2 over one pymavlink mavutil connection, every frame captured.

Link is the facade over four parts with one job each: the Wire (link/wire.py: mavutil as
the byte transport only), the Codec (link/codec.py: an explicit MAVLink 2 `common` dialect
object packs, signs and parses, so no environment variable or module global decides the
wire version), the Sender (link/send.py) and the Receiver (link/receive.py). One reader
thread drives the Receiver; every frame in and out becomes a MavFrame handed to the `tap`
(the recorder) and, if received, to subscribers. Send times are taken right after the bytes
leave, on the injected Clock. With a LockstepClock the reader thread runs the lockstep
protocol instead (link/lockstep.py): it delivers each frame's datagrams at the frame's end.
The dialect object is private to `ras_mav.link`: the facades (action, offboard, telemetry,
heartbeat, params) encode every message ras-mav sends with `Link._mav`.
"""

from __future__ import annotations

import contextlib
import socket
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink import mavutil

from ras_mav.clock import WALL, Clock
from ras_mav.errors import LinkError
from ras_mav.link import _protocol as protocol
from ras_mav.link.codec import Codec
from ras_mav.link.frame import MavFrame, Message, Subscriber, Tap
from ras_mav.link.lockstep import Pump
from ras_mav.link.receive import Receiver
from ras_mav.link.send import Sender
from ras_mav.link.urls import pymavlink_url
from ras_mav.link.wire import Wire
from ras_mav.lockstep import LockstepClock

__all__ = ["Link", "MavFrame", "Message", "Subscriber", "Tap", "open_link"]


class Link:
    """A MAVLink 2 connection with a reader thread; thread-safe `send`."""

    def __init__(self, url: str, conn: mavutil.mavfile, tap: Tap | None = None,
                 sysid: int = protocol.GCS_SYSID, compid: int = protocol.GCS_COMPID,
                 signing_key: bytes | None = None, clock: Clock = WALL) -> None:
        self.url = url
        self.clock = clock
        self._wire = Wire(conn)
        codec = Codec(sysid, compid, signing_key)
        self._mav = codec.mav  # the encoder of ras_mav.link's facades (private to link/)
        self.signing_key_id = codec.signing_key_id
        self._tx = Sender(self._wire, codec, clock, tap)
        self._rx = Receiver(self._wire, codec, clock, tap)
        reader = self._rx.read_loop
        if isinstance(clock, LockstepClock):
            reader = Pump(self._rx, self._tx, clock).run
        self._thread = threading.Thread(target=reader, name="ras-mav-link", daemon=True)
        self._thread.start()

    # -- sending -------------------------------------------------------------------------
    def send(self, msg: Message) -> MavFrame:
        """Pack and send one message; returns its frame with the send time."""
        return self._tx.send(msg)

    def send_raw(self, buf: bytes) -> MavFrame:
        """Write bytes as they are (a replay of recorded frames); the tap gets them as a tx
        frame (parsed where they parse, BAD_DATA where they do not)."""
        return self._tx.send_raw(buf)

    # -- receiving -----------------------------------------------------------------------
    def subscribe(self, callback: Subscriber) -> Callable[[], None]:
        """Call `callback(frame)` for every received frame (on the reader thread); returns
        the function that unsubscribes it."""
        return self._rx.subscribe(callback)

    def wait_for(self, predicate: Callable[[MavFrame], bool], timeout_s: float,
                 send: Message | None = None) -> MavFrame | None:
        """The first received frame for which `predicate` holds, or None after timeout_s.

        With `send`, that message is sent after subscribing, so a fast answer is not missed."""
        found: list[MavFrame] = []
        event = threading.Event()

        def check(frame: MavFrame) -> None:
            if not event.is_set() and frame.crc_ok and predicate(frame):
                found.append(frame)
                event.set()

        unsubscribe = self.subscribe(check)
        try:
            if send is not None:
                self.send(send)
            self.clock.wait(event, timeout_s)
        finally:
            unsubscribe()
        return found[0] if found else None

    def silent_for_s(self) -> float:
        """Seconds since the last received frame (inf if none yet)."""
        last = self._rx.last_rx_mono_ns
        return float("inf") if last is None else (self.clock.monotonic_ns() - last) / 1e9

    # -- counters (read on any thread) ---------------------------------------------------
    @property
    def last_rx_mono_ns(self) -> int | None:
        return self._rx.last_rx_mono_ns

    @property
    def rx_count(self) -> int:
        return self._rx.rx_count

    @property
    def bad_count(self) -> int:
        return self._rx.bad_count

    @property
    def tx_count(self) -> int:
        return self._tx.tx_count

    @property
    def read_error(self) -> str | None:
        return self._rx.read_error

    def close(self) -> None:
        self._rx.stop.set()
        if isinstance(self.clock, LockstepClock):
            self.clock.close()  # the flight is over: nothing waits for vehicle time now
        self._thread.join(2.0)
        self._wire.close()

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_link(url: str, tap: Tap | None = None, sysid: int = protocol.GCS_SYSID,
              compid: int = protocol.GCS_COMPID, signing_key: bytes | None = None,
              clock: Clock = WALL) -> Link:
    """Open a pymavlink URL (udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, serial).

    With `signing_key` every frame sent is signed and unsigned or wrongly signed frames
    received are dropped (they reach the tap as BAD_DATA, so the log counts them)."""
    url = pymavlink_url(url)  # MAVSDK-style URLs too (link/urls.py)
    forms = ("udpin:", "udpout:", "udp:", "tcp:", "tcpin:", "/dev/", "COM")
    if not url.startswith(forms):
        raise LinkError(f"{url}: expected a pymavlink URL (udpin:HOST:PORT, udpout:HOST:PORT, "
                        "tcp:HOST:PORT or a serial device)")
    if url.startswith(("udpin:", "udpout:", "udp:", "tcp:", "tcpin:")):
        host, _, port = url.split(":", 1)[1].rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise LinkError(f"{url}: expected HOST:PORT with a port in 1-65535")
        try:  # a host that does not resolve is a bad URL (2), not a silent vehicle (1)
            socket.getaddrinfo(host, int(port))
        except (OSError, UnicodeError) as exc:
            raise LinkError(f"{url}: cannot resolve host {host!r} ({_reason(exc)})") from None
    try:
        conn = mavutil.mavlink_connection(url, source_system=sysid, source_component=compid,
                                          autoreconnect=False, retries=0)
    except (OSError, ValueError, OverflowError, ImportError) as exc:
        raise LinkError(f"{url}: cannot open ({_reason(exc)})") from None
    return Link(url, conn, tap, sysid, compid, signing_key, clock)


@dataclass
class BoundUdp:
    """A UDP port bound before anyone is told it: no other process can take it in between,
    as one picked free and bound later can be. No thread runs yet, so a SITL can still be
    forked from this process (ras_mav/forked.py); `link_on` starts the link on it."""

    conn: Any  # the pymavlink connection, bound
    port: int
    url: str

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.conn.close()


def bind_udp(host: str = "127.0.0.1") -> BoundUdp:
    """Bind a UDP port the system picks (the ground's end of a fly case)."""
    try:
        conn = mavutil.mavlink_connection(f"udpin:{host}:0", source_system=protocol.GCS_SYSID,
                                          source_component=protocol.GCS_COMPID,
                                          autoreconnect=False, retries=0)
    except OSError as exc:
        raise LinkError(f"udpin:{host}:0: cannot open ({_reason(exc)})") from None
    port = int(conn.port.getsockname()[1])
    return BoundUdp(conn, port, f"udpin:{host}:{port}")


def link_on(bound: BoundUdp, tap: Tap | None = None, clock: Clock = WALL,
            signing_key: bytes | None = None) -> Link:
    """The link on a bound port (the log's endpoint names the port)."""
    return Link(bound.url, bound.conn, tap, signing_key=signing_key, clock=clock)


def _reason(exc: BaseException) -> str:
    text = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
    return text.splitlines()[0] if text else type(exc).__name__
