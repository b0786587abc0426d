"""Reading tv recordings (pure Python on ``mcap`` + ``mcap_ros2``'s CDR decoder).

SPEC.md §8: ``mcap_ros2.reader`` warns on import, so this uses ``mcap.reader.make_reader`` with
``mcap_ros2.decoder.DecoderFactory``. Messages come in file order (the order the recorder
received them) unless ``log_time_order`` is asked for. A file without a summary (a recorder
killed with SIGKILL) is read linearly; a truncated last chunk then raises: run
``tv bag recover`` on it first.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from mcap.reader import make_reader

from tv_bag.collector import TOPICS, RunCollector

PARAMETERS = "parameters"  # metadata record: {node name: JSON object of its parameters}
SUMMARY = "summary"        # metadata record: {metric: JSON value}
MAGIC = b"\x89MCAP0\r\n"   # first (and last) bytes of every MCAP file
NO_SUMMARY = "no summary (unfinished recording?): run 'tv bag recover' on it"


class RecordingError(ValueError):
    """A file that cannot be read as a (finished) tv recording; the message names it."""


def check_recording(path: str | Path, finished: bool = True) -> None:
    """Raise `RecordingError` unless ``path`` is a readable MCAP file and, with ``finished``, one
    with a summary (the footer a recorder writes when it stops cleanly)."""
    path = Path(path)
    if path.is_dir():
        raise RecordingError(f"{path}: is a directory, not an MCAP recording")
    try:
        with open(path, "rb") as f:
            magic = f.read(len(MAGIC))
    except OSError as exc:
        raise RecordingError(f"{path}: {exc.strerror or exc}") from exc
    if magic != MAGIC:
        raise RecordingError(f"{path}: not an MCAP file (it does not start with the MCAP magic "
                             "bytes)" if magic else f"{path}: empty file, not an MCAP recording")
    if finished:
        summary = summary_or_none(path)
        if summary is None or summary.statistics is None:
            raise RecordingError(f"{path}: {NO_SUMMARY}")


@dataclass(frozen=True)
class RawMessage:
    """One recorded message: topic, type, CDR bytes and times (ns)."""

    topic: str
    type_name: str
    data: bytes
    log_time: int
    publish_time: int
    sequence: int


def _decoder_factory():
    from mcap_ros2.decoder import DecoderFactory

    return DecoderFactory()


def summary_or_none(path: str | Path):
    """The file's summary (schemas, channels, statistics, indexes), None if it has none (an
    unfinished recording: the seeking reader finds no footer)."""
    with open(path, "rb") as f:
        try:
            return make_reader(f).get_summary()
        except Exception:  # noqa: BLE001 - no/garbled footer
            return None


def iter_raw(path: str | Path, topics: Iterable[str] | None = None,
             log_time_order: bool = False) -> Iterator[RawMessage]:
    """Every message of ``topics`` (None: all) as :class:`RawMessage`."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        for sch, ch, msg in reader.iter_messages(topics=list(topics) if topics else None,
                                                 log_time_order=log_time_order):
            yield RawMessage(ch.topic, sch.name if sch else "", msg.data, msg.log_time,
                             msg.publish_time, msg.sequence)


def iter_decoded(path: str | Path, topics: Iterable[str] | None = None,
                 log_time_order: bool = False) -> Iterator[tuple[str, object, int]]:
    """``(topic, decoded message, log_time)`` for every message of ``topics`` (None: all)."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[_decoder_factory()])
        for _sch, ch, msg, dec in reader.iter_decoded_messages(
                topics=list(topics) if topics else None, log_time_order=log_time_order):
            yield ch.topic, dec, msg.log_time


def read_run(path: str | Path, full: bool = True) -> RunCollector:
    """The per-step data of a recorded run (see :class:`~.collector.RunCollector`)."""
    run = RunCollector(full=full)
    wanted = TOPICS if full else TOPICS[:2]
    for topic, msg, _t in iter_decoded(path, wanted):
        run.add(topic, msg)
    return run


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    """All metadata records of a file: ``{name: {key: value}}`` (a later record of the same
    name updates an earlier one)."""
    out: dict[str, dict[str, str]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        try:
            records = list(reader.iter_metadata())
        except Exception:  # noqa: BLE001 - no summary: scan the file linearly
            records = None
    if records is None:
        from mcap.records import Metadata
        from mcap.stream_reader import StreamReader

        records = []
        with open(path, "rb") as f:
            try:
                for rec in StreamReader(f).records:
                    if isinstance(rec, Metadata):
                        records.append(rec)
            except Exception:  # noqa: BLE001 - truncated tail: keep what was readable
                pass
    for rec in records:
        out.setdefault(rec.name, {}).update(rec.metadata)
    return out


def _loads(value: str) -> object:
    try:
        return json.loads(value)
    except ValueError:
        return value


def recorded_parameters(meta: dict[str, dict[str, str]]) -> dict[str, dict]:
    """``{node: {parameter: value}}`` from the ``parameters`` metadata record."""
    out = {}
    for node, text in meta.get(PARAMETERS, {}).items():
        value = _loads(text)
        out[node] = value if isinstance(value, dict) else {"value": value}
    return out


def recorded_summary(meta: dict[str, dict[str, str]]) -> dict:
    """The ``summary`` metadata record with its values decoded from JSON."""
    return {k: _loads(v) for k, v in meta.get(SUMMARY, {}).items()}
