"""The bridge's channel table: for each topic its ROS type and its full ``ros2msg`` schema.

A Foxglove channel of a ROS 2 topic carries schema encoding ``ros2msg``, the schema name
``pkg/msg/Type`` and the message definition with its dependencies appended (80 ``=`` and
``MSG: dep_pkg/DepType`` before each), i.e. exactly the text the recorder writes into the MCAP
schema records (:func:`tv_bag.schema.message_definition`); messages go out as the raw CDR
bytes the subscription received (message encoding ``cdr``). So a live view and a recording
decode through the same schema, and one layout serves both.

Pure Python (no rclpy): the topic → type mapping is passed in (the node takes it from
``tv_common.topics.TOPIC_TYPES`` plus ``/diagnostics``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

from tv_bag import schema as sch

DIAGNOSTICS = "/diagnostics"
DIAGNOSTICS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"


@dataclass(frozen=True)
class ChannelSpec:
    """One channel the bridge advertises."""

    topic: str
    type_name: str  # ``pkg/msg/Type``, also the schema name
    schema: str  # ``ros2msg`` text, dependencies included
    schema_encoding: str = SCHEMA_ENCODING
    message_encoding: str = MESSAGE_ENCODING


def channel_spec(topic: str, type_name: str,
                 definition: Callable[[str], str] = sch.message_definition) -> ChannelSpec:
    """The channel of ``topic`` of type ``type_name`` (``pkg/msg/Type`` or ``pkg/Type``)."""
    name = sch.full_name(type_name)
    return ChannelSpec(topic=topic, type_name=name, schema=definition(name))


def channel_table(topic_types: Mapping[str, str],
                  definition: Callable[[str], str] = sch.message_definition) -> list[ChannelSpec]:
    """Channels of every ``topic: type`` in ``topic_types``, in its order."""
    return [channel_spec(t, tname, definition) for t, tname in topic_types.items()]


def parse_topics(entries: Iterable[str], known: Mapping[str, str]) -> tuple[dict[str, str],
                                                                            list[str]]:
    """Topic parameter entries → ``({topic: type}, [topics whose type must be discovered])``.

    An entry is ``/name`` (its type from ``known``, else discovered from the graph) or
    ``/name:pkg/msg/Type``; an empty entry is ignored, a name not starting with ``/`` is refused.
    """
    resolved: dict[str, str] = {}
    pending: list[str] = []
    for entry in entries:
        entry = entry.strip()
        if not entry:
            continue
        name, _, tname = entry.partition(":")
        if not name.startswith("/"):
            raise ValueError(f"topic {name!r} must be absolute (start with '/')")
        tname = tname or known.get(name, "")
        if tname:
            sch.split_type(tname)  # ValueError for a malformed type name
            resolved[name] = sch.full_name(tname)
        elif name not in pending:
            pending.append(name)
    return resolved, pending


def wanted(topic: str, explicit: Iterable[str], discover: bool, prefix: str = "/tv/") -> bool:
    """Whether a topic that appeared in the graph is bridged: named explicitly, or under
    ``prefix`` when discovery is on."""
    return topic in set(explicit) or (discover and topic.startswith(prefix))
