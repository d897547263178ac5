"""Seeded generator of damaged MCAP files from one good flight log (tests/test_analyze*.py).

Each kind of damage is one a log meets in practice: not a log at all, a wrong file handed
over, bytes flipped in storage or transfer. Every one must give `ras-mav analyze` exit 2
and one line on stderr. Cuts (truncation) are not here: a cut log is still analysed.
"""

from __future__ import annotations

import gzip
import random
import struct
from pathlib import Path

MAGIC = bytes([137, 77, 67, 65, 80, 48, 13, 10])
OP_CHUNK, OP_ATTACHMENT = 0x06, 0x09


def records(blob: bytes) -> list[tuple[int, int, int]]:
    """(opcode, offset of the record, length of its body) for each top-level record."""
    out, pos = [], len(MAGIC)
    while pos + 9 <= len(blob):
        op, (length,) = blob[pos], struct.unpack_from("<Q", blob, pos + 1)
        out.append((op, pos, length))
        pos += 9 + length
    return out


def _flip(blob: bytes, at: int, bit: int) -> bytes:
    b = bytearray(blob)
    b[at] ^= 1 << bit
    return bytes(b)


def damaged(good: bytes, seed: int) -> dict[str, bytes]:
    """Name -> bytes of each damaged variant of `good` (a complete flight log)."""
    rng = random.Random(seed)
    recs = records(good)
    chunks = [(p, n) for op, p, n in recs if op == OP_CHUNK]
    atts = [(p, n) for op, p, n in recs if op == OP_ATTACHMENT]
    out = {
        "empty": b"",
        "text": b"time,x,y\n0.0,1.0,2.0\n",
        "random": bytes(rng.randrange(256) for _ in range(4096)),
        "magic-only": MAGIC,
        "gzipped": gzip.compress(good, mtime=0),
        "wrong-version": good[:5] + b"1" + good[6:],
        "unknown-opcode": MAGIC + good[8:8 + 9 + records(good)[0][2]] + bytes([0x55])
        + struct.pack("<Q", 4) + b"\0\0\0\0" + good[8 + 9 + records(good)[0][2]:],
    }
    for i, (p, n) in enumerate([chunks[0], chunks[len(chunks) // 2], chunks[-1]]):
        # a bit in the compressed records (past the 8+8+8+4 header, the compression
        # string and the records length)
        (clen,) = struct.unpack_from("<I", good, p + 9 + 28)
        data_at = p + 9 + 32 + clen + 8
        end = p + 9 + n
        out[f"chunk-bitflip-{i}"] = _flip(good, rng.randrange(data_at, end), rng.randrange(8))
    p, _ = chunks[0]
    out["chunk-crc"] = _flip(good, p + 9 + 24, rng.randrange(8))  # uncompressed_crc field
    for i, (p, n) in enumerate(atts[:2]):
        # flip a byte of the attachment's data (before its trailing CRC)
        out[f"attachment-bitflip-{i}"] = _flip(good, p + 9 + n - 5 - rng.randrange(8), 0)
    return out


def write_damaged(good: Path, out_dir: Path, seed: int = 5) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, blob in damaged(good.read_bytes(), seed).items():
        path = out_dir / f"{name}.mcap"
        path.write_bytes(blob)
        paths.append(path)
    return paths
