"""Sender: the send side of a Link; thread-safe, every frame stamped right after it left."""

from __future__ import annotations

import threading

from ras_mav.clock import Clock
from ras_mav.link.codec import Codec, parse_one
from ras_mav.link.frame import MavFrame, Message, Tap, frame_of
from ras_mav.link.wire import Wire


class Sender:
    """Packs and writes messages (or recorded bytes); the tap sees every flight frame sent."""

    def __init__(self, wire: Wire, codec: Codec, clock: Clock, tap: Tap | None = None) -> None:
        self._wire, self.codec, self._clock, self._tap = wire, codec, clock, tap
        self._lock = threading.Lock()
        self._index = 0
        self.tx_count = 0

    def send(self, msg: Message) -> MavFrame:
        """Pack and send one message; returns its frame with the send time."""
        with self._lock:
            buf = self.codec.pack(msg)
            frame = self._write(buf, msg)
        self._to_tap(frame)
        return frame

    def send_raw(self, buf: bytes) -> MavFrame:
        """Write bytes as they are (a replay of recorded frames); the tap gets them as a tx
        frame (parsed where they parse, BAD_DATA where they do not)."""
        buf = bytes(buf)
        with self._lock:
            frame = self._write(buf, parse_one(buf))
        self._to_tap(frame)
        return frame

    def send_control(self, msg: Message) -> None:
        """Send a message that is not part of the flight (a lockstep grant): no frame, no
        index, not recorded."""
        with self._lock:
            self._wire.write(self.codec.pack(msg))

    def _write(self, buf: bytes, msg: Message | None) -> MavFrame:
        """Write buf (the lock held) and stamp its frame right after the bytes left."""
        self._wire.write(buf)
        frame = frame_of(self._clock.monotonic_ns(), "tx", buf, msg, self._index)
        self._index += 1
        self.tx_count += 1
        return frame

    def _to_tap(self, frame: MavFrame) -> None:
        if self._tap is not None:
            self._tap(frame)
