"""`--salvage OUT.mcap`: rewrite a log from a killed writer as a complete, indexed MCAP file.

The damaged file is first read by open_flight (which refuses damage that is not a cut, such
as a CRC mismatch), then walked with the mcap library's own sequential reader, which yields
every record of every complete chunk and stops at the cut. Those records are written again
with the mcap Writer, so the copy has chunk indexes, a summary and a footer, and seeking
readers (Foxglove, `mcap info`) open it. Message bytes, times and sequence numbers are kept.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from ras_mav import fileio
from ras_mav.analyze.export import write_atomic
from ras_mav.errors import LogFormatError
from ras_mav.record import open_flight


@dataclass
class SalvageResult:
    messages: int
    attachments: int
    metadata: int
    truncated: bool  # the source had no footer

    def line(self, out: Path) -> str:
        state = "repaired" if self.truncated else "rewritten (source was complete)"
        return (f"salvage: {out}: {state}, {self.messages} messages, {self.attachments} "
                f"attachments, {self.metadata} metadata records")


def salvage(src: str | Path, out: str | Path) -> SalvageResult:
    """Write every recoverable record of `src` to `out` (atomically), indexed and closed."""
    src, out = Path(src), Path(out)
    log = open_flight(src)  # raises LogFormatError for bit flips, not-MCAP, empty
    if src.resolve() == out.resolve():
        raise LogFormatError(f"{out}: the salvaged copy must not overwrite the source")
    blob = fileio.read_bytes(src, "log", lambda want, found: LogFormatError(
        f"{src}: expected {want}, found {found}"))
    buf = io.BytesIO()
    writer: Writer | None = None
    schema_map: dict[int, int] = {0: 0}
    channel_map: dict[int, int] = {}
    pending_channels: dict[int, Channel] = {}
    counts = [0, 0, 0]
    records = StreamReader(io.BytesIO(blob), validate_crcs=True).records
    try:
        for rec in records:
            if isinstance(rec, Header):
                writer = Writer(buf, compression=CompressionType.ZSTD)
                writer.start(profile=rec.profile, library=rec.library)
                continue
            if writer is None:
                raise LogFormatError(f"{src}: no MCAP header record")
            if isinstance(rec, Schema):
                if rec.id not in schema_map:
                    schema_map[rec.id] = writer.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel):
                if rec.id not in channel_map:
                    pending_channels[rec.id] = rec
            elif isinstance(rec, Message):
                cid = channel_map.get(rec.channel_id)
                if cid is None:
                    ch = pending_channels.pop(rec.channel_id)
                    cid = channel_map[rec.channel_id] = writer.register_channel(
                        ch.topic, ch.message_encoding, schema_map[ch.schema_id], ch.metadata)
                writer.add_message(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
                counts[0] += 1
            elif isinstance(rec, Attachment):
                writer.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type,
                                      rec.data)
                counts[1] += 1
            elif isinstance(rec, Metadata):
                writer.add_metadata(rec.name, dict(rec.metadata))
                counts[2] += 1
    except LogFormatError:
        raise
    except Exception:  # the cut: the sequential reader stops inside the last record
        if not log.truncated:
            raise LogFormatError(f"{src}: records after the header do not decode") from None
    if writer is None:
        raise LogFormatError(f"{src}: nothing to salvage (cut inside the header)")
    writer.finish()
    write_atomic(out, buf.getvalue())
    return SalvageResult(counts[0], counts[1], counts[2], log.truncated)
