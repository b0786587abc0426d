"""A minimal Foxglove WebSocket client for the tests (``websockets``, subprotocol
``foxglove.sdk.v1``), written from the protocol, independent of the SDK that serves it.

Server → client: text frames are JSON with an ``op`` (``serverInfo``, ``advertise``,
``unadvertise``, ``parameterValues``, ``status`` …); binary frames start with an opcode byte:
``0x01`` message data (uint32 subscription id, uint64 log time [ns], payload), ``0x02`` time
(uint64 [ns]); little-endian. Client → server: ``subscribe`` with ``[{id, channelId}]``,
``getParameters``.
"""

from __future__ import annotations

import json
import struct
import time
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

SUBPROTOCOL = "foxglove.sdk.v1"
OP_MESSAGE_DATA = 0x01
OP_TIME = 0x02


@dataclass
class Received:
    """Everything the client got so far."""

    server_info: dict | None = None
    channels: dict[int, dict] = field(default_factory=dict)  # channel id -> advertisement
    messages: list[tuple[int, int, bytes]] = field(default_factory=list)  # (sub, log_ns, data)
    times: list[int] = field(default_factory=list)
    parameters: list[dict] | None = None
    other: list[dict] = field(default_factory=list)


class FoxgloveClient:
    """Connects (retrying until ``timeout``), collects, subscribes by topic."""

    def __init__(self, url: str, timeout: float = 20.0) -> None:
        deadline = time.monotonic() + timeout
        self._stack = ExitStack()
        while True:
            try:
                self.ws: ClientConnection = self._stack.enter_context(
                    connect(url, subprotocols=[SUBPROTOCOL], open_timeout=2.0, max_size=None))
                break
            except (OSError, TimeoutError):
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        self.got = Received()
        self.subscriptions: dict[int, str] = {}  # subscription id -> topic

    def close(self) -> None:
        self._stack.close()

    def __enter__(self) -> FoxgloveClient:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ receive
    def poll(self, timeout: float) -> bool:
        """Handle one frame (wait at most ``timeout`` s); False on timeout or a closed socket."""
        try:
            frame = self.ws.recv(timeout=timeout)
        except TimeoutError:
            return False
        except ConnectionClosed:
            return False
        if isinstance(frame, bytes):
            op = frame[0]
            if op == OP_MESSAGE_DATA:
                sub, log_ns = struct.unpack_from("<IQ", frame, 1)
                self.got.messages.append((sub, log_ns, bytes(frame[13:])))
            elif op == OP_TIME:
                self.got.times.append(struct.unpack_from("<Q", frame, 1)[0])
            return True
        msg = json.loads(frame)
        op = msg.get("op")
        if op == "serverInfo":
            self.got.server_info = msg
        elif op == "advertise":
            for ch in msg["channels"]:
                self.got.channels[ch["id"]] = ch
        elif op == "unadvertise":
            for cid in msg["channelIds"]:
                self.got.channels.pop(cid, None)
        elif op == "parameterValues":
            self.got.parameters = msg["parameters"]
        else:
            self.got.other.append(msg)
        return True

    def wait_for(self, pred: Callable[[Received], bool], timeout: float) -> bool:
        """Handle frames until ``pred(self.got)`` or ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not pred(self.got):
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            self.poll(min(remaining, 0.2))
        return True

    # ------------------------------------------------------------------ send
    def channel(self, topic: str) -> dict:
        """The advertisement of ``topic`` (KeyError if none)."""
        for ch in self.got.channels.values():
            if ch["topic"] == topic:
                return ch
        raise KeyError(topic)

    def subscribe(self, topic: str) -> int:
        """Subscribe to the channel of ``topic``; returns the subscription id."""
        sub = len(self.subscriptions) + 1
        self.subscriptions[sub] = topic
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": sub, "channelId": self.channel(topic)["id"]}]}))
        return sub

    def get_parameters(self, names: list[str] | None = None) -> None:
        self.ws.send(json.dumps({"op": "getParameters", "parameterNames": names or [],
                                 "id": "tv-test"}))

    def payloads(self, topic: str) -> list[tuple[int, bytes]]:
        """``(log time, CDR)`` of every message received on ``topic``."""
        subs = {s for s, t in self.subscriptions.items() if t == topic}
        return [(log_ns, data) for s, log_ns, data in self.got.messages if s in subs]
