"""``/diagnostics`` publishing shared by the tv nodes: counters and status as key/value pairs."""

from __future__ import annotations

from collections.abc import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

DIAGNOSTICS = "/diagnostics"


class Diagnostics:
    """Publishes one ``DiagnosticStatus`` for ``node`` every ``period`` seconds (node clock).

    ``values()`` returns the current counters; ``level()`` OK/WARN/ERROR (``DiagnosticStatus``).
    """

    def __init__(self, node: object, values: Callable[[], dict[str, object]],
                 level: Callable[[], tuple[int, str]] | None = None, period: float = 1.0) -> None:
        self.node = node
        self.values = values
        self.level = level or (lambda: (DiagnosticStatus.OK, "ok"))
        self.pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS, 10)
        self.timer = node.create_timer(period, self.publish)

    def publish(self) -> None:
        level, message = self.level()
        status = DiagnosticStatus(level=level, name=self.node.get_name(), message=message,
                                  hardware_id="tv")
        status.values = [KeyValue(key=k, value=str(v)) for k, v in self.values().items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(msg)
