"""Seeded hostile MAVLink datagrams for robustness tests of any MAVLink endpoint.

`hostile_datagrams(rng, n)` yields (kind, bytes) pairs cycling through the kinds below; the
same seed gives the same datagrams. Frames that parse (valid CRC) carry nonsense: random
field values of random known messages, NaN/inf/huge floats in setpoints, commands for other
systems, unknown commands and commands out of order (disarm, land, mode changes before any
arming), all from a foreign system id, so that a target that obeys one of them shows it.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

KINDS = (
    "random_bytes",  # noise
    "bad_crc",  # a valid frame with one byte flipped
    "truncated",  # a valid frame cut short
    "wrong_length",  # a header whose length does not match the payload
    "unknown_msgid",  # a well-formed v2 frame of an id no dialect knows
    "nonsense_fields",  # a known message, valid CRC, random field bytes
    "bad_floats",  # SET_POSITION_TARGET_LOCAL_NED with NaN/inf/1e12 in used fields
    "other_sysid",  # commands addressed to systems other than 1
    "unknown_command",  # COMMAND_LONG with an id nobody implements
    "out_of_order",  # disarm / land / mode / takeoff, from a stranger, at any time
    "v1_garbage",  # MAVLink 1 magic with junk
    "concatenated",  # several frames and junk in one datagram
)
# What any endpoint must reject on its own; the other kinds are well-formed commands from a
# stranger, which a PX4-like vehicle obeys unless signing is on.
MALFORMED_KINDS = tuple(k for k in KINDS if k not in ("nonsense_fields", "out_of_order"))
_FLOATS = (math.nan, math.inf, -math.inf, 1e12, -1e12, 3.4e38)
_MSG_IDS = sorted(mav2.mavlink_map)
# type_mask and the range of the x..afz fields it uses: pos+vel+acc, vel, pos, vel+acc, acc
_MASKS = ((0x0C00, 0, 9), (0x0DC7, 3, 6), (0x0DF8, 0, 3), (0x0C07, 3, 9), (0x0C3F, 6, 9))


def hostile_datagrams(rng: np.random.Generator, n: int, src_system: int = 200,
                      kinds: tuple[str, ...] = KINDS) -> Iterator[tuple[str, bytes]]:
    """n datagrams cycling through `kinds` (all by default, or e.g. MALFORMED_KINDS)."""
    mav = mav2.MAVLink(None, srcSystem=src_system, srcComponent=1)
    land = bytes(mav.command_long_encode(1, 1, mav2.MAV_CMD_NAV_LAND, 0, *[0.0] * 7).pack(mav))
    for i in range(n):
        kind = kinds[i % len(kinds)]
        yield kind, _one(kind, rng, mav, land, i)


def _one(kind: str, rng: np.random.Generator, mav, land: bytes, i: int) -> bytes:
    if kind == "random_bytes":
        return rng.bytes(int(rng.integers(1, 300)))
    if kind == "bad_crc":
        buf = bytearray(land)
        buf[int(rng.integers(10, len(buf)))] ^= int(rng.integers(1, 256))
        return bytes(buf)
    if kind == "truncated":
        return land[: int(rng.integers(1, len(land) - 1))]
    if kind == "wrong_length":
        buf = bytearray(land)
        buf[1] = (buf[1] + int(rng.integers(1, 256))) % 256  # never the true length
        return bytes(buf)
    if kind == "unknown_msgid":
        size = int(rng.integers(0, 40))
        msgid = int(rng.integers(60000, 1 << 24))
        hdr = bytes([0xFD, size, 0, 0, i & 0xFF, 7, 1, msgid & 0xFF, (msgid >> 8) & 0xFF,
                     msgid >> 16])
        return hdr + rng.bytes(size + 2)
    if kind == "nonsense_fields":
        return _nonsense(rng, mav)
    if kind == "bad_floats":  # the bad value sits in a field the type_mask says is used
        vals = [float(x) for x in rng.normal(0.0, 1.0, 11)]
        mask, first, last = _MASKS[int(rng.integers(len(_MASKS)))]
        vals[int(rng.integers(first, last))] = _FLOATS[int(rng.integers(len(_FLOATS)))]
        return bytes(mav.set_position_target_local_ned_encode(
            0, 1, 1, 1, mask, *vals).pack(mav))
    if kind == "other_sysid":
        cmd = int(rng.choice([400, 176, 21, 22]))
        return bytes(mav.command_long_encode(int(rng.integers(2, 255)), 1, cmd, 0,
                                             *rng.normal(0, 5, 7)).pack(mav))
    if kind == "unknown_command":
        return bytes(mav.command_long_encode(1, 1, int(rng.integers(30000, 31000)), 0,
                                             *rng.random(7)).pack(mav))
    if kind == "out_of_order":
        choice = int(rng.integers(4))
        params = ([0, 21196, 0, 0, 0, 0, 0], [0, 0, 0, math.nan, 0, 0, 0],
                  [1, float(rng.integers(1, 12)), float(rng.integers(0, 8)), 0, 0, 0, 0],
                  [0, 0, 0, math.nan, math.nan, math.nan, 10.0])[choice]
        cmd = (400, 21, 176, 22)[choice]
        return bytes(mav.command_long_encode(1, 1, cmd, int(rng.integers(0, 3)),
                                             *params).pack(mav))
    if kind == "v1_garbage":
        size = int(rng.integers(0, 40))
        return bytes([0xFE, size, 0, 7, 1, int(rng.integers(0, 256))]) + rng.bytes(size + 2)
    buf = bytearray(land)
    buf[-1] ^= 0x55
    return bytes(buf) + rng.bytes(20) + bytes(buf)


def _nonsense(rng: np.random.Generator, mav) -> bytes:
    """A known message id with random payload bytes, framed with the right CRC extra."""
    msgid = int(rng.choice(_MSG_IDS))
    cls = mav2.mavlink_map[msgid]
    size = int(cls.unpacker.size)
    payload = rng.bytes(size)
    seq = int(rng.integers(0, 256))
    hdr = struct.pack("<BBBBBBBHB", 0xFD, size, 0, 0, seq, mav.srcSystem, mav.srcComponent,
                      msgid & 0xFFFF, msgid >> 16)
    crc = mav2.x25crc(hdr[1:] + payload)
    crc.accumulate(bytes([cls.crc_extra]))
    return hdr + payload + struct.pack("<H", crc.crc)
