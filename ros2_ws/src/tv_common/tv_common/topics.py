"""The ROS 2 topic contract of SPEC.md §2: names, QoS profiles and validation of received messages.

Shared by every node of the graph (sim, controller, tuner, recorder, player). Nodes subscribe
with ``raw=True`` and decode through :class:`Inbox`, so a truncated or malformed CDR payload, a
non-finite value or an impossible array length is rejected, counted and logged at most once per
second, and never raises into the executor.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.serialization import deserialize_message

DRIVER_INPUT = "/tv/driver_input"
VEHICLE_STATE = "/tv/vehicle_state"
WHEEL_TORQUES = "/tv/wheel_torques"
CG_FORCES = "/tv/cg_forces"
W_DF = "/tv/w_df"
W_DF_APPLIED = "/tv/w_df_applied"
CLOCK = "/clock"

#: topic -> ROS type name, the order in which the recorder lists them
TOPIC_TYPES: dict[str, str] = {
    DRIVER_INPUT: "tv_msgs/msg/DriverInput",
    VEHICLE_STATE: "tv_msgs/msg/VehicleState",
    WHEEL_TORQUES: "tv_msgs/msg/WheelTorques",
    CG_FORCES: "tv_msgs/msg/CgForces",
    W_DF: "tv_msgs/msg/ControlWeights",
    CLOCK: "rosgraph_msgs/msg/Clock",
    W_DF_APPLIED: "tv_msgs/msg/ControlWeights",
}


def qos_for(topic: str, control_period: float = 0.01) -> QoSProfile:
    """QoS profile of ``topic`` (SPEC.md §2); deadlines are 3 control periods [s]."""
    reliable = {"reliability": ReliabilityPolicy.RELIABLE, "history": HistoryPolicy.KEEP_LAST}
    if topic in (VEHICLE_STATE, WHEEL_TORQUES):
        return QoSProfile(depth=1, deadline=Duration(seconds=3 * control_period), **reliable)
    if topic == DRIVER_INPUT:
        return QoSProfile(depth=1, **reliable)
    if topic == CG_FORCES:
        return QoSProfile(depth=10, **reliable)
    if topic in (W_DF, W_DF_APPLIED):
        return QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, **reliable)
    if topic == CLOCK:
        return QoSProfile(
            depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST
        )
    raise KeyError(f"not a topic of the tv contract: {topic!r}")


class InvalidMessage(ValueError):
    """A received message that violates the contract (the text says which field and why)."""


def check_array(msg: object, name: str, length: int) -> np.ndarray:
    """Field ``name`` of ``msg`` as a float64 array of exactly ``length`` finite values."""
    value = np.asarray(getattr(msg, name), dtype=np.float64)
    if value.shape != (length,):
        raise InvalidMessage(f"{name} has {value.size} values, expected {length}")
    if not np.all(np.isfinite(value)):
        raise InvalidMessage(f"{name} is not finite: {value.tolist()}")
    return value


def check_scalars(msg: object, *names: str) -> None:
    """Raise :class:`InvalidMessage` unless every float field in ``names`` is finite."""
    for name in names:
        value = getattr(msg, name)
        if not math.isfinite(value):
            raise InvalidMessage(f"{name} is not finite: {value}")


@dataclass
class Inbox:
    """Decoder for one raw subscription: deserialises, validates, counts and rate-limits logs.

    ``validate(msg)`` raises :class:`InvalidMessage` (or any ``ValueError``) for a bad message;
    ``on_valid(msg)`` receives the good ones.
    """

    topic: str
    msg_type: type
    validate: Callable[[object], None]
    on_valid: Callable[[object], None]
    log: Callable[[str], None]
    log_period: float = 1.0
    received: int = 0
    rejected: int = 0
    last_reason: str = ""
    _last_log: float = field(default=-math.inf, repr=False)

    def __call__(self, data: bytes) -> None:
        """Subscription callback for ``raw=True``."""
        self.received += 1
        try:
            msg = deserialize_message(data, self.msg_type)
            self.validate(msg)
        except Exception as exc:  # noqa: BLE001 - any decode failure is a rejected message
            self.reject(f"{type(exc).__name__}: {exc}")
            return
        self.on_valid(msg)

    def reject(self, reason: str) -> None:
        """Count a rejected message and log it, at most once per ``log_period`` of wall time."""
        self.rejected += 1
        self.last_reason = reason
        now = time.monotonic()
        if now - self._last_log >= self.log_period:
            self._last_log = now
            self.log(f"rejected message on {self.topic} ({self.rejected} so far): {reason}")


def stamp_to_seconds(stamp: object) -> float:
    """``builtin_interfaces/Time`` -> seconds."""
    return stamp.sec + 1e-9 * stamp.nanosec


def seconds_to_stamp(t: float, stamp: object) -> None:
    """Write ``t`` [s] (non-negative) into a ``builtin_interfaces/Time`` in place."""
    ns = round(t * 1e9)
    stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)


def validate_vehicle_state(msg: object) -> None:
    """Contract check of a ``tv_msgs/VehicleState``: every float finite, arrays of 4."""
    check_scalars(msg, "vx", "vy", "yaw", "yaw_rate", "x", "y", "sideslip", "steering_angle",
                  "mu")
    for name in ("tire_fx", "tire_fy", "wheel_torque"):
        check_array(msg, name, 4)


def validate_driver_input(msg: object) -> None:
    """Contract check of a ``tv_msgs/DriverInput``."""
    check_scalars(msg, "steering_angle")
    check_array(msg, "drive_torque", 4)


@dataclass
class DriverInputs:
    """The recent DriverInputs by ``step``, to pair each VehicleState with the input of its step."""

    keep: int = 100
    by_step: dict[int, object] = field(default_factory=dict)
    latest: object | None = None

    def add(self, msg: object) -> None:
        self.by_step[msg.step] = msg
        self.latest = msg
        if len(self.by_step) > 2 * self.keep:
            for old in [s for s in self.by_step if s < msg.step - self.keep]:
                del self.by_step[old]

    def get(self, step: int) -> object | None:
        """The input of ``step``, or None."""
        return self.by_step.get(step)
