"""``tv_recorder`` node: records ``/tv/*`` and ``/clock`` into an MCAP file (SPEC.md §8).

Subscriptions are created in the constructor (so the sim, waiting for its ``/tv/vehicle_state``
subscribers, starts only once the recorder listens) with ``raw=True`` and a two-argument callback
(CDR bytes + message info), and the bytes are written unchanged:

- messages are written in the order the middleware received them (``received_timestamp`` of
  the message info; each batch taken from the subscriptions is sorted by it), so the file order
  is causal across topics (the W_df of period j after the state that triggered it);
- log_time = receive time: the DDS reception time (wall clock), or under ``use_sim_time`` the
  sim time at reception, i.e. the last ``/clock`` received before the message (exact, where the
  node clock would lag behind by the executor's backlog; the node clock if ``/clock`` is not
  recorded). Before the first ``/clock`` the message's own header stamp is used, and a time of 0
  — step 0 of a sim-time run — is written as 1 ns, since 0 means "unset" to several tools;
- publish_time = the DDS source timestamp (wall clock), never 0;
- a channel is created when the first message of its topic arrives, with the publishers' offered
  QoS (``get_publishers_info_by_topic``; the contract's ``qos_for`` if none is visible) as
  rosbag2's ``offered_qos_profiles`` YAML and the ``RIHS01`` type hash from the installed type
  description (``share/<pkg>/msg/<Type>.json``; the endpoint's ``topic_type_hash`` otherwise).
  MCAP channels are immutable, so a publisher that appears later is not added to the metadata.

Metadata records: ``parameters`` — the recorder fetches every parameter of the nodes in
``parameter_nodes`` through their ``list_parameters``/``get_parameters`` services as soon as they
answer (one key per node, the value a JSON object ``{name: value}``; its own parameters under
``tv_recorder``) — and, at shutdown, ``summary`` — the SPEC §7 metrics computed from the recorded
``/tv/vehicle_state`` and ``/tv/cg_forces`` with the function ``tv bag eval`` uses
(:func:`tv_bag.evaluate.run_summary`), so the two agree by construction. Each summary
value is JSON text.

The file is finalised (last chunk, summary, statistics, footer) in ``shutdown()``, which
``run_node`` calls on SIGINT/SIGTERM. After a SIGKILL, ``tv bag recover`` completes the file; at
most the open chunk is lost: it is finalised when it reaches ``chunk_size`` bytes or every
``flush_interval`` seconds of wall time.
"""

from __future__ import annotations

import json
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from tv_bag import schema as sch
from tv_bag.collector import RunCollector
from tv_bag.evaluate import controller_array_of, run_facts, run_summary
from tv_bag.reader import PARAMETERS, SUMMARY
from tv_bag.writer import BagWriter, cdr_stamp_ns, qos_profile_yaml
from tv_common import topics
from tv_common.ros_params import Param, declare, run_node

DEFAULT_TOPICS = list(topics.TOPIC_TYPES)

PARAMS = [
    Param("output", "run.mcap", "MCAP file to write (overwritten)"),
    Param("topics", DEFAULT_TOPICS, "topics to record; 'name:pkg/msg/Type' gives the type of a "
          "topic outside the contract (else it is discovered)"),
    Param("discover", True, "also record every other /tv/* topic that appears in the graph"),
    Param("queue_depth", 1000, "history depth of each subscription", 1, 1_000_000),
    Param("chunk_size", 1 << 20, "bytes of messages per chunk before it is compressed and "
          "written", 1024, 1 << 30),
    Param("compression", "zstd", "chunk compression", choices=("zstd", "lz4", "none")),
    Param("flush_interval", 2.0, "finalise the open chunk at least this often [s] wall "
          "(bounds what a SIGKILL loses); 0 = by chunk_size only", 0.0, 3600.0),
    Param("parameter_nodes", ["tv_sim", "tv_controller", "tv_tuner"],
          "nodes whose parameters go into the 'parameters' metadata record"),
    Param("parameter_timeout", 30.0, "give up fetching parameters after [s] wall", 0.0, 3600.0),
    Param("summary", True, "write the run's metrics as a 'summary' metadata record at the end"),
]


def subscription_qos(topic: str, depth: int, offered: list[QoSProfile] | None = None) -> QoSProfile:
    """Recorder QoS: the contract's reliability/durability (or, for other topics, the most
    permissive the publishers allow, as rosbag2 adapts), a deep history and no deadline."""
    if topic in topics.TOPIC_TYPES:
        base = topics.qos_for(topic)
        rel, dur = base.reliability, base.durability
    else:
        offered = offered or []
        rel = ReliabilityPolicy.RELIABLE if offered and all(
            p.reliability == ReliabilityPolicy.RELIABLE for p in offered) \
            else ReliabilityPolicy.BEST_EFFORT
        dur = DurabilityPolicy.TRANSIENT_LOCAL if offered and all(
            p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered) \
            else DurabilityPolicy.VOLATILE
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=rel,
                      durability=dur)


def _python_value(value: object) -> object:
    from rclpy.parameter import parameter_value_to_python

    v = parameter_value_to_python(value)
    if v is not None and not isinstance(v, (str, bytes, bool, int, float)):
        v = list(v)
    return v


def _received(info: dict | None) -> int:
    return int(info.get("received_timestamp") or 0) if info else 0


class RecorderNode(Node):
    """Raw subscriptions → :class:`~tv_bag.writer.BagWriter`."""

    def __init__(self) -> None:
        super().__init__("tv_recorder")
        cfg = declare(self, PARAMS)
        self.cfg = cfg
        self.writer = BagWriter(cfg["output"], chunk_size=cfg["chunk_size"],
                                compression=cfg["compression"])
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.types: dict[str, str] = {}
        self.subs: list[tuple[str, object]] = []
        self._batch: list[tuple] = []
        self.sim_time = bool(self.get_parameter("use_sim_time").value)
        self.sim_now = 0  # last /clock received [ns] (sim time, in arrival order)
        self.pending: set[str] = set()
        for entry in cfg["topics"]:
            name, _, tname = entry.partition(":")
            tname = tname or topics.TOPIC_TYPES.get(name, "")
            if tname:
                self._subscribe(name, tname)
            else:
                self.pending.add(name)
        self.run = RunCollector(full=False)
        self._decode = {topics.VEHICLE_STATE: sch.python_type(topics.TOPIC_TYPES[
            topics.VEHICLE_STATE]), topics.CG_FORCES: sch.python_type(topics.TOPIC_TYPES[
                topics.CG_FORCES])}
        self.undecodable = 0
        self.last_flush = time.monotonic()
        if cfg["discover"] or self.pending:
            self.create_timer(0.1, self._discover, clock=self.steady)
        if cfg["flush_interval"] > 0:
            self.create_timer(min(cfg["flush_interval"], 1.0), self._maybe_flush,
                              clock=self.steady)
        self._init_parameter_fetch()
        self.get_logger().info(f"recording {sorted(self.types)} to {self.writer.path}")

    # ------------------------------------------------------------------ subscriptions
    def _subscribe(self, topic: str, type_name: str,
                   offered: list[QoSProfile] | None = None) -> None:
        self.types[topic] = sch.full_name(type_name)
        self.pending.discard(topic)
        msg_type = sch.python_type(type_name)
        sub = self.create_subscription(msg_type, topic, lambda data, info: self._batch.append(
            (_received(info), topic, data, info)),
            subscription_qos(topic, self.cfg["queue_depth"], offered), raw=True)
        self.subs.append((topic, sub))

    def drain(self, limit: int = 1000) -> int:
        """Take every waiting message of every subscription directly (no executor overhead per
        message); at most ``limit`` per subscription. Returns the number taken."""
        batch, self._batch = self._batch, []
        for topic, sub in self.subs:
            with sub.handle:
                for _ in range(limit):
                    got = sub.handle.take_message(sub.msg_type, True)
                    if got is None:
                        break
                    batch.append((_received(got[1]), topic, got[0], got[1]))
        # write in the order the middleware received the messages, across topics
        batch.sort(key=lambda m: m[0])
        for _t, topic, data, info in batch:
            self._on_message(topic, data, info)
        return len(batch)

    def _discover(self) -> None:
        for topic, tnames in self.get_topic_names_and_types():
            if topic in self.types or not tnames:
                continue
            if topic in self.pending or (self.cfg["discover"] and topic.startswith("/tv/")):
                offered = [e.qos_profile for e in self.get_publishers_info_by_topic(topic)]
                self._subscribe(topic, tnames[0], offered)
                self.get_logger().info(f"recording {topic} ({tnames[0]}), discovered")

    def _open_channel(self, topic: str) -> None:
        tname = self.types[topic]
        infos = self.get_publishers_info_by_topic(topic)
        profiles = [e.qos_profile for e in infos]
        if not profiles and topic in topics.TOPIC_TYPES:
            profiles = [topics.qos_for(topic)]
        thash = sch.type_hash(tname)
        if not thash:
            hashes = [str(e.topic_type_hash) for e in infos]
            thash = next((h for h in hashes if h.startswith("RIHS")), "")
        self.writer.add_channel(topic, tname, qos_profile_yaml(profiles), thash)

    def _on_message(self, topic: str, data: bytes, info: dict) -> None:
        if topic not in self.writer.channels:
            self._open_channel(topic)
        if topic == topics.CLOCK:
            self.sim_now = max(self.sim_now, cdr_stamp_ns(data))
        if self.sim_time:
            log_time = self.sim_now if topics.CLOCK in self.types else \
                self.get_clock().now().nanoseconds
            if log_time <= 0:
                log_time = cdr_stamp_ns(data)
        else:
            log_time = _received(info) or self.get_clock().now().nanoseconds
        log_time = max(log_time, 1)
        publish_time = int(info.get("source_timestamp") or 0) if info else 0
        if publish_time <= 0:
            publish_time = time.time_ns()
        seq = int(info.get("publication_sequence_number") or 0) if info else 0
        self.writer.write(topic, data, log_time, publish_time, seq)
        cls = self._decode.get(topic)
        if cls is not None and self.cfg["summary"]:
            try:
                self.run.add(topic, deserialize_message(data, cls))
            except Exception:  # noqa: BLE001 - recorded anyway; just not in the summary
                self.undecodable += 1

    def _maybe_flush(self) -> None:
        now = time.monotonic()
        if now - self.last_flush >= self.cfg["flush_interval"]:
            self.writer.flush_chunk()
            self.last_flush = now

    # ------------------------------------------------------------------ parameters
    def _init_parameter_fetch(self) -> None:
        from rcl_interfaces.srv import GetParameters, ListParameters

        self._srv = (ListParameters, GetParameters)
        self.node_params: dict[str, dict] = {}
        self._fetch: dict[str, dict] = {}
        for name in self.cfg["parameter_nodes"]:
            base = "/" + name.strip("/")
            self._fetch[name.strip("/")] = {
                "state": "idle",
                "list": self.create_client(ListParameters, f"{base}/list_parameters"),
                "get": self.create_client(GetParameters, f"{base}/get_parameters"),
            }
        self.params_written = False
        self._fetch_deadline = time.monotonic() + self.cfg["parameter_timeout"]
        self._fetch_timer = self.create_timer(0.05, self._fetch_step, clock=self.steady)

    def _fetch_step(self) -> None:
        list_srv, _ = self._srv
        for name, f in self._fetch.items():
            if f["state"] == "idle" and f["list"].service_is_ready():
                f["state"] = "listing"
                fut = f["list"].call_async(list_srv.Request(depth=0))
                fut.add_done_callback(lambda fu, n=name: self._on_list(n, fu))
        done = all(f["state"] == "done" for f in self._fetch.values())
        if done or time.monotonic() > self._fetch_deadline:
            self._write_parameters()

    def _on_list(self, name: str, fut: object) -> None:
        _, get_srv = self._srv
        f = self._fetch[name]
        try:
            names = list(fut.result().result.names)
        except Exception:  # noqa: BLE001 - node went away: try again
            f["state"] = "idle"
            return
        f["names"] = names
        f["state"] = "getting"
        fut2 = f["get"].call_async(get_srv.Request(names=names))
        fut2.add_done_callback(lambda fu, n=name: self._on_get(n, fu))

    def _on_get(self, name: str, fut: object) -> None:
        f = self._fetch[name]
        try:
            values = fut.result().values
        except Exception:  # noqa: BLE001
            f["state"] = "idle"
            return
        self.node_params[name] = {n: _python_value(v)
                                  for n, v in zip(f["names"], values, strict=False)}
        f["state"] = "done"

    def _own_parameters(self) -> dict:
        return {name: p.value if not isinstance(p.value, (list, tuple)) else list(p.value)
                for name, p in sorted(self._parameters.items())}

    def _write_parameters(self) -> None:
        if self.params_written:
            return
        self.params_written = True
        self._fetch_timer.cancel()
        record = {name: json.dumps(values, sort_keys=True)
                  for name, values in sorted(self.node_params.items())}
        record["tv_recorder"] = json.dumps(self._own_parameters(), sort_keys=True)
        missing = [n for n in self._fetch if n not in self.node_params]
        if missing:
            record["_missing"] = json.dumps(missing)
            self.get_logger().warning(f"no parameters from {missing}")
        self.writer.add_metadata(PARAMETERS, record)

    # ------------------------------------------------------------------ end
    def summary(self) -> dict | None:
        """The run's metrics from what was recorded (None without a state)."""
        if not self.run.states:
            return None
        c = controller_array_of(self.node_params.get("tv_controller", {}))
        return {**run_facts(self.node_params), **run_summary(self.run, c)}

    def shutdown(self) -> None:
        """Write the metadata, finalise the file (also on SIGINT/SIGTERM)."""
        if self.writer.finished:
            return
        try:
            self._write_parameters()
            if self.cfg["summary"]:
                s = self.summary()
                if s is not None:
                    self.writer.add_metadata(SUMMARY, {k: json.dumps(v) for k, v in s.items()})
        finally:
            self.writer.finish()
        counts = ", ".join(f"{t} {n}" for t, n in sorted(self.writer.counts.items()))
        self.get_logger().info(f"wrote {self.writer.messages} messages ({counts}) to "
                               f"{self.writer.path}")


def spin(node: RecorderNode, executor: object) -> int:
    """Spin until SIGINT/SIGTERM: wait on the executor, then drain the subscriptions directly.

    Runs on the Python ``SingleThreadedExecutor`` (see ``main``): rclpy 7.1's ``EventsExecutor``
    fails on a ``raw=True`` subscription with a two-argument callback (``SystemError: null
    argument to internal routine``), and the recorder needs the message info's timestamps.
    """
    import rclpy

    while rclpy.ok() and not node.stop_requested():
        executor.spin_once(timeout_sec=0.05)
        node.drain()
    node.drain()
    return 0


def main(argv: list[str] | None = None) -> int:
    """Console script ``tv_recorder``."""
    return run_node("tv_recorder", RecorderNode, spin, argv=argv, executor="single")


if __name__ == "__main__":
    raise SystemExit(main())
