"""The Foxglove side of the bridge: WebSocket server, channels, forwarding thread, time, parameters.

:class:`Forwarder` owns a foxglove-sdk WebSocket server (subprotocol ``foxglove.sdk.v1``) on its
own SDK :class:`foxglove.Context`, one channel per :class:`~tv_foxglove.channels.ChannelSpec`
(schema encoding ``ros2msg``, message encoding ``cdr``) and a thread that takes the raw CDR
messages out of a :class:`~tv_foxglove.drop_queue.DropOldestQueue` in batches and logs them on
their channels. :meth:`Forwarder.submit` — what the ROS side calls for each message — only
appends to that queue, so a slow or stalled client can never
hold up the ROS executor (and, the bridge being a process of its own, never the control loop):
the queue drops its oldest message instead and counts it; the SDK's per-client backlog likewise
drops a slow client's oldest data.

Time (:class:`LogTime`): with ``use_clock`` every ``/clock`` message sets the server time
(Foxglove's *time* capability, ``broadcast_time``) and the log time of every message is the
last ``/clock`` received — the sim time at reception, as the recorder does under sim time; before
the first ``/clock`` a message's own header stamp is used, and 0 becomes 1 ns. A ``/clock`` that
goes backwards (a new run under a bridge left running) starts a new Foxglove session, so the app
resets its timeline. Without ``use_clock`` the log time is the wall time of reception.

Parameters: the server advertises the *parameters* capability; a client reads the values given
to :class:`Forwarder` (the node's own, read-only parameters). Setting them is refused: the
answer carries the unchanged values.

No rclpy here: the node (:mod:`tv_foxglove.node`) is a thin adapter, and this module is tested
with a real WebSocket client but without ROS.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence

import foxglove
from foxglove import Channel, Parameter, ParameterType, Schema
from foxglove.websocket import Capability, ServerListener

from tv_bag.writer import cdr_stamp_ns
from tv_foxglove.channels import ChannelSpec
from tv_foxglove.drop_queue import DropOldestQueue

CLOCK = "/clock"
BATCH = 256  # messages taken from the queue at once


class BridgeStartError(OSError):
    """The WebSocket server could not start (port in use, bad host): one clear line."""


def server_error_message(host: str, port: int, exc: BaseException) -> str:
    """A one-line explanation of why the SDK could not listen on ``host:port``."""
    text = str(exc)
    where = f"ws://{host}:{port}"
    if "already in use" in text:
        return (f"cannot listen on {where}: port {port} is already in use (another bridge or "
                f"app?); choose another port (tv launch --foxglove PORT, or -p port:=PORT)")
    if "lookup address" in text or "not known" in text:
        return f"cannot listen on {where}: host {host!r} is not a valid address or host name"
    if "assign requested address" in text:
        return (f"cannot listen on {where}: {host} is not an address of this machine "
                f"(use 127.0.0.1, 0.0.0.0 or one of its interfaces)")
    if "ermission denied" in text:
        return f"cannot listen on {where}: permission denied (ports below 1024 need root)"
    return f"cannot listen on {where}: {text.removeprefix('FoxgloveError: ')}"


def foxglove_parameters(values: Mapping[str, object],
                        names: Sequence[str] = ()) -> list[Parameter]:
    """SDK parameters of ``values`` (all of them, sorted, when ``names`` is empty; unknown names
    are left out). Floats keep their type (``1.0`` is not sent as the integer 1)."""
    out: list[Parameter] = []
    for name in names or sorted(values):
        if name not in values:
            continue
        value = values[name]
        if isinstance(value, float):
            out.append(Parameter(name, value=value, type=ParameterType.Float64))
        elif isinstance(value, (str, bytes, bool, int)) or value is None:
            out.append(Parameter(name, value=value))
        elif isinstance(value, Iterable):
            items = list(value)
            if items and all(isinstance(v, float) for v in items):
                out.append(Parameter(name, value=items, type=ParameterType.Float64Array))
            else:
                out.append(Parameter(name, value=items))
        else:
            out.append(Parameter(name, value=str(value)))
    return out


class LogTime:
    """Log time of each forwarded message and the server time (see the module docstring)."""

    def __init__(self, use_clock: bool = True) -> None:
        self.use_clock = use_clock
        self.clock_seen = False
        self.now = 0  # last /clock [ns]
        self.restarts = 0  # /clock went backwards: a new run

    def on_clock(self, data: bytes) -> tuple[int, bool]:
        """A ``/clock`` message: ``(server time [ns], went backwards)``."""
        ns = max(cdr_stamp_ns(data), 1)
        back = self.clock_seen and ns < self.now
        self.restarts += back
        self.now = ns
        self.clock_seen = True
        return ns, back

    def of(self, data: bytes, received_ns: int) -> int:
        """Log time [ns] (> 0) of a message received at wall time ``received_ns``."""
        if not self.use_clock:
            return max(received_ns, 1)
        if self.clock_seen:
            return self.now
        return max(cdr_stamp_ns(data), 1)


class _Listener(ServerListener):
    """Parameter requests and subscription counts (called on the SDK's threads)."""

    def __init__(self, parameters: Mapping[str, object]) -> None:
        self.parameters = dict(parameters)
        self.subscriptions = 0
        self.subscribed_topics: Counter[str] = Counter()
        self._lock = threading.Lock()

    def on_subscribe(self, client: object, channel: object) -> None:
        with self._lock:
            self.subscriptions += 1
            self.subscribed_topics[channel.topic] += 1

    def on_unsubscribe(self, client: object, channel: object) -> None:
        with self._lock:
            self.subscriptions = max(0, self.subscriptions - 1)
            self.subscribed_topics[channel.topic] -= 1
            if self.subscribed_topics[channel.topic] <= 0:
                del self.subscribed_topics[channel.topic]

    def on_get_parameters(self, client: object, param_names: list[str],
                          request_id: str | None = None) -> list[Parameter]:
        return foxglove_parameters(self.parameters, param_names)

    def on_set_parameters(self, client: object, parameters: list[Parameter],
                          request_id: str | None = None) -> list[Parameter]:
        # read-only: answer with the current values, unchanged
        return foxglove_parameters(self.parameters, [p.name for p in parameters])


class Forwarder:
    """WebSocket server + channels + forwarding thread (see the module docstring).

    ``parameters`` are what clients read through the parameters capability. Raises
    :class:`BridgeStartError` (an ``OSError``, one line) if the server cannot listen.
    """

    def __init__(self, specs: Iterable[ChannelSpec], host: str = "127.0.0.1", port: int = 8765,
                 *, name: str = "tv", queue_size: int = 1000, use_clock: bool = True,
                 parameters: Mapping[str, object] | None = None,
                 message_backlog: int = 1024) -> None:
        self.queue: DropOldestQueue[tuple[str, bytes, int]] = DropOldestQueue(queue_size)
        self.time = LogTime(use_clock)
        self.context = foxglove.Context()
        self.listener = _Listener(parameters or {})
        capabilities = [Capability.Parameters] + ([Capability.Time] if use_clock else [])
        try:
            self.server = foxglove.start_server(
                name=name, host=host, port=port, capabilities=capabilities,
                server_listener=self.listener, context=self.context,
                message_backlog_size=message_backlog)
        except (RuntimeError, OSError) as exc:
            raise BridgeStartError(server_error_message(host, port, exc)) from None
        self.host = host
        self.port = self.server.port
        self.channels: dict[str, Channel] = {}
        self.specs: dict[str, ChannelSpec] = {}
        self.forwarded: Counter[str] = Counter()
        self.unknown = 0  # messages of a topic without a channel (not expected)
        self.errors = 0  # SDK log calls that raised
        self.last_error = ""
        for spec in specs:
            self.add_channel(spec)
        self._thread = threading.Thread(target=self._run, name="tv_foxglove-forward",
                                        daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        """``ws://host:port`` of the server."""
        return f"ws://{self.host}:{self.port}"

    def add_channel(self, spec: ChannelSpec) -> None:
        """Advertise a channel (once per topic; clients connected now see it at once)."""
        if spec.topic in self.channels:
            return
        schema = Schema(name=spec.type_name, encoding=spec.schema_encoding,
                        data=spec.schema.encode())
        self.channels[spec.topic] = Channel(spec.topic, schema=schema,
                                            message_encoding=spec.message_encoding,
                                            context=self.context)
        self.specs[spec.topic] = spec

    def submit(self, topic: str, data: bytes, received_ns: int | None = None) -> None:
        """Queue one raw CDR message (constant time; the oldest is dropped when full)."""
        self.queue.put((topic, data, time.time_ns() if received_ns is None else received_ns))

    # ------------------------------------------------------------------ forwarding thread
    def _run(self) -> None:
        while True:
            batch = self.queue.get_batch(BATCH, timeout=0.2)
            if not batch:
                if self.queue.closed:
                    return
                continue
            for topic, data, received in batch:
                self._forward(topic, data, received)

    def _forward(self, topic: str, data: bytes, received_ns: int) -> None:
        try:
            if topic == CLOCK and self.time.use_clock:
                now, back = self.time.on_clock(data)
                if back:
                    self.server.clear_session()
                self.server.broadcast_time(now)
            channel = self.channels.get(topic)
            if channel is None:
                self.unknown += 1
                return
            channel.log(data, log_time=self.time.of(data, received_ns))
            self.forwarded[topic] += 1
        except Exception as exc:  # noqa: BLE001 - one bad message must not end the thread
            self.errors += 1
            self.last_error = f"{type(exc).__name__}: {exc}"

    # ------------------------------------------------------------------ state
    def stats(self) -> dict[str, object]:
        """Counters for ``/diagnostics``."""
        return {
            "url": self.url,
            "channels": len(self.channels),
            "client_subscriptions": self.listener.subscriptions,
            "received": self.queue.put_count,
            "forwarded": sum(self.forwarded.values()),
            "dropped_oldest": self.queue.dropped,
            "queue": len(self.queue),
            "queue_size": self.queue.capacity,
            "queue_high_water": self.queue.high_water,
            "unknown_topic": self.unknown,
            "errors": self.errors,
            "clock_restarts": self.time.restarts,
        }

    def close(self, timeout: float = 2.0) -> None:
        """Forward what is queued (within ``timeout``), stop the thread and the server."""
        self.queue.close()
        self._thread.join(timeout)
        self.server.stop()
