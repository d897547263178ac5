"""MAVLink 2 framing on the SITL's hot path, from pymavlink's own message definitions.

In lockstep the SITL's work per frame is on the critical path, and pymavlink's generic
packer and parser cost as much as the physics: a frame object and a header object per
message, a Python loop over the payload's trailing zeros, a byte-by-byte parser. For
unsigned frames of messages without array fields, `Framer.pack` writes the frame that
``MAVLink.send`` would (same bytes, same sequence number and counters) and `read_lone` reads
a datagram that is exactly one such frame, both with pymavlink's struct formats, field
orders, CRC extras and CRC. Signed links and everything else go through pymavlink as
before. tests/test_sim_fastframe.py checks both against pymavlink, byte for byte.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from operator import attrgetter
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav2

_HEADER = struct.Struct("<BBBBBBBHB")  # as pymavlink's MAVLink_header.pack (MAVLink 2)
_STX = 0xFD


def _crc_py(data: bytes) -> int:
    return int(mav2.x25crc(data).crc)


# pymavlink's CRC: its C function (fastcrc) where it has one, else its Python class
_crc16 = mav2.mcrf4xx
crc16: Callable[[bytes], int] = (lambda data: _crc16(data, 0xFFFF)) if _crc16 else _crc_py

MessageClass = type[mav2.MAVLink_message]


class _Spec:
    """What packing one message type needs: its fields in wire order, struct, CRC extra."""

    def __init__(self, cls: MessageClass) -> None:
        names = list(cls.ordered_fieldnames)
        self.fields = attrgetter(*names) if len(names) > 1 else (lambda m: (getattr(m, names[0]),))
        self.struct: struct.Struct = cls.unpacker
        self.extra = bytes((cls.crc_extra,))
        self.msgid_lo, self.msgid_hi = cls.id & 0xFFFF, cls.id >> 16


def _spec(cls: MessageClass) -> _Spec | None:
    """The packing spec, or None for a message with array (or string) fields."""
    return None if any(cls.array_lengths) else _Spec(cls)


class Framer:
    """Packs messages for one pymavlink ``MAVLink`` sender (unsigned, no send callback)."""

    def __init__(self, mav: mav2.MAVLink) -> None:
        self.mav = mav
        self._specs: dict[MessageClass, _Spec | None] = {}

    def pack(self, msg: mav2.MAVLink_message) -> bytes | None:
        """The frame ``mav.send(msg)`` would write, with the sender's sequence and counters
        advanced as it would; None (and nothing advanced) for a message it leaves to
        pymavlink."""
        cls = type(msg)
        try:
            spec = self._specs[cls]
        except KeyError:
            spec = self._specs[cls] = _spec(cls)
        if spec is None:
            return None
        payload = spec.struct.pack(*spec.fields(msg))
        # MAVLink 2 drops the payload's trailing zeros (at least one byte stays)
        payload = payload.rstrip(b"\0") or payload[:1]
        mav = self.mav
        body = _HEADER.pack(_STX, len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
                            spec.msgid_lo, spec.msgid_hi)[1:] + payload
        crc = crc16(body + spec.extra)
        frame = b"\xfd" + body + crc.to_bytes(2, "little")
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(frame)
        return frame


def read_lone(data: bytes, cls: MessageClass) -> tuple[tuple[Any, ...], int, int] | None:
    """(fields in wire order, sender sysid, compid) if `data` is exactly one valid unsigned
    MAVLink 2 frame of message `cls` (length, CRC checked; a payload shortened by MAVLink 2's
    zero trimming padded back as pymavlink does); None for anything else."""
    n = len(data)
    if n < 12 or data[0] != _STX or data[2] != 0 or n != 12 + data[1]:
        return None
    if data[7] | data[8] << 8 | data[9] << 16 != cls.id:
        return None
    fmt: struct.Struct = cls.unpacker
    if data[1] > fmt.size:
        return None
    if crc16(data[1:n - 2] + bytes((cls.crc_extra,))) != data[n - 2] | data[n - 1] << 8:
        return None
    return fmt.unpack(data[10:n - 2].ljust(fmt.size, b"\0")), data[5], data[6]
