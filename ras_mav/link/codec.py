"""Codec: MAVLink 2 packing and parsing for the ground's one system/component.

An explicit MAVLink 2 `common` dialect object (never mavutil's environment-chosen one) packs
what the ground sends, signs it when a key is given, and parses what arrives. Its `mav` is
the encoder the facades (action, offboard, telemetry, heartbeat, params) build messages with;
it stays inside `ras_mav.link`.
"""

from __future__ import annotations

from ras_mav.link import _protocol as protocol
from ras_mav.link.frame import Message
from ras_mav.link.signing import enable_signing, key_id


class Codec:
    """Pack (advancing the sequence number) and parse datagrams; not thread-safe on its own
    (the Sender packs under its lock, the one reader thread parses)."""

    def __init__(self, sysid: int = protocol.GCS_SYSID, compid: int = protocol.GCS_COMPID,
                 signing_key: bytes | None = None) -> None:
        self.mav = protocol.MAVLINK.MAVLink(None, sysid, compid)
        self.mav.robust_parsing = True
        self.signing_key_id: str | None = None
        if signing_key is not None:
            enable_signing(self.mav, signing_key)
            self.signing_key_id = key_id(signing_key)

    def pack(self, msg: Message) -> bytes:
        """The message's bytes with the next sequence number (pack() does not advance it)."""
        buf = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf

    def parse(self, data: bytes, datagram: bool) -> list[Message | bytes]:
        """The messages in `data`; with `datagram` (UDP) first the bytes a previous datagram
        left unparsed, so each datagram is parsed on its own."""
        out: list[Message | bytes] = []
        if datagram:
            if self.mav.buf_len() == 0 and _one_frame(data):
                return [self._decode_one(data)]
            leftover = self._drop_partial()
            if leftover:
                out.append(leftover)
        out.extend(self.mav.parse_buffer(data) or [])
        return out

    def _decode_one(self, data: bytes) -> Message:
        """A datagram that is one whole MAVLink 2 frame (what a vehicle sends): decoded at
        once, as pymavlink's parse_buffer would (robust parsing: an error is BAD_DATA),
        without its byte-by-byte buffering, a good part of a lockstep flight's reader CPU."""
        mav = self.mav
        mav.total_bytes_received += len(data)
        mav.total_packets_received += 1
        buf = bytearray(data)
        try:
            return mav.decode(buf)
        except protocol.MAVLINK.MAVError as reason:
            mav.total_receive_errors += 1
            return protocol.MAVLINK.MAVLink_bad_data(buf, reason.message)

    def _drop_partial(self) -> bytes:
        """Empty pymavlink's parser buffer (a datagram ended); the bytes left in it."""
        mav = self.mav
        leftover = bytes(mav.buf[mav.buf_index:]) if mav.buf_len() > 0 else b""
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = protocol.MAVLINK.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False
        return leftover


def _one_frame(data: bytes) -> bool:
    """`data` is exactly one MAVLink 2 frame by its header (length, signature block) with no
    unknown incompatibility flag: the frames pymavlink's parser would cut out whole."""
    n = len(data)
    if n < 12 or data[0] != 0xFD or data[2] & 0xFE:
        return False
    return n == 12 + data[1] + (13 if data[2] & 0x01 else 0)


def parse_one(raw: bytes) -> Message | None:
    """The first message in raw bytes, or None if they do not parse."""
    parser = protocol.MAVLINK.MAVLink(None, protocol.GCS_SYSID, protocol.GCS_COMPID)
    parser.robust_parsing = True
    try:
        msgs = parser.parse_buffer(raw) or []
    except Exception:  # an unparsable recorded frame is still re-sent as bytes
        return None
    return msgs[0] if msgs and msgs[0].get_type() != "BAD_DATA" else None
