"""Sender: the send side of a Link; thread-safe, every frame stamped right after it left.

In lockstep the Pump holds the writes made while the ground settles a frame and lets them
go, in order, right before the frame's grant (`hold`, `send_control_packed`): the vehicle
applies them at the step's start either way, and so it wakes once per frame, not once for
the setpoint and again for the grant."""

from __future__ import annotations

import threading
from collections.abc import Callable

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
        self._held: list[bytes] | None = None  # writes waiting for the next control send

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
        self.send_control_packed(lambda codec: codec.pack(msg))

    def send_control_packed(self, pack: Callable[[Codec], bytes]) -> None:
        """send_control of the bytes `pack(codec)` makes (the codec's sequence number taken
        and advanced under the send lock, as `send` does)."""
        with self._lock:
            self._let_go()
            self._wire.write(pack(self.codec))

    def hold(self) -> None:
        """From now on, keep written bytes until the next control send (or `release`)."""
        with self._lock:
            if self._held is None:
                self._held = []

    def release(self) -> None:
        """Write what is held and stop holding."""
        with self._lock:
            self._let_go()
            self._held = None

    def _let_go(self) -> None:
        if self._held:
            held, self._held = self._held, []
            for buf in held:
                self._wire.write(buf)

    def _write(self, buf: bytes, msg: Message | None) -> MavFrame:
        """Write buf (the lock held) and stamp its frame right after the bytes left (or
        were held)."""
        if self._held is not None:
            self._held.append(buf)
        else:
            self._wire.write(buf)
        frame = frame_of(self._clock.monotonic_ns(), "tx", buf, msg, self._index)
        self._index += 1
        self.tx_count += 1
        return frame

    def _to_tap(self, frame: MavFrame) -> None:
        if self._tap is not None:
            self._tap(frame)
