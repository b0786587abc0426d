"""``tv_foxglove`` node: the running graph, live in Foxglove (foxglove-sdk WebSocket server).

Every topic of the contract (``tv_common.topics.TOPIC_TYPES``: the ``/tv/*`` topics and
``/clock``) and ``/diagnostics`` is advertised at start-up with its full ``ros2msg`` schema
(:mod:`tv_foxglove.channels`, the recorder's text); with ``discover`` any other ``/tv/*`` topic
that appears later is added. Subscriptions are ``raw=True``: the CDR bytes go to the client as
they came, never decoded.

The subscriptions live on a second node, ``tv_foxglove_tap``, that no executor spins
(:class:`Tap`): a thread wakes every ``poll_interval`` (10 ms), takes whatever arrived on every
subscription (at most ``depth`` per topic), sorts it by reception time and only appends it to the
bounded drop-oldest queue of :class:`~tv_foxglove.forwarder.Forwarder`, whose own thread feeds
the SDK. So the bridge wakes 100 times a second whatever the message rate (an executor callback
per message cost a lockstep run far more CPU on two cores), and nothing on the ROS side ever
waits for a client. The node ``tv_foxglove`` itself serves the parameters, ``/diagnostics`` and
the discovery timer.

QoS: a topic the contract makes transient-local (``/tv/w_df``, ``/tv/w_df_applied``) is
subscribed reliable + transient-local, so a client sees the current weights at once; every
other topic best-effort with a short history, so no publisher ever waits for the bridge's
acknowledgements or retransmits to it — the bridge cannot slow the control loop through DDS
either. ``/diagnostics`` carries the bridge's counters (received, forwarded, dropped_oldest,
queue, client subscriptions); it is WARN while the queue drops messages.

Start-up errors (port in use, a host that is not an address of this machine, a parameter out
of range) end the node with one line on stderr and exit code 2; SIGINT/SIGTERM stop it cleanly.
"""

from __future__ import annotations

import threading

import rclpy
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from tv_bag import schema as sch
from tv_common import topics
from tv_common.diagnostics import Diagnostics
from tv_common.ros_params import Param, declare, run_node
from tv_foxglove.channels import DIAGNOSTICS, DIAGNOSTICS_TYPE, channel_spec, parse_topics, wanted
from tv_foxglove.forwarder import Forwarder

#: topic -> type of everything the graph publishes: the contract plus /diagnostics
GRAPH_TOPICS: dict[str, str] = {**topics.TOPIC_TYPES, DIAGNOSTICS: DIAGNOSTICS_TYPE}
DEFAULT_TOPICS = list(GRAPH_TOPICS)

PARAMS = [
    Param("port", 8765, "TCP port of the Foxglove WebSocket server (0: any free port)", 0, 65535),
    Param("host", "127.0.0.1", "address the server listens on (0.0.0.0: every interface, i.e. "
          "anyone who can reach this machine can watch)"),
    Param("name", "tv", "server name shown in Foxglove"),
    Param("topics", DEFAULT_TOPICS, "topics to bridge; 'name:pkg/msg/Type' gives the type of a "
          "topic outside the contract (else it is discovered)"),
    Param("discover", True, "also bridge every other /tv/* topic that appears in the graph"),
    Param("queue_size", 2000, "forwarding queue [messages]: when full, the oldest is dropped "
          "(counted as dropped_oldest in /diagnostics)", 1, 1_000_000),
    Param("depth", 100, "history depth of each (best-effort) subscription: room for a burst "
          "while the bridge is descheduled", 1, 10_000),
    Param("message_backlog", 1024, "messages the SDK buffers per client before dropping that "
          "client's oldest", 1, 1_000_000),
    Param("poll_interval", 0.01, "take what arrived on the subscriptions this often [s] (one "
          "wake-up per period, whatever the rate; the live view lags by at most this)",
          0.001, 1.0),
    Param("use_clock", True, "Foxglove time and log times from /clock (sim time); false: the "
          "wall time of reception (for a stack without /clock)"),
]


def subscription_qos(topic: str, depth: int, transient_local: bool | None = None) -> QoSProfile:
    """Bridge QoS of ``topic``: reliable + transient-local (depth 1) for a transient-local topic
    (``None``: as the contract says), else best effort with ``depth``."""
    if transient_local is None:
        transient_local = topic in topics.TOPIC_TYPES and \
            topics.qos_for(topic).durability == DurabilityPolicy.TRANSIENT_LOCAL
    if transient_local:
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.BEST_EFFORT)


def _received(info: object) -> int:
    return int(info.get("received_timestamp") or 0) if isinstance(info, dict) else 0


class Tap:
    """Raw subscriptions on a node that no executor spins, polled by a thread of their own.

    Every ``interval`` s the thread takes up to ``depth`` waiting messages of each subscription
    (``take_message``, as the recorder's drain), sorts them by reception time across topics (so
    a ``/clock`` is handled before the state published after it) and hands each to ``submit(topic,
    cdr, received_ns)``.
    """

    def __init__(self, submit: object, interval: float, depth: int) -> None:
        self.node = rclpy.create_node("tv_foxglove_tap", start_parameter_services=False)
        self.submit = submit
        self.interval = interval
        self.depth = depth
        self.subs: dict[str, object] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="tv_foxglove-tap", daemon=True)

    def subscribe(self, topic: str, type_name: str, transient_local: bool | None = None) -> None:
        """Subscribe to ``topic`` (raw CDR; QoS from :func:`subscription_qos`)."""
        sub = self.node.create_subscription(
            sch.python_type(type_name), topic, lambda _data: None,
            subscription_qos(topic, self.depth, transient_local), raw=True)
        with self._lock:
            self.subs[topic] = sub

    def start(self) -> None:
        self._thread.start()

    def take(self) -> int:
        """Take and submit what is waiting now; the number of messages."""
        with self._lock:
            subs = list(self.subs.items())
        batch = []
        for topic, sub in subs:
            with sub.handle:
                for _ in range(self.depth):
                    got = sub.handle.take_message(sub.msg_type, True)
                    if got is None:
                        break
                    batch.append((_received(got[1]), topic, got[0]))
        batch.sort(key=lambda m: m[0])
        for received, topic, data in batch:
            self.submit(topic, data, received or None)
        return len(batch)

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            self.take()

    def close(self) -> None:
        """Stop the thread, take what is left, destroy the node."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        self.take()
        self.node.destroy_node()


class BridgeNode(Node):
    """Raw subscriptions → :class:`~tv_foxglove.forwarder.Forwarder`."""

    def __init__(self) -> None:
        super().__init__("tv_foxglove")
        cfg = declare(self, PARAMS)
        self.cfg = cfg
        resolved, self.pending = parse_topics(cfg["topics"], GRAPH_TOPICS)
        specs = [channel_spec(t, tname) for t, tname in resolved.items()]
        values = {name: p.value for name, p in sorted(self._parameters.items())}
        self.forwarder = Forwarder(specs, cfg["host"], cfg["port"], name=cfg["name"],
                                   queue_size=cfg["queue_size"], use_clock=cfg["use_clock"],
                                   parameters=values, message_backlog=cfg["message_backlog"])
        self.tap = Tap(self.forwarder.submit, cfg["poll_interval"], cfg["depth"])
        for topic, tname in resolved.items():
            self.tap.subscribe(topic, tname)
        self._last_dropped = 0
        self.diagnostics = Diagnostics(self, self.forwarder.stats, self._level)
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        if cfg["discover"] or self.pending:
            self.create_timer(0.5, self._discover, clock=self.steady)
        self.tap.start()
        self.get_logger().info(f"Foxglove WebSocket server on {self.forwarder.url}: "
                               f"{len(self.tap.subs)} topics")

    def _discover(self) -> None:
        for topic, tnames in self.get_topic_names_and_types():
            if topic in self.tap.subs or not tnames:
                continue
            if not wanted(topic, self.pending, self.cfg["discover"]):
                continue
            try:
                spec = channel_spec(topic, tnames[0])
            except (OSError, ValueError, LookupError) as exc:  # type not installed here
                self.get_logger().warning(f"not bridging {topic} ({tnames[0]}): {exc}",
                                          once=True)
                continue
            offered = [e.qos_profile for e in self.get_publishers_info_by_topic(topic)]
            tl = bool(offered) and all(
                p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
            self.forwarder.add_channel(spec)
            self.tap.subscribe(topic, spec.type_name, tl)
            if topic in self.pending:
                self.pending.remove(topic)
            self.get_logger().info(f"bridging {topic} ({spec.type_name}), discovered")

    def _level(self) -> tuple[int, str]:
        dropped = self.forwarder.queue.dropped
        new, self._last_dropped = dropped - self._last_dropped, dropped
        if new > 0:
            return DiagnosticStatus.WARN, f"dropped {new} oldest messages (slow client?)"
        if self.forwarder.errors:
            return DiagnosticStatus.WARN, f"forwarding errors: {self.forwarder.last_error}"
        return DiagnosticStatus.OK, f"serving {self.forwarder.url}"

    def shutdown(self) -> None:
        """Stop the tap, the forwarding thread and the server (also on SIGINT/SIGTERM)."""
        self.tap.close()
        self.forwarder.close()
        stats = self.forwarder.stats()
        self.get_logger().info(f"forwarded {stats['forwarded']} of {stats['received']} "
                               f"messages, dropped {stats['dropped_oldest']}")


def main(argv: list[str] | None = None) -> int:
    """Console script ``tv_foxglove``."""
    return run_node("tv_foxglove", BridgeNode, argv=argv)


if __name__ == "__main__":
    raise SystemExit(main())
