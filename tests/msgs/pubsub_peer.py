"""One side of the cross-process VehicleState test: ``pub N RATE`` or ``sub N OUT.json``.

The content of message ``step`` is a pure function of ``step`` (``expected_fields``), so the
receiver can check every value it gets without any shared state.
"""

from __future__ import annotations

import json
import sys
import time

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.task import Future

from tv_msgs.msg import VehicleState

QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)  # the contract's, publisher
# The receiver keeps 10 samples: a scheduling stall of the test process (this VM wakes timers up to
# ~50 ms late) must not count as transport loss; the publisher keeps the contract's depth 1.
RX_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
TOPIC = "/tv/vehicle_state"


def expected_fields(step: int) -> dict:
    """Field values of message ``step``."""
    return {
        "vx": 20.0 + 1e-3 * step,
        "yaw_rate": -0.5 + 1e-4 * step,
        "tire_fx": [step + 0.25, -step - 0.5, 2.0 * step, 1.0 / (step + 1)],
        "mu": 0.4,
        "terminated": step % 7 == 0,
    }


def publish(n: int, rate_hz: float) -> None:
    node = rclpy.create_node("tv_test_pub")
    pub = node.create_publisher(VehicleState, TOPIC, QOS)
    deadline = time.monotonic() + 20.0
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(0.2)  # let the subscriber's reader match too
    t0 = time.monotonic()
    for step in range(n):
        msg = VehicleState(step=step)
        for k, v in expected_fields(step).items():
            setattr(msg, k, v)
        pub.publish(msg)
        time.sleep(max(0.0, t0 + (step + 1) / rate_hz - time.monotonic()))
    time.sleep(0.5)
    node.destroy_node()


def subscribe(n: int, out: str) -> None:
    node = rclpy.create_node("tv_test_sub")
    got: dict[int, dict] = {}
    bad: list[int] = []

    def on_msg(msg: VehicleState) -> None:
        want = expected_fields(msg.step)
        have = {k: getattr(msg, k) for k in want}
        have["tire_fx"] = list(have["tire_fx"])
        (got.__setitem__(msg.step, have) if have == want else bad.append(msg.step))

    done = Future()
    last_rx = [time.monotonic()]

    def on_msg_and_check(msg: VehicleState) -> None:
        on_msg(msg)
        last_rx[0] = time.monotonic()
        if msg.step == n - 1:
            done.set_result(True)

    def watchdog() -> None:  # end 2 s after the last message, once messages flowed
        if got and time.monotonic() - last_rx[0] > 2.0 and not done.done():
            done.set_result(False)

    node.create_subscription(VehicleState, TOPIC, on_msg_and_check, RX_QOS)
    node.create_timer(0.2, watchdog)
    print("ready", flush=True)
    rclpy.spin_until_future_complete(node, done, timeout_sec=30.0)
    steps = sorted(got)
    gaps = sum(b - a - 1 for a, b in zip(steps, steps[1:], strict=False))
    with open(out, "w") as f:
        json.dump({"steps": steps, "bad": bad, "gaps": gaps}, f)
    node.destroy_node()


if __name__ == "__main__":
    rclpy.init()
    try:
        if sys.argv[1] == "pub":
            publish(int(sys.argv[2]), float(sys.argv[3]))
        else:
            subscribe(int(sys.argv[2]), sys.argv[3])
    finally:
        rclpy.try_shutdown()
