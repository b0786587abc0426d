"""``tv bag info``: what a recording holds, like ``ros2 bag info`` (pure Python on ``mcap``)."""

from __future__ import annotations

import datetime as dt
import os
from pathlib import Path

from mcap.reader import make_reader

from tv_bag import reader


def bag_info(path: str | Path) -> dict:
    """File size, duration, start/end, message counts, per-topic type/count/rate/serialisation,
    and the recorded ``parameters``/``summary`` metadata."""
    path = Path(path)
    reader.check_recording(path)  # RecordingError: not MCAP, or no summary (unfinished)
    with open(path, "rb") as f:
        header = make_reader(f).get_header()
    summary = reader.summary_or_none(path)
    st = summary.statistics
    start, end = st.message_start_time, st.message_end_time
    duration = (end - start) * 1e-9 if st.message_count else 0.0
    span: dict[int, list[int]] = {}
    with open(path, "rb") as f:  # per-topic first/last log time (message records only)
        for _s, ch, m in make_reader(f).iter_messages(log_time_order=False):
            s = span.setdefault(ch.id, [m.log_time, m.log_time])
            s[0], s[1] = min(s[0], m.log_time), max(s[1], m.log_time)
    topics = []
    for cid, ch in sorted(summary.channels.items(), key=lambda kv: kv[1].topic):
        sc = summary.schemas.get(ch.schema_id)
        count = st.channel_message_counts.get(cid, 0)
        first, last = span.get(cid, (0, 0))
        topics.append({
            "topic": ch.topic, "type": sc.name if sc else "", "count": count,
            # over the topic's own span (a latched or early topic does not dilute the others)
            "rate_hz": (count - 1) / ((last - first) * 1e-9) if count > 1 and last > first
            else 0.0,
            "serialization": ch.message_encoding,
            "type_hash": ch.metadata.get("topic_type_hash", ""),
            "publishers": ch.metadata.get("offered_qos_profiles", "").count("- history"),
        })
    meta = reader.read_metadata(path)
    return {
        "path": str(path), "size_bytes": os.path.getsize(path), "profile": header.profile,
        "library": header.library, "duration_s": duration, "start_ns": start, "end_ns": end,
        "messages": st.message_count, "chunks": st.chunk_count, "schemas": st.schema_count,
        "channels": st.channel_count,
        "compression": sorted({ci.compression or "none" for ci in summary.chunk_indexes}),
        "topics": topics, "parameters": reader.recorded_parameters(meta),
        "summary": reader.recorded_summary(meta),
        "metadata": sorted(meta),
    }


def _time(ns: int) -> str:
    """A time in ns: wall clock as a date, small values (sim time) as seconds."""
    if ns > 10**17:
        return dt.datetime.fromtimestamp(ns * 1e-9).isoformat(sep=" ", timespec="milliseconds") \
            + f" ({ns * 1e-9:.9f})"
    return f"{ns * 1e-9:.9f} s (sim time)"


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1024
    return str(n)


def format_info(info: dict) -> str:
    """The text ``tv bag info`` prints."""
    lines = [
        f"Files:             {info['path']}",
        f"Bag size:          {_size(info['size_bytes'])}",
        "Storage id:        mcap",
        f"Profile:           {info['profile']} ({info['library']})",
        f"Duration:          {info['duration_s']:.3f} s",
        f"Start:             {_time(info['start_ns'])}",
        f"End:               {_time(info['end_ns'])}",
        f"Messages:          {info['messages']}",
        f"Chunks:            {info['chunks']} ({', '.join(info['compression'])})",
        "Topic information:",
    ]
    width = max((len(t["topic"]) for t in info["topics"]), default=10)
    for t in info["topics"]:
        lines.append(f"  Topic: {t['topic']:<{width}} | Type: {t['type']} | Count: {t['count']} "
                     f"| Rate: {t['rate_hz']:.1f} Hz | Serialization Format: "
                     f"{t['serialization']}")
    if info["parameters"]:
        lines.append("Parameters:")
        for node, params in sorted(info["parameters"].items()):
            lines.append(f"  {node}:")
            for name, value in sorted(params.items()) if isinstance(params, dict) else []:
                lines.append(f"    {name}: {value}")
    if info["summary"]:
        lines.append("Summary:")
        for key, value in info["summary"].items():
            text = f"{value:.6g}" if isinstance(value, float) else str(value)
            lines.append(f"  {key:<20} {text}")
    return "\n".join(lines)
