"""open_link(url) -> Link: MAVLink 2 over one pymavlink mavutil connection, every frame captured.

mavutil is used only as the byte transport (its URL forms: udpin:, udpout:, tcp:, serial
device[,baud]); packing and parsing use an explicit MAVLink 2 `common` dialect object, so no
environment variable or module global decides the wire version. A reader thread parses
incoming bytes; every frame in and out becomes a MavFrame handed to the `tap` (the
recorder) and to subscribers. Send times are taken right after the bytes leave, on the
injected Clock. With a LockstepClock the reader thread runs the lockstep protocol instead
(link/lockstep.py): it delivers each frame's datagrams at the frame's end. The dialect
object is private to `ras_mav.link`: the facades (action, offboard, telemetry, heartbeat)
encode every message ras-mav sends.
"""

from __future__ import annotations

import contextlib
import socket
import threading
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20.common import MAVLink_message as Message  # one message

from ras_mav.clock import WALL, Clock
from ras_mav.errors import LinkError
from ras_mav.link import _protocol as protocol
from ras_mav.link.signing import enable_signing, key_id
from ras_mav.link.urls import pymavlink_url
from ras_mav.lockstep import LockstepClock


@dataclass
class MavFrame:
    """One MAVLink frame as it crossed the wire; `raw` is its exact bytes."""

    t_mono_ns: int
    direction: str  # "rx" or "tx"
    raw: bytes
    sysid: int
    compid: int
    seq: int
    msgid: int  # -1 for bytes that did not parse (crc_ok False)
    name: str
    signed: bool
    crc_ok: bool
    index: int = 0  # per-direction counter, ties decoded messages and setpoints to it
    # The parsed pymavlink Message; None only for bytes that did not parse (crc_ok False).
    msg: Any = field(default=None, repr=False, compare=False)

    def fields(self) -> dict[str, Any] | None:
        """Decoded fields (pymavlink's to_dict without its type tag), or None if unparsed."""
        if self.msg is None or not self.crc_ok:
            return None
        d = self.msg.to_dict()
        d.pop("mavpackettype", None)
        return d


Tap = Callable[[MavFrame], None]  # sees every frame in and out (the recorder)
Subscriber = Callable[[MavFrame], None]  # sees every frame received (reader thread)


class _Subscribers:
    """Thread-safe fan-out of received frames."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._subs: list[Subscriber] = []

    def add(self, callback: Subscriber) -> Callable[[], None]:
        with self._lock:
            self._subs.append(callback)

        def remove() -> None:
            with self._lock:
                if callback in self._subs:
                    self._subs.remove(callback)

        return remove

    def deliver(self, frame: MavFrame) -> None:
        with self._lock:
            subs = list(self._subs)
        for cb in subs:
            cb(frame)


class Link:
    """A MAVLink 2 connection with a reader thread; thread-safe `send`."""

    def __init__(self, url: str, conn: mavutil.mavfile, tap: Tap | None = None,
                 sysid: int = protocol.GCS_SYSID, compid: int = protocol.GCS_COMPID,
                 signing_key: bytes | None = None, clock: Clock = WALL) -> None:
        self.url = url
        self.clock = clock
        self._conn = conn
        self._tap = tap
        self._mav = protocol.MAVLINK.MAVLink(None, sysid, compid)
        self._mav.robust_parsing = True
        self.signing_key_id: str | None = None
        if signing_key is not None:
            enable_signing(self._mav, signing_key)
            self.signing_key_id = key_id(signing_key)
        self._send_lock = threading.Lock()
        # mavutil's UDP server adds each new sender to a set in recv() and iterates that set
        # in write(); without one lock around both, a datagram from a new address during a
        # send raised "Set changed size during iteration" (seen under the fuzz campaign).
        udp = isinstance(conn, mavutil.mavudp)
        self._conn_lock: AbstractContextManager[Any] = (
            threading.Lock() if udp else contextlib.nullcontext())
        self._subs = _Subscribers()
        self._stop = threading.Event()
        self._rx_index = 0
        self._tx_index = 0
        self.last_rx_mono_ns: int | None = None
        self.rx_count = 0
        self.tx_count = 0
        self.bad_count = 0
        self.read_error: str | None = None
        # UDP delivers whole datagrams: each is parsed on its own, so that a truncated
        # frame from anyone cannot swallow the start of the vehicle's next datagram.
        self._datagrams = udp
        reader = self._read_loop
        if isinstance(clock, LockstepClock):
            from ras_mav.link.lockstep import Pump

            reader = Pump(self, clock).run
        self._thread = threading.Thread(target=reader, name="ras-mav-link", daemon=True)
        self._thread.start()

    # -- sending -------------------------------------------------------------------------
    def send(self, msg: Message) -> MavFrame:
        """Pack and send one message; returns its frame with the send time."""
        with self._send_lock:
            buf = bytes(msg.pack(self._mav))
            self._mav.seq = (self._mav.seq + 1) % 256  # pack() does not advance it; send() does
            frame = self._write(buf, msg)
        self._deliver(frame)
        return frame

    def send_raw(self, buf: bytes) -> MavFrame:
        """Write bytes as they are (a replay of recorded frames); the tap gets them as a tx
        frame (parsed where they parse, BAD_DATA where they do not)."""
        buf = bytes(buf)
        with self._send_lock:
            frame = self._write(buf, _parse_one(buf))
        self._deliver(frame)
        return frame

    def send_control(self, msg: Message) -> None:
        """Send a message that is not part of the flight (a lockstep grant): no frame, no
        index, not recorded."""
        with self._send_lock:
            buf = bytes(msg.pack(self._mav))
            self._mav.seq = (self._mav.seq + 1) % 256
            with self._conn_lock:
                self._conn.write(buf)

    def _write(self, buf: bytes, msg: Message | None) -> MavFrame:
        """Write buf (the send lock held) and stamp its frame right after the bytes left."""
        with self._conn_lock:
            self._conn.write(buf)
        frame = _frame_of(self.clock.monotonic_ns(), "tx", buf, msg, self._tx_index)
        self._tx_index += 1
        self.tx_count += 1
        return frame

    # -- receiving -----------------------------------------------------------------------
    def subscribe(self, callback: Subscriber) -> Callable[[], None]:
        """Call `callback(frame)` for every received frame (on the reader thread); returns
        the function that unsubscribes it."""
        return self._subs.add(callback)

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
        last = self.last_rx_mono_ns
        return float("inf") if last is None else (self.clock.monotonic_ns() - last) / 1e9

    def close(self) -> None:
        self._stop.set()
        if isinstance(self.clock, LockstepClock):
            self.clock.close()  # the flight is over: nothing waits for vehicle time now
        self._thread.join(2.0)
        try:
            self._conn.close()
        except OSError:
            pass

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _deliver(self, frame: MavFrame) -> None:
        if self._tap is not None:
            self._tap(frame)
        if frame.direction == "rx":
            self._subs.deliver(frame)

    def _read_loop(self) -> None:
        conn = self._conn
        while not self._stop.is_set():
            try:
                data = _read_once(conn, self._conn_lock)
            except (OSError, ValueError) as exc:
                if self._stop.is_set():
                    return
                self.read_error = str(exc)
                self.clock.sleep(0.05)
                continue
            if not data:
                if getattr(conn, "fd", None) is None:
                    self.clock.sleep(0.005)
                continue
            t = self.clock.monotonic_ns()
            for item in self._parse_datagram(data):
                self._deliver_rx(item, t)

    def _read_datagram(self, timeout_s: float) -> bytes:
        """The next datagram (bytes read, on a stream), b"" if none within timeout_s."""
        return _read_once(self._conn, self._conn_lock, timeout_s)

    def _parse_datagram(self, data: bytes) -> list[Message | bytes]:
        """The messages in `data`, after the bytes a previous datagram left unparsed (on UDP
        each datagram is parsed on its own)."""
        out: list[Message | bytes] = []
        if self._datagrams:
            leftover = _drop_partial(self._mav)
            if leftover:
                out.append(leftover)
        out.extend(self._mav.parse_buffer(data) or [])
        return out

    def _deliver_rx(self, item: Message | bytes, t: int) -> None:
        """Deliver one received message (or unparsed bytes) stamped t."""
        if isinstance(item, bytes):
            self.bad_count += 1
            frame = _frame_of(t, "rx", item, None, self._next_rx_index())
        else:
            frame = self._rx_frame(item, t)
        self._deliver(frame)

    def _next_rx_index(self) -> int:
        index = self._rx_index
        self._rx_index += 1
        return index

    def _rx_frame(self, msg: Message, t: int) -> MavFrame:
        self.last_rx_mono_ns = t
        self.rx_count += 1
        bad = msg.get_type() == "BAD_DATA"
        self.bad_count += int(bad)
        raw = bytes(msg.data) if bad else bytes(msg.get_msgbuf())
        return _frame_of(t, "rx", raw, msg, self._next_rx_index())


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


def _frame_of(t_ns: int, direction: str, raw: bytes, msg: Message | None,
              index: int) -> MavFrame:
    """The frame of raw bytes and their parsed message (None or BAD_DATA: did not parse)."""
    if msg is None or msg.get_type() == "BAD_DATA":
        return MavFrame(t_ns, direction, raw, 0, 0, 0, -1, "BAD_DATA", False, False, index, msg)
    h = msg.get_header()
    return MavFrame(t_ns, direction, raw, h.srcSystem, h.srcComponent, h.seq, msg.get_msgId(),
                    msg.get_type(), _signed(raw), True, index, msg)


def _read_once(conn: mavutil.mavfile, lock: AbstractContextManager[Any],
               timeout_s: float = 0.05) -> bytes:
    """The bytes that arrived (one datagram on UDP), b"" if none within timeout_s."""
    if getattr(conn, "fd", None) is not None and not conn.select(timeout_s):
        return b""
    with lock:
        data = conn.recv()
    if not data:
        return b""
    return data.encode("latin-1") if isinstance(data, str) else bytes(data)


def _drop_partial(mav: Any) -> bytes:
    """Empty pymavlink's parser buffer (a datagram ended); the bytes left in it."""
    leftover = bytes(mav.buf[mav.buf_index:]) if mav.buf_len() > 0 else b""
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = protocol.MAVLINK.HEADER_LEN_V1 + 2
    mav.have_prefix_error = False
    return leftover


def _parse_one(raw: bytes) -> Message | None:
    """The first message in raw bytes, or None if they do not parse."""
    parser = protocol.MAVLINK.MAVLink(None, protocol.GCS_SYSID, protocol.GCS_COMPID)
    parser.robust_parsing = True
    try:
        msgs = parser.parse_buffer(raw) or []
    except Exception:  # an unparsable recorded frame is still re-sent as bytes
        return None
    return msgs[0] if msgs and msgs[0].get_type() != "BAD_DATA" else None


def _signed(raw: bytes) -> bool:
    """A MAVLink 2 frame with the SIGNED incompatibility flag (pymavlink's own flag is set
    on parsed messages only)."""
    return len(raw) > 2 and raw[0] == 0xFD and bool(raw[2] & 0x01)


def _reason(exc: BaseException) -> str:
    text = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
    return text.splitlines()[0] if text else type(exc).__name__
