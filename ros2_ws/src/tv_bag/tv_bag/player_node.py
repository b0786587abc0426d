"""``tv_player`` node / ``tv bag play``: republish a recording with its original timing.

Messages are published as recorded (raw CDR bytes, ``Publisher.publish(bytes)``) at wall time
``t0 + (t − first t) / rate``. ``timing``:

- ``stamp`` (default): ``t`` = the message's header stamp (the sample time; ``/clock``: its
  value), messages sorted by it, ties in recorded order. A step's messages then go out together
  and in causal order (clock, input, state, torques, forces, W_df) although the recorder may have
  received e.g. the C.G. forces of step k after the clock of step k+1 — so a depth-1 subscriber
  never gets two states at once. Used when every played type starts with a ``std_msgs/Header``
  or a ``builtin_interfaces/Time`` (all tv types and Clock); otherwise ``log_time`` is used.
  The messages of the played topics are loaded into memory for sorting.
- ``log_time``: rosbag2's behaviour: recorded (= received) order, ``t`` = log time. QoS per
topic comes from the recorded ``offered_qos_profiles`` (reliability and durability of the
publishers, the smallest deadline; a history the middleware reported as unknown becomes keep-last
with the contract's depth), or from the contract's ``qos_for`` when the recording has none.

``/clock``: with ``clock`` (default) the recorded ``/clock`` is replayed; a recording without one
gets a ``/clock`` carrying each message's log time just before it. So a node with
``use_sim_time`` runs on the recording's time base. ``clock:=false`` publishes no ``/clock``.

``min_subscribers`` waits until ``wait_topic`` has that many subscribers (then ``start_delay``)
before the first message, so a node started next to the player misses nothing.

``answer_topic`` turns the replay into lockstep: after the ``wait_topic`` message of step k
the player waits (at most ``answer_timeout``) for a message with ``step >= k`` on the answer
topic, e.g. the controller's ``/tv/wheel_torques``, so a depth-1 subscriber under test is never
overrun, however slowly it or the machine runs (timing then follows the answers, not the clock).
"""

from __future__ import annotations

import time
from collections import Counter
from pathlib import Path

from mcap.reader import make_reader
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from tv_bag import schema as sch
from tv_bag.reader import check_recording, summary_or_none
from tv_bag.writer import INFINITE_NS, cdr_stamp_ns, parse_qos_yaml
from tv_common import topics
from tv_common.ros_params import Param, declare, run_node

PARAMS = [
    Param("input", "", "MCAP recording to play"),
    Param("rate", 1.0, "playback speed factor", 1e-3, 1e4),
    Param("topics", ["*"], "topics to play ('*': every recorded topic)"),
    Param("loop", False, "start again at the end"),
    Param("timing", "stamp", "stamp: order and time the messages by their header stamp (every "
          "played type must start with a Header/Time, else log_time is used); log_time: in "
          "recorded order at their log times (rosbag2)", choices=("stamp", "log_time")),
    Param("clock", True, "publish /clock (the recorded one, else from the log times)"),
    Param("min_subscribers", 0, "wait for this many subscribers on wait_topic", 0, 1000),
    Param("wait_topic", topics.VEHICLE_STATE, "topic whose subscribers are counted"),
    Param("start_timeout", 30.0, "give up waiting for subscribers after [s] wall", 0.0, 3600.0),
    Param("start_delay", 0.5, "settle time before the first message [s] wall", 0.0, 60.0),
    Param("max_lateness", 0.002, "a message later than this [s] wall shifts the time base "
          "instead of being followed by a burst (keeps the recorded spacing)", 0.0, 60.0),
    Param("drain_time", 0.5, "keep spinning after the last message [s] wall", 0.0, 60.0),
    Param("answer_topic", "", "lockstep replay: after each message on wait_topic (step k), wait "
          "until a message with step >= k arrives here (e.g. /tv/wheel_torques), so a node under "
          "test cannot be overrun whatever the machine's scheduling; empty: timed replay"),
    Param("answer_timeout", 1.0, "lockstep replay: wall time to wait for each answer [s]",
          0.001, 60.0),
]


def _seconds_ns(entry: dict, key: str) -> int:
    d = entry.get(key)
    if not isinstance(d, dict):
        return INFINITE_NS
    ns = int(d.get("sec", 0)) * 1_000_000_000 + int(d.get("nsec", 0))
    return min(ns, INFINITE_NS)


def playback_qos(topic: str, offered_yaml: str) -> QoSProfile:
    """Publisher QoS for ``topic`` from its recorded ``offered_qos_profiles`` text."""
    contract = topics.qos_for(topic) if topic in topics.TOPIC_TYPES else None
    try:
        entries = parse_qos_yaml(offered_yaml)
    except Exception:  # noqa: BLE001 - unreadable metadata: fall back
        entries = []
    if not entries:
        return contract or QoSProfile(depth=10)

    def name(e: dict, key: str) -> str:
        v = e.get(key, "")
        return str(v).lower() if not isinstance(v, int) else {
            "reliability": {1: "reliable", 2: "best_effort"},
            "durability": {1: "transient_local", 2: "volatile"}}.get(key, {}).get(v, "")

    reliable = all(name(e, "reliability") == "reliable" for e in entries)
    latched = all(name(e, "durability") == "transient_local" for e in entries)
    depth = max(int(e.get("depth", 0) or 0) for e in entries)
    if depth <= 0:
        depth = contract.depth if contract is not None else 10
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                     reliability=ReliabilityPolicy.RELIABLE if reliable
                     else ReliabilityPolicy.BEST_EFFORT,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                     else DurabilityPolicy.VOLATILE)
    deadline = min(_seconds_ns(e, "deadline") for e in entries)
    if 0 < deadline < INFINITE_NS:
        qos.deadline = Duration(nanoseconds=deadline)
    return qos


def has_leading_stamp(definition: str) -> bool:
    """Whether a ``ros2msg`` schema's first field is a ``Header`` or a ``Time``."""
    for line in definition.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            return line.split()[0] in ("std_msgs/Header", "Header", "builtin_interfaces/Time",
                                       "builtin_interfaces/msg/Time")
    return False


class PlayerNode(Node):
    """Recording → raw publishers."""

    def __init__(self) -> None:
        super().__init__("tv_player")
        cfg = declare(self, PARAMS)
        self.cfg = cfg
        if not cfg["input"]:
            raise ValueError("parameter 'input' (the MCAP file) is required")
        self.path = Path(cfg["input"])
        check_recording(self.path)  # RecordingError (a ValueError): not MCAP, unfinished
        summary = summary_or_none(self.path)
        wanted = set(cfg["topics"])
        play_all = "*" in wanted or not wanted
        self.channels = {}
        self.stamped = True
        self.recorded_clock = any(ch.topic == topics.CLOCK for ch in summary.channels.values())
        for ch in summary.channels.values():
            if ch.topic == topics.CLOCK:
                if not cfg["clock"]:
                    continue
            elif not (play_all or ch.topic in wanted):
                continue
            sc = summary.schemas.get(ch.schema_id)
            if sc is None or ch.message_encoding != "cdr":
                self.get_logger().warning(f"skipping {ch.topic}: no cdr/ros2msg schema")
                continue
            self.stamped = self.stamped and has_leading_stamp(sc.data.decode(errors="replace"))
            qos = playback_qos(ch.topic, ch.metadata.get("offered_qos_profiles", ""))
            pub = self.create_publisher(sch.python_type(sc.name), ch.topic, qos)
            self.channels[ch.id] = (ch.topic, pub)
        self.synthetic_clock = None
        if cfg["clock"] and not self.recorded_clock:
            self.synthetic_clock = self.create_publisher(Clock, topics.CLOCK,
                                                         topics.qos_for(topics.CLOCK))
        self.sent: Counter[str] = Counter()
        self.shifts = 0
        self.unanswered = 0
        if cfg["timing"] == "stamp" and not self.stamped:
            self.get_logger().warning("a played type has no leading header stamp: timing by "
                                      "log_time")
        self.by_stamp = cfg["timing"] == "stamp" and self.stamped
        self.answered = -1  # highest step seen on answer_topic
        self.state_type = None
        if cfg["answer_topic"]:
            self._subscribe_answers(summary)
        self.get_logger().info(f"playing {sorted(t for t, _ in self.channels.values())} from "
                               f"{self.path} at rate {cfg['rate']}")

    def _subscribe_answers(self, summary: object) -> None:
        """Subscribe to ``answer_topic`` with its recorded type; remember the played state type."""
        types = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()
                 if ch.schema_id in summary.schemas}
        topic, wait_topic = self.cfg["answer_topic"], self.cfg["wait_topic"]
        if topic not in types or wait_topic not in types:
            raise ValueError(f"answer_topic {topic!r} and wait_topic {wait_topic!r} must both be "
                             f"in the recording ({sorted(types)})")
        self.state_type = sch.python_type(types[wait_topic])

        def on_answer(msg: object) -> None:
            self.answered = max(self.answered, int(msg.step))

        self.create_subscription(sch.python_type(types[topic]), topic, on_answer,
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))

    def _await_answer(self, executor: object, data: bytes) -> bool:
        """Lockstep replay: wait for the answer to the state ``data`` (the step's other messages
        are out by then: a W_df the answer depends on must not be held back); False on stop."""
        from rclpy.serialization import deserialize_message

        step = int(deserialize_message(data, self.state_type).step)
        deadline = time.monotonic() + self.cfg["answer_timeout"]
        while self.answered < step and not self.stop_requested():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                self.unanswered += 1
                break
            executor.spin_once(timeout_sec=remaining)
        return not self.stop_requested()

    def _wait(self, executor: object, until: float) -> bool:
        """Sleep until the monotonic time ``until`` (serving the node's services in between);
        False when a stop was requested."""
        while not self.stop_requested():
            remaining = until - time.monotonic()
            if remaining <= 0:
                return True
            if remaining > 0.005:
                executor.spin_once(timeout_sec=0.0)
            time.sleep(min(remaining, 0.002))
        return False

    def wait_for_subscribers(self, executor: object) -> bool:
        need = self.cfg["min_subscribers"]
        topic = self.cfg["wait_topic"]
        deadline = time.monotonic() + self.cfg["start_timeout"]
        while need and self.count_subscribers(topic) < need:
            if time.monotonic() > deadline or self.stop_requested():
                self.get_logger().error(f"only {self.count_subscribers(topic)} of {need} "
                                        f"subscribers on {topic}")
                return False
            executor.spin_once(timeout_sec=0.05)
        return self._wait(executor, time.monotonic() + self.cfg["start_delay"])

    def play_once(self, executor: object) -> bool:
        """One pass over the file; False when stopped early."""
        rate = self.cfg["rate"]
        t0 = time.monotonic()
        first = None
        last = None
        pending = None  # lockstep replay: (state CDR, its time) awaiting the answer
        clock_msg = Clock()
        for cid, t, data in self._messages():
            entry = self.channels.get(cid)
            if entry is not None:
                lt = t if last is None else max(t, last)
                if first is None:
                    first = lt
                target = t0 + (lt - first) * 1e-9 / rate
                if not self._wait(executor, target):
                    return False
                late = time.monotonic() - target
                if late > self.cfg["max_lateness"]:
                    t0 += late  # fell behind: shift the time base rather than burst
                    self.shifts += 1
                if self.synthetic_clock is not None and lt != last:
                    clock_msg.clock.sec, clock_msg.clock.nanosec = divmod(lt, 1_000_000_000)
                    self.synthetic_clock.publish(clock_msg)
                last = lt
                topic, pub = entry
                if pending is not None and lt > pending[1]:  # the step's messages are all out
                    if not self._await_answer(executor, pending[0]):
                        return False
                    pending = None
                    t0 = time.monotonic() - (lt - first) * 1e-9 / rate  # time follows answers
                pub.publish(data)
                self.sent[topic] += 1
                if self.state_type is not None and topic == self.cfg["wait_topic"]:
                    pending = (data, lt)
        if pending is not None:
            return self._await_answer(executor, pending[0])
        return True

    def _messages(self):
        """``(channel id, time ns, CDR bytes)`` in playing order (see the module docstring)."""
        with open(self.path, "rb") as f:
            it = ((ch.id, msg.log_time, msg.data) for _s, ch, msg in
                  make_reader(f).iter_messages(log_time_order=False) if ch.id in self.channels)
            if not self.by_stamp:
                yield from it
                return
            rows = [(cdr_stamp_ns(data), i, cid, data) for i, (cid, _t, data) in enumerate(it)]
        rows.sort(key=lambda r: (r[0], r[1]))
        for stamp, _i, cid, data in rows:
            yield cid, stamp, data

    def spin(self, executor: object) -> int:
        if not self.wait_for_subscribers(executor):
            return 1
        while self.play_once(executor) and self.cfg["loop"]:
            pass
        self._wait(executor, time.monotonic() + self.cfg["drain_time"])
        self.get_logger().info("published " + ", ".join(
            f"{t} {n}" for t, n in sorted(self.sent.items())) + f"; fell behind {self.shifts} "
            f"times (> {self.cfg['max_lateness']} s)" + (
                f"; unanswered steps {self.unanswered}" if self.state_type is not None else ""))
        return 0


def main(argv: list[str] | None = None) -> int:
    """Console script ``tv_player``."""
    return run_node("tv_player", PlayerNode, lambda node, ex: node.spin(ex), argv,
                    executor="single")  # as the recorder: spun by hand, message by message


if __name__ == "__main__":
    raise SystemExit(main())
