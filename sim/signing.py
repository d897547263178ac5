"""MAVLink 2 message signing: verify incoming frames, reject replays.

Verification is done here on the raw frame rather than inside pymavlink's parser so that a
frame with a bad signature can never advance a stream's timestamp (which would let a forged
frame lock out the real sender), and so each outcome is counted separately.
"""

from __future__ import annotations

import hashlib
import time

SIGNED_FLAG = 0x01
SIGNATURE_LEN = 13
EPOCH_2015_S = 1420070400
NEW_STREAM_MAX_AGE = 60 * 100_000  # one minute in 10 us units

OK = "ok"
UNSIGNED = "unsigned"
BAD_SIGNATURE = "bad_signature"
REPLAY = "replay"


def signing_timestamp_now() -> int:
    """Current MAVLink signing timestamp: 10 us units since 2015-01-01 UTC."""
    return int((time.time() - EPOCH_2015_S) * 100_000)


class SignatureVerifier:
    """Checks each received frame against one 32-byte secret key."""

    def __init__(self, key: bytes) -> None:
        if len(key) != 32:
            raise ValueError("signing key must be 32 bytes")
        self._key = bytes(key)
        self._streams: dict[tuple[int, int, int], int] = {}

    def check(self, frame: bytes) -> str:
        """Outcome for one complete MAVLink frame (as received, CRC already checked)."""
        if len(frame) < 12 + SIGNATURE_LEN or frame[0] != 0xFD or not frame[2] & SIGNED_FLAG:
            return UNSIGNED
        digest = hashlib.sha256(self._key + frame[:-6]).digest()[:6]
        if digest != frame[-6:]:
            return BAD_SIGNATURE
        link_id = frame[-13]
        stamp = int.from_bytes(frame[-12:-6], "little")
        key = (link_id, frame[5], frame[6])
        last = self._streams.get(key)
        if last is None:
            if stamp + NEW_STREAM_MAX_AGE < signing_timestamp_now():
                return REPLAY
        elif stamp <= last:
            return REPLAY
        self._streams[key] = stamp
        return OK
