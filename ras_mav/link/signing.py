"""MAVLink 2 signing keys for the ground side: read from a private file, never shown.

The key file holds 32 raw bytes or 64 hex digits (the same as `ras-mav sitl
--signing-key-file`). It must not be readable by group or others. Only a key id (the first
8 hex digits of SHA-256 of the key) is ever printed or logged.
"""

from __future__ import annotations

import hashlib
import stat
import time
from pathlib import Path

from ras_mav import fileio
from ras_mav.errors import UsageError

EPOCH_2015_S = 1420070400  # MAVLink signing timestamps count 10 µs since 2015-01-01 UTC


def load_key_file(path: str | Path, option: str = "--signing-key-file") -> bytes:
    path = Path(path)
    data = fileio.read_bytes(path, "key", lambda want, found: UsageError(option, want,
                                                                         f"{path}: {found}"))
    mode = path.stat().st_mode
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise UsageError(option, "a key file only its owner can read (chmod 600)",
                         f"{path} with mode {stat.filemode(mode)}")
    if len(data) == 32:
        return data
    text = data.decode("ascii", "replace").strip()
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != 32:
        raise UsageError(option, "32 raw bytes or 64 hex digits", f"{path}: {len(data)} bytes")
    return key


def key_id(key: bytes) -> str:
    return hashlib.sha256(key).hexdigest()[:8]


def timestamp_now() -> int:
    return int((time.time() - EPOCH_2015_S) * 100_000)


def enable_signing(mav: object, key: bytes, link_id: int = 0) -> None:
    """Sign every outgoing frame and accept only frames signed with `key` (pymavlink's
    MAVLink object checks signatures and rejects stale timestamps per stream)."""
    s = mav.signing  # type: ignore[attr-defined]
    s.secret_key = bytes(key)
    s.link_id = link_id
    s.timestamp = timestamp_now()
    s.sign_outgoing = True
    s.allow_unsigned_callback = lambda _mav, _msgid: False
