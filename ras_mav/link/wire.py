"""Wire: one pymavlink mavutil connection used only as bytes in and bytes out.

mavutil's URL forms (udpin:, udpout:, tcp:, serial device[,baud]) open the connection; nothing
of its packing, parsing or dialect is used. On UDP a read returns one whole datagram.
"""

from __future__ import annotations

import contextlib
import threading
from contextlib import AbstractContextManager
from typing import Any

from pymavlink import mavutil


class Wire:
    """Thread-safe reads and writes of raw bytes on one connection."""

    def __init__(self, conn: mavutil.mavfile) -> None:
        self._conn = conn
        # UDP delivers whole datagrams: each is parsed on its own (Codec.parse), so that a
        # truncated frame from anyone cannot swallow the start of the vehicle's next one.
        self.datagrams = isinstance(conn, mavutil.mavudp)
        # mavutil's UDP server adds each new sender to a set in recv() and iterates that set
        # in write(); without one lock around both, a datagram from a new address during a
        # send raised "Set changed size during iteration" (seen under the fuzz campaign).
        self._lock: AbstractContextManager[Any] = (
            threading.Lock() if self.datagrams else contextlib.nullcontext())

    @property
    def waits(self) -> bool:
        """`read` waits up to its timeout for data (False: a connection without a file
        descriptor returns at once, and a reader loop must pause itself)."""
        return getattr(self._conn, "fd", None) is not None

    def write(self, buf: bytes) -> None:
        with self._lock:
            self._conn.write(buf)

    def read(self, timeout_s: float = 0.05) -> bytes:
        """The bytes that arrived (one datagram on UDP), b"" if none within timeout_s.

        On UDP (a non-blocking socket) a datagram already queued is taken without a select
        first: in lockstep a frame's datagrams arrive together, and a select per datagram
        was most of the reader's system time."""
        data: Any = b""
        if self.datagrams:
            with self._lock:
                data = self._conn.recv()
        if not data:
            if self.waits and not self._conn.select(timeout_s):
                return b""
            with self._lock:
                data = self._conn.recv()
        if not data:
            return b""
        return data.encode("latin-1") if isinstance(data, str) else bytes(data)

    def close(self) -> None:
        try:
            self._conn.close()
        except OSError:
            pass
