"""A bounded, thread-safe FIFO that never blocks its producer: when full, the oldest item goes.

The bridge's ROS side only puts messages into it (:meth:`DropOldestQueue.put`: constant time, no
waiting on a slow client), and a separate thread takes batches out for the WebSocket server. A
live view prefers the newest samples, so an overflow discards the oldest one and counts it.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Generic, TypeVar

T = TypeVar("T")


class DropOldestQueue(Generic[T]):
    """FIFO of at most ``capacity`` items; :meth:`put` drops the oldest item when full.

    Counters (read them from any thread): ``put_count`` items offered, ``dropped`` items
    discarded to make room, ``high_water`` the largest length seen.
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"queue capacity must be at least 1, got {capacity}")
        self.capacity = int(capacity)
        self._items: deque[T] = deque()
        self._cond = threading.Condition(threading.Lock())
        self._closed = False
        self.put_count = 0
        self.dropped = 0
        self.high_water = 0

    def __len__(self) -> int:
        return len(self._items)

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._closed

    def put(self, item: T) -> bool:
        """Append ``item``; if the queue is full, discard the oldest first. Never blocks (beyond
        the short internal lock). Returns True when an item was dropped. Ignored after close."""
        with self._cond:
            if self._closed:
                return False
            dropped = len(self._items) >= self.capacity
            if dropped:
                self._items.popleft()
                self.dropped += 1
            self._items.append(item)
            self.put_count += 1
            self.high_water = max(self.high_water, len(self._items))
            self._cond.notify()
        return dropped

    def get_batch(self, max_items: int, timeout: float | None = None) -> list[T]:
        """Up to ``max_items`` items, oldest first; waits at most ``timeout`` s (None: until
        an item arrives or the queue is closed) for the first one. [] on timeout or close."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while not self._items and not self._closed:
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return []
                self._cond.wait(remaining)
            n = min(max_items, len(self._items))
            return [self._items.popleft() for _ in range(n)]

    def close(self) -> None:
        """Wake every waiting consumer; later puts are ignored, what is queued can still be
        taken."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
