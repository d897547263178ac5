"""MavFrame: one MAVLink frame as it crossed the wire, and how a frame is made from bytes."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20.common import MAVLink_message as Message  # one message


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
        """Decoded fields (pymavlink's to_dict without its type tag), or None if unparsed.

        Built here as to_dict builds it (char arrays decoded, trailing NULs cut), in one
        loop: the recorder asks this of every frame, and to_dict's call per field was a
        tenth of its CPU in a lockstep flight."""
        msg = self.msg
        if msg is None or not self.crc_ok:
            return None
        d = {}
        for name in msg._fieldnames:
            value = getattr(msg, name)
            if isinstance(value, bytes):
                value = value.decode(errors="backslashreplace").rstrip("\x00")
            d[name] = value
        return d


Tap = Callable[[MavFrame], None]  # sees every frame in and out (the recorder)
Subscriber = Callable[[MavFrame], None]  # sees every frame received (reader thread)


def frame_of(t_ns: int, direction: str, raw: bytes, msg: Message | None,
             index: int) -> MavFrame:
    """The frame of raw bytes and their parsed message (None or BAD_DATA: did not parse)."""
    if msg is None or msg.get_type() == "BAD_DATA":
        return MavFrame(t_ns, direction, raw, 0, 0, 0, -1, "BAD_DATA", False, False, index, msg)
    h = msg.get_header()
    return MavFrame(t_ns, direction, raw, h.srcSystem, h.srcComponent, h.seq, msg.get_msgId(),
                    msg.get_type(), is_signed(raw), True, index, msg)


def is_signed(raw: bytes) -> bool:
    """A MAVLink 2 frame with the SIGNED incompatibility flag (pymavlink's own flag is set
    on parsed messages only)."""
    return len(raw) > 2 and raw[0] == 0xFD and bool(raw[2] & 0x01)
