"""``tv bag recover``: complete a recording that has no summary/footer (recorder killed).

The file is read with the non-seeking stream reader record by record; every record up to the
first one that cannot be read (a chunk cut off by the kill) is kept, and everything readable is
written again — header, schemas, channels, messages (in their original order), metadata,
attachments — into a complete MCAP file with chunks, message indexes and a summary with
statistics. So at most the chunk that was open when the recorder died is lost.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from tv_bag.writer import COMPRESSION, PROFILE


@dataclass
class RecoverReport:
    """What :func:`recover` found and wrote."""

    input: str
    output: str
    messages: int = 0
    channels: int = 0
    schemas: int = 0
    metadata: int = 0
    attachments: int = 0
    orphan_messages: int = 0  # messages whose channel definition was lost
    complete: bool = False    # the input already ended with a footer
    error: str = ""           # why reading stopped early ('' = clean end)
    bytes_read: int = 0
    topics: dict[str, int] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def recover(src: str | Path, dst: str | Path | None = None, chunk_size: int = 1 << 20,
            compression: str = "zstd") -> RecoverReport:
    """Rewrite ``src`` into a complete MCAP ``dst`` (default ``<src stem>.recovered.mcap``)."""
    src = Path(src)
    dst = Path(dst) if dst is not None else src.with_name(src.stem + ".recovered.mcap")
    if dst.resolve() == src.resolve():
        raise ValueError("the output must differ from the input")
    report = RecoverReport(str(src), str(dst))
    tmp = dst.with_name(dst.name + ".part")
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    topic_of: dict[int, str] = {}
    with open(src, "rb") as f, open(tmp, "wb") as out:
        writer = None
        records = StreamReader(f, skip_magic=False, validate_crcs=True).records
        while True:
            try:
                rec = next(records)
            except StopIteration:
                break
            except Exception as exc:  # noqa: BLE001 - any decode failure of the cut-off tail
                report.error = f"{type(exc).__name__}: {exc}"
                break
            if isinstance(rec, Header):
                writer = Writer(out, chunk_size=chunk_size, compression=COMPRESSION[compression])
                writer.start(profile=rec.profile or PROFILE, library=rec.library)
                continue
            if writer is None:
                raise ValueError(f"{src}: no MCAP header")
            if isinstance(rec, Schema):
                if rec.id not in schemas:
                    schemas[rec.id] = writer.register_schema(rec.name, rec.encoding, rec.data)
            elif isinstance(rec, Channel):
                if rec.id not in channels:
                    channels[rec.id] = writer.register_channel(
                        rec.topic, rec.message_encoding, schemas.get(rec.schema_id, 0),
                        dict(rec.metadata))
                    topic_of[rec.id] = rec.topic
                    report.topics.setdefault(rec.topic, 0)
            elif isinstance(rec, Message):
                cid = channels.get(rec.channel_id)
                if cid is None:
                    report.orphan_messages += 1
                    continue
                writer.add_message(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
                report.messages += 1
                report.topics[topic_of[rec.channel_id]] += 1
            elif isinstance(rec, Metadata):
                writer.add_metadata(rec.name, dict(rec.metadata))
                report.metadata += 1
            elif isinstance(rec, Attachment):
                writer.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type,
                                      rec.data)
                report.attachments += 1
            elif type(rec).__name__ == "Footer":
                report.complete = True
        report.bytes_read = f.tell()
        if writer is None:
            raise ValueError(f"{src}: not an MCAP file (no header)")
        writer.finish()
    os.replace(tmp, dst)
    report.schemas, report.channels = len(schemas), len(channels)
    return report

