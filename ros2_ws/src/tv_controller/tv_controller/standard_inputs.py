"""The standard inputs of a node (``inputs:=standard``): subscriptions, validation, pairing.

The controller and tuner nodes on standard inputs read ``/tv/driver_input``
(``tv_msgs/DriverInput``), ``/tv/imu`` (``sensor_msgs/Imu``) and ``/tv/odom``
(``nav_msgs/Odometry``) — every name remappable with ``--ros-args -r /tv/odom:=/my/odom`` — and
never ``/tv/vehicle_state``. These messages carry no step, so each odometry message is paired
with the IMU and driver input of the same header stamp (`tv_common.topics.StandardPairing`):
exact in lockstep (``stamp_tolerance`` 0), the nearest within ``stamp_tolerance`` (default half a
control period) in realtime once the node stops waiting for the exact one. The control step of
an odometry message is round(t / control_period) (`tv_common.topics.step_of_stamp`).

The subscriptions are created in the order driver input, IMU, odometry (`subscribe_inputs`, then
`subscribe_odom`): a participant announces its subscriptions in order, so the sim, which starts
once the odometry subscription matched, has the other two matched as well.
"""

from __future__ import annotations

from collections.abc import Callable

from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu

from tv_common import topics
from tv_common.ros_params import Param
from tv_controller.measured import (
    YAW_ACCELERATION,
    StandardSample,
    Unwrapper,
    sample_from_messages,
)
from tv_msgs.msg import DriverInput

INPUTS = ("vehicle_state", "standard")

#: parameters of both nodes (controller and tuner) for their inputs
STANDARD_PARAMS = [
    Param("inputs", "vehicle_state", "what the node reads: vehicle_state (/tv/vehicle_state: tyre "
          "forces, T_act; a simulator) or standard (/tv/odom + /tv/imu + /tv/driver_input: what "
          "a vehicle stack publishes)", choices=INPUTS),
    Param("input_qos", "reliable", "standard inputs: QoS of the subscriptions (reliable: the "
          "contract, lockstep; sensor_data: best effort, matches any publisher)",
          choices=topics.INPUT_QOS),
    Param("base_frame", topics.BASE_FRAME, "standard inputs: frame the odometry's twist "
          "(child_frame_id) and the IMU must be in (empty: not checked)"),
    Param("stamp_tolerance", 0.005, "standard inputs: pair odometry, IMU and driver input by "
          "stamp; 0: exact only (lockstep), else the nearest within this [s]", 0.0, 1.0),
    Param("yaw_acceleration", "bdf2", "standard inputs: yaw acceleration (Gz = I_z r_dot) from "
          "the last 3 yaw rates (bdf2) or the last 2 (backward, half a period late)",
          choices=YAW_ACCELERATION),
]

#: the controller's: how it gets T_act and the wheel forces of its anti-windup
WHEEL_MODEL_PARAM = Param(
    "wheel_model", True, "standard inputs: T_act from a motor-lag model of the commands and the "
    "wheel forces of the anti-windup from the nominal tyre model (false: T_act = the last "
    "command, anti-windup off)")


class StandardInputs:
    """A node's standard-input subscriptions and their pairing by stamp.

    ``on_odom(msg, ns)`` receives each valid odometry message and its stamp [ns];
    ``on_other()`` is called after each valid IMU or driver input (a waiting odometry message
    may now be complete). ``pairing.pair(ns, force)`` pairs a stamp, `sample` builds its
    `StandardSample`.
    """

    def __init__(self, node: object, cfg: dict, on_odom: Callable[[object, int], None],
                 on_other: Callable[[], None], depth: int | None = None) -> None:
        """``cfg``: the node's parameters (`STANDARD_PARAMS`, ``control_period``); ``depth``:
        the subscriptions' history depth instead of the QoS profile's (a node that must see
        every message in order and answers no one in between, as the tuner)."""
        self.node = node
        self.depth = depth
        self.period = float(cfg["control_period"])
        self.qos_kind = cfg["input_qos"]
        self.pairing = topics.StandardPairing(round(cfg["stamp_tolerance"] * 1e9))
        self.on_odom = on_odom
        self.on_other = on_other
        frame = cfg["base_frame"]
        log = node.get_logger().warning
        self.in_input = topics.Inbox(topics.DRIVER_INPUT, DriverInput,
                                     topics.validate_driver_input, self._on_input, log)
        self.in_imu = topics.Inbox(topics.IMU, Imu, lambda m: topics.validate_imu(m, frame),
                                   self._on_imu, log)
        self.in_odom = topics.Inbox(topics.ODOM, Odometry,
                                    lambda m: topics.validate_odometry(m, frame),
                                    self._on_odom, log)
        self.unwrap = Unwrapper()

    def _subscribe(self, inbox: topics.Inbox) -> None:
        qos = topics.input_qos(inbox.topic, self.qos_kind, self.period)
        if self.depth is not None:
            qos.depth = self.depth
        self.node.create_subscription(inbox.msg_type, inbox.topic, inbox, qos, raw=True)

    def subscribe_inputs(self) -> None:
        """The driver-input and IMU subscriptions (before `subscribe_odom`)."""
        self._subscribe(self.in_input)
        self._subscribe(self.in_imu)

    def subscribe_odom(self) -> None:
        """The odometry subscription (last)."""
        self._subscribe(self.in_odom)

    def _on_input(self, msg: DriverInput) -> None:
        self.pairing.driver.add(msg)
        self.on_other()

    def _on_imu(self, msg: Imu) -> None:
        self.pairing.imu.add(msg)
        self.on_other()

    def _on_odom(self, msg: Odometry) -> None:
        self.on_odom(msg, topics.stamp_ns(msg.header.stamp))

    def step_of(self, ns: int) -> int:
        """Control step of stamp ``ns`` [ns]."""
        return topics.step_of_stamp(ns, self.period)

    def sample(self, odom: Odometry, ns: int, imu: Imu, driver: DriverInput | None
               ) -> StandardSample:
        """The sample of ``odom`` (stamp ``ns``) with the IMU and driver input paired to it
        (`StandardPairing.pair`). It advances the yaw unwrapping: call it once per odometry
        message, in stamp order."""
        q = odom.pose.pose.orientation
        return sample_from_messages(ns * 1e-9, odom, imu, driver,
                                    self.unwrap(q.x, q.y, q.z, q.w))

    def diagnostics(self) -> dict[str, int]:
        """Counters for ``/diagnostics``."""
        return {"rejected_odom": self.in_odom.rejected, "rejected_imu": self.in_imu.rejected,
                "rejected_driver_input": self.in_input.rejected,
                "input_substitutions": self.pairing.substitutions}
