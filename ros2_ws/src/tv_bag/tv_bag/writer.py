"""Writer of rosbag2-compatible MCAP files (pure Python on ``mcap``; no rclpy).

:class:`BagWriter` wraps :class:`mcap.writer.Writer` with the rosbag2 conventions of SPEC.md §8:
header profile ``ros2``; one ``ros2msg`` schema per type named ``pkg/msg/Type``
(:mod:`.schema`); ``cdr`` channels with ``offered_qos_profiles`` and ``topic_type_hash`` metadata;
zstd chunks with message indexes, and a summary with statistics, chunk and metadata indexes.

Crash safety: the file is written in place (as rosbag2 does) through an unbuffered file, so
every chunk, once finalised, is in the operating system's hands; a process killed with SIGKILL
leaves a file whose complete chunks are all readable (``tv bag recover`` rewrites it into a
complete file, losing at most the chunk that was still open). ``flush_chunk()`` finalises the
open chunk early (the recorder does it every ``flush_interval`` seconds).
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterable
from pathlib import Path

from mcap.writer import CompressionType, Writer

from tv_bag import schema as sch

PROFILE = "ros2"
LIBRARY = "tv_recorder (rosbag2 conventions, mcap-python)"
COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
               "none": CompressionType.NONE}
INFINITE_NS = 9223372036854775807  # RMW_DURATION_INFINITE = {9223372036 s, 854775807 ns}


class _UnbufferedFile:
    """Minimal stream for :class:`mcap.writer.Writer`: every ``write`` goes to the OS at once.

    (A ``RawIOBase`` would be wrapped in a ``BufferedWriter`` by the mcap writer, which may hold
    the tail of a finalised chunk in memory when the process is killed.)
    """

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._pos = 0

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
        self._pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


class BagWriter:
    """One MCAP recording being written. Call :meth:`finish` exactly once (it is idempotent)."""

    def __init__(self, path: str | Path, chunk_size: int = 1 << 20, compression: str = "zstd",
                 library: str = LIBRARY) -> None:
        if compression not in COMPRESSION:
            raise ValueError(f"compression must be one of {sorted(COMPRESSION)}, "
                             f"not {compression!r}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = _UnbufferedFile(self.path)
        self._writer = Writer(self._file, chunk_size=int(chunk_size),
                              compression=COMPRESSION[compression])
        self._writer.start(profile=PROFILE, library=library)
        self.schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self.bytes = 0
        self.messages = 0
        self.finished = False

    # ------------------------------------------------------------------ definitions
    def schema_id(self, type_name: str, definition: str | None = None) -> int:
        """Id of the schema of ``type_name`` (registered on first use)."""
        name = sch.full_name(type_name)
        sid = self.schemas.get(name)
        if sid is None:
            text = sch.message_definition(name) if definition is None else definition
            sid = self._writer.register_schema(name=name, encoding="ros2msg",
                                               data=text.encode())
            self.schemas[name] = sid
        return sid

    def add_channel(self, topic: str, type_name: str, offered_qos_profiles: str,
                    type_hash: str | None = None, schema_id: int | None = None,
                    message_encoding: str = "cdr") -> int:
        """Register the channel of ``topic`` (once); returns its id."""
        cid = self.channels.get(topic)
        if cid is not None:
            return cid
        sid = self.schema_id(type_name) if schema_id is None else schema_id
        thash = sch.type_hash(type_name) if type_hash is None else type_hash
        meta = {"offered_qos_profiles": offered_qos_profiles}
        if thash:
            meta["topic_type_hash"] = thash
        cid = self._writer.register_channel(topic=topic, message_encoding=message_encoding,
                                            schema_id=sid, metadata=meta)
        self.channels[topic] = cid
        self.counts[topic] = 0
        return cid

    # ------------------------------------------------------------------ data
    def write(self, topic: str, data: bytes, log_time: int, publish_time: int,
              sequence: int = 0) -> None:
        """Append one serialised message of a registered channel (times in ns, never 0)."""
        self._writer.add_message(channel_id=self.channels[topic], log_time=int(log_time),
                                 data=data, publish_time=int(publish_time),
                                 sequence=int(sequence) & 0xFFFFFFFF)
        self.counts[topic] += 1
        self.messages += 1
        self.bytes += len(data)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record (written at once, outside the chunks)."""
        self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def flush_chunk(self) -> None:
        """Finalise the open chunk now (if it holds messages) and hand it to the OS."""
        if not self.finished:
            self._writer.flush()

    def finish(self) -> None:
        """Write the last chunk, the summary (statistics, indexes) and the footer; close."""
        if self.finished:
            return
        self.finished = True
        try:
            self._writer.finish()
        finally:
            self._file.close()


# ---------------------------------------------------------------------------- QoS as rosbag2
def _policy(value: object) -> str:
    name = getattr(value, "name", None)
    return str(name if name is not None else value).lower()


def _duration(value: object) -> tuple[int, int]:
    ns = getattr(value, "nanoseconds", value)
    ns = INFINITE_NS if ns is None else int(ns)
    return divmod(ns, 1_000_000_000) if ns < INFINITE_NS else (9223372036, 854775807)


def qos_profile_yaml(profiles: Iterable[object]) -> str:
    """``offered_qos_profiles`` text as rosbag2 (Jazzy) writes it: a YAML list, one entry per
    publisher, policies as lower-case names, durations as ``{sec, nsec}``.

    ``profiles``: objects with the attributes of ``rclpy.qos.QoSProfile``.
    """
    entries = []
    for p in profiles:
        lines = [f"- history: {_policy(p.history)}", f"  depth: {int(p.depth)}",
                 f"  reliability: {_policy(p.reliability)}",
                 f"  durability: {_policy(p.durability)}"]
        for key in ("deadline", "lifespan"):
            sec, nsec = _duration(getattr(p, key))
            lines += [f"  {key}:", f"    sec: {sec}", f"    nsec: {nsec}"]
        lines.append(f"  liveliness: {_policy(p.liveliness)}")
        sec, nsec = _duration(p.liveliness_lease_duration)
        lines += ["  liveliness_lease_duration:", f"    sec: {sec}", f"    nsec: {nsec}"]
        avoid = "true" if p.avoid_ros_namespace_conventions else "false"
        lines.append(f"  avoid_ros_namespace_conventions: {avoid}")
        entries.append("\n".join(lines))
    return "\n".join(entries) if entries else "[]"


def parse_qos_yaml(text: str) -> list[dict[str, object]]:
    """The entries of an ``offered_qos_profiles`` text (either YAML form) as plain dicts."""
    import yaml

    data = yaml.safe_load(text or "[]") or []
    return [d for d in data if isinstance(d, dict)]


# ---------------------------------------------------------------------------- CDR helpers
def cdr_stamp_ns(data: bytes) -> int:
    """The leading ``builtin_interfaces/Time`` of a CDR message in ns (every tv message starts
    with ``std_msgs/Header``; ``rosgraph_msgs/Clock`` with the time itself); 0 if none."""
    if len(data) < 12 or data[0] != 0:
        return 0
    fmt = "<iI" if data[1] & 1 else ">iI"
    sec, nsec = struct.unpack_from(fmt, data, 4)
    ns = sec * 1_000_000_000 + nsec
    return ns if ns > 0 else 0
