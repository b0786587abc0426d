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
#: the standard inputs (what a vehicle stack publishes; docs/design.md "Standard inputs")
ODOM = "/tv/odom"
IMU = "/tv/imu"
ODOM_FRAME = "odom"  #: fixed frame of the odometry pose (ISO 8855 / REP 103, z up)
BASE_FRAME = "base_link"  #: body frame at the C.G.: x forward, y left, z up

#: topic -> ROS type name, the order in which the recorder lists them
TOPIC_TYPES: dict[str, str] = {
    DRIVER_INPUT: "tv_msgs/msg/DriverInput",
    VEHICLE_STATE: "tv_msgs/msg/VehicleState",
    WHEEL_TORQUES: "tv_msgs/msg/WheelTorques",
    CG_FORCES: "tv_msgs/msg/CgForces",
    W_DF: "tv_msgs/msg/ControlWeights",
    CLOCK: "rosgraph_msgs/msg/Clock",
    W_DF_APPLIED: "tv_msgs/msg/ControlWeights",
    ODOM: "nav_msgs/msg/Odometry",
    IMU: "sensor_msgs/msg/Imu",
}

#: QoS choices of the controller's and tuner's standard-input subscriptions (``input_qos``)
INPUT_QOS = ("reliable", "sensor_data")


def qos_for(topic: str, control_period: float = 0.01) -> QoSProfile:
    """QoS profile of ``topic`` (SPEC.md §2); deadlines are 3 control periods [s]."""
    reliable = {"reliability": ReliabilityPolicy.RELIABLE, "history": HistoryPolicy.KEEP_LAST}
    if topic in (VEHICLE_STATE, WHEEL_TORQUES):
        return QoSProfile(depth=1, deadline=Duration(seconds=3 * control_period), **reliable)
    if topic == DRIVER_INPUT:
        return QoSProfile(depth=1, **reliable)
    if topic in (ODOM, IMU):  # no deadline: it would not match a stack's publisher without one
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


def input_qos(topic: str, kind: str = "reliable", control_period: float = 0.01) -> QoSProfile:
    """QoS of a standard-input subscription (``/tv/odom``, ``/tv/imu``, ``/tv/driver_input``):
    ``reliable`` — the contract's (`qos_for`; lockstep needs it) — or ``sensor_data`` — best
    effort, depth 5, as rclpy's ``qos_profile_sensor_data``: it matches a stack's publishers of
    either reliability (a reliable subscription does not match a best-effort publisher)."""
    if kind == "reliable":
        return qos_for(topic, control_period)
    if kind == "sensor_data":
        return QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT,
                          history=HistoryPolicy.KEEP_LAST)
    raise ValueError(f"input QoS {kind!r}: expected one of {', '.join(INPUT_QOS)}")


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


def _field(msg: object, dotted: str) -> object:
    for name in dotted.split("."):
        msg = getattr(msg, name)
    return msg


def check_fields(msg: object, *dotted: str) -> None:
    """Raise :class:`InvalidMessage` unless every float field named by a dotted path
    (``"twist.twist.linear.x"``) is finite."""
    for name in dotted:
        value = _field(msg, name)
        if not math.isfinite(value):
            raise InvalidMessage(f"{name} is not finite: {value}")


def check_frame(frame_id: str, expected: str, what: str) -> None:
    """Raise :class:`InvalidMessage` if ``frame_id`` is not ``expected`` (empty: any frame)."""
    if expected and frame_id != expected:
        raise InvalidMessage(f"{what} is {frame_id!r}, expected {expected!r}")


ODOM_FIELDS = ("pose.pose.position.x", "pose.pose.position.y", "pose.pose.orientation.x",
               "pose.pose.orientation.y", "pose.pose.orientation.z", "pose.pose.orientation.w",
               "twist.twist.linear.x", "twist.twist.linear.y", "twist.twist.angular.z")
IMU_FIELDS = ("linear_acceleration.x", "linear_acceleration.y", "angular_velocity.z")


def validate_odometry(msg: object, base_frame: str = BASE_FRAME) -> None:
    """Contract check of a ``nav_msgs/Odometry`` standard input: the fields the controller and
    the tuner read finite, a non-zero orientation quaternion, ``child_frame_id`` (the frame of
    the twist) ``base_frame`` (empty: not checked)."""
    check_fields(msg, *ODOM_FIELDS)
    q = msg.pose.pose.orientation
    if q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w < 1e-12:
        raise InvalidMessage("pose.pose.orientation is not a rotation (zero quaternion)")
    check_frame(msg.child_frame_id, base_frame, "child_frame_id")


def validate_imu(msg: object, base_frame: str = BASE_FRAME) -> None:
    """Contract check of a ``sensor_msgs/Imu`` standard input: linear acceleration x, y and
    angular velocity z finite, ``header.frame_id`` ``base_frame`` (empty: not checked)."""
    check_fields(msg, *IMU_FIELDS)
    check_frame(msg.header.frame_id, base_frame, "header.frame_id")


def stamp_ns(stamp: object) -> int:
    """``builtin_interfaces/Time`` -> integer nanoseconds (exact, for pairing by stamp)."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def step_of_stamp(ns: int, control_period: float) -> int:
    """Control-step index of a stamp, round(t / control_period) (the sim stamps step k with
    t_k = k control_period): what the standard inputs, which carry no step, are numbered by."""
    return max(0, round(ns * 1e-9 / control_period))


@dataclass
class StampBuffer:
    """The recent messages of one topic by header stamp [ns], for pairing messages of different
    topics that carry no step (the standard inputs).

    ``match(ns, tolerance_ns)``: the message stamped exactly ``ns`` when ``tolerance_ns`` is 0
    (lockstep: the sim stamps every message of a step alike), else the nearest one within
    ``tolerance_ns`` (realtime: half a control period; of two equally near, the earlier).
    The ``keep`` newest stamps are kept.
    """

    keep: int = 100
    by_ns: dict[int, object] = field(default_factory=dict)
    latest: object | None = None
    latest_ns: int | None = None

    def add(self, msg: object) -> int:
        """Store ``msg`` under its ``header.stamp``; returns the stamp [ns]."""
        ns = stamp_ns(msg.header.stamp)
        self.by_ns[ns] = msg
        if self.latest_ns is None or ns >= self.latest_ns:
            self.latest, self.latest_ns = msg, ns
        if len(self.by_ns) > 2 * self.keep:
            for old in sorted(self.by_ns)[:-self.keep]:
                del self.by_ns[old]
        return ns

    def match(self, ns: int, tolerance_ns: int = 0) -> object | None:
        """The message paired with stamp ``ns`` [ns], or None (see the class doc)."""
        exact = self.by_ns.get(ns)
        if exact is not None or tolerance_ns <= 0:
            return exact
        best, best_d = None, tolerance_ns + 1
        for s, msg in self.by_ns.items():
            d = abs(s - ns)
            if d < best_d or (d == best_d and best is not None and s < stamp_ns(
                    best.header.stamp)):
                best, best_d = msg, d
        return best


@dataclass
class StandardPairing:
    """Pairs each ``/tv/odom`` message with the ``/tv/imu`` and ``/tv/driver_input`` of its
    header stamp (the standard inputs carry no step).

    `pair` returns both exact matches at once; otherwise, only when the caller stops waiting
    (``force``), each input is the nearest within ``tolerance_ns`` (0: exact only), else the
    latest received (counted in ``substitutions``). ``imu`` None: no IMU was ever received;
    ``driver`` None: no driver input was.
    """

    tolerance_ns: int = 5_000_000
    keep: int = 100
    imu: StampBuffer = field(default_factory=StampBuffer)
    driver: StampBuffer = field(default_factory=StampBuffer)
    substitutions: int = 0

    def __post_init__(self) -> None:
        self.imu.keep = self.driver.keep = self.keep

    def pair(self, ns: int, force: bool = False) -> tuple[object | None, object | None] | None:
        """(imu, driver input) for the odometry stamped ``ns`` [ns]; None: keep waiting."""
        imu, di = self.imu.match(ns), self.driver.match(ns)
        if imu is not None and di is not None:
            return imu, di
        if not force:
            return None
        out = []
        for buf, exact in ((self.imu, imu), (self.driver, di)):
            if exact is None:
                exact = buf.match(ns, self.tolerance_ns)
                if exact is None:
                    exact = buf.latest
                    self.substitutions += 1
            out.append(exact)
        return out[0], out[1]
