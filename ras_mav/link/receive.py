"""Receiver: the receive side of a Link, the one interface its reader thread uses.

Two reader loops drive it: `read_loop` (a wall or speed-factor clock: each datagram is
delivered stamped with the time it was read) and the lockstep Pump (link/lockstep.py: a
frame's datagrams are delivered together at the frame's end). Both call only `read` (the
next datagram's messages), `deliver` (stamp, count, and hand them to the tap and the
subscribers), `stop` (set when the link closes) and `read_error`.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterable

from ras_mav.clock import Clock
from ras_mav.link.codec import Codec
from ras_mav.link.frame import MavFrame, Message, Subscriber, Tap, frame_of
from ras_mav.link.wire import Wire


class Subscribers:
    """Thread-safe fan-out of received frames."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._subs: list[Subscriber] = []

    def add(self, callback: Subscriber) -> Callable[[], None]:
        """Add `callback`; returns the function that removes it."""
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


class Receiver:
    """Datagrams in, MavFrames out (to the tap, then the subscribers), counted."""

    def __init__(self, wire: Wire, codec: Codec, clock: Clock, tap: Tap | None = None) -> None:
        self._wire, self._codec, self._clock, self._tap = wire, codec, clock, tap
        self._subs = Subscribers()
        self._index = 0
        self.stop = threading.Event()  # set when the link closes: the reader loop returns
        self.read_error: str | None = None  # the last read failure, one line
        self.last_rx_mono_ns: int | None = None  # the newest parsed frame's time
        self.rx_count = 0  # parsed frames (BAD_DATA included)
        self.bad_count = 0  # frames that did not parse

    def subscribe(self, callback: Subscriber) -> Callable[[], None]:
        """Call `callback(frame)` for every received frame (on the reader thread); returns
        the function that unsubscribes it."""
        return self._subs.add(callback)

    def read(self, timeout_s: float) -> list[Message | bytes]:
        """The messages (and unparsed bytes) of the next datagram, [] if none arrived
        within timeout_s. Raises OSError/ValueError as the connection does."""
        data = self._wire.read(timeout_s)
        return self._codec.parse(data, self._wire.datagrams) if data else []

    def deliver(self, items: Iterable[Message | bytes], t_ns: int) -> None:
        """Stamp each received message (or run of unparsed bytes) t_ns and hand it on."""
        for item in items:
            self._deliver_one(item, t_ns)

    def read_loop(self) -> None:
        """Read and deliver until `stop`; a read error is kept in `read_error` and retried."""
        while not self.stop.is_set():
            try:
                data = self._wire.read()
            except (OSError, ValueError) as exc:
                if self.stop.is_set():
                    return
                self.read_error = str(exc)
                self._clock.sleep(0.05)
                continue
            if not data:
                if not self._wire.waits:
                    self._clock.sleep(0.005)
                continue
            t = self._clock.monotonic_ns()
            self.deliver(self._codec.parse(data, self._wire.datagrams), t)

    def _deliver_one(self, item: Message | bytes, t: int) -> None:
        if isinstance(item, bytes):
            self.bad_count += 1
            frame = frame_of(t, "rx", item, None, self._next_index())
        else:
            self.last_rx_mono_ns = t
            self.rx_count += 1
            bad = item.get_type() == "BAD_DATA"
            self.bad_count += int(bad)
            raw = bytes(item.data) if bad else bytes(item.get_msgbuf())
            frame = frame_of(t, "rx", raw, item, self._next_index())
        if self._tap is not None:
            self._tap(frame)
        self._subs.deliver(frame)

    def _next_index(self) -> int:
        index = self._index
        self._index += 1
        return index
