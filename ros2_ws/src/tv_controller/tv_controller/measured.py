"""Actual C.G. forces and the tuner's observation from the standard inputs of a vehicle stack.

A vehicle stack has no tyre forces; it publishes ``nav_msgs/Odometry`` (twist in ``base_link``:
vx, vy, r; pose in ``odom``: X, Y, ψ) and ``sensor_msgs/Imu`` (``base_link`` at the C.G.: the
linear acceleration a_x, a_y and the yaw rate r). The actual C.G. forces follow from Newton:

    Fx = m a_x ,   Fy = m a_y ,   Gz = I_z ṙ ,   ṙ_k = (3 r_k − 4 r_{k−1} + r_{k−2}) / (2 dt)

a_x, a_y are the body-frame specific forces an accelerometer at the C.G. measures (the tyre
forces over m: the centripetal part is in them, gravity has no x, y component on a level road).
ṙ comes from consecutive yaw rates (`yaw_acceleration`): by default the second-order backward
difference of the last three (no lag to second order), or the plain backward difference of the
last two, which is the mean yaw acceleration of the last control period — the yaw moment half a
period (5 ms) before the tyre-force sum at t_k (what it costs: docs/design.md). A noisy gyro needs
a low-pass before the difference, which adds its time constant to the lag.

Pure numpy (no rclpy, no numba): the controller and tuner nodes and the in-process reference of
the standard-input graph (`tv_controller.standard_loop`) use these classes alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tv_common.frames import quaternion_to_yaw, unwrap_angle
from tv_controller.cim import CommandInterpreter
from tv_controller.observation import check_layout, driver_features, with_layout
from tv_controller.params import C_IZ, C_M

YAW_ACCELERATION = ("bdf2", "backward")  #: ṙ schemes of `ImuForces`


def yaw_acceleration(r: tuple[float, ...], t: tuple[float, ...]) -> float:
    """ṙ [rad/s²] at the newest of 2 or 3 yaw rates r [rad/s] at times t [s] (oldest first):
    2 samples — the backward difference (r₁ − r₀)/(t₁ − t₀), the mean over the interval (half an
    interval late); 3 samples — the second-order backward difference (BDF2, exact for a
    quadratic r(t)), for spacings h₁ = t₂ − t₁, h₂ = t₁ − t₀:
    ṙ = r₂ (2h₁ + h₂)/(h₁(h₁ + h₂)) − r₁ (h₁ + h₂)/(h₁h₂) + r₀ h₁/(h₂(h₁ + h₂));
    equal spacing h: (3r₂ − 4r₁ + r₀)/(2h)."""
    if len(r) == 2:
        return (r[1] - r[0]) / (t[1] - t[0])
    h1, h2 = t[2] - t[1], t[1] - t[0]
    if abs(h1 - h2) <= 1e-9 * h1:  # equal up to the rounding of stamps in seconds
        return (3.0 * r[2] - 4.0 * r[1] + r[0]) / (2.0 * h1)
    return (r[2] * (2.0 * h1 + h2) / (h1 * (h1 + h2)) - r[1] * (h1 + h2) / (h1 * h2)
            + r[0] * h1 / (h2 * (h1 + h2)))


class ImuForces:
    """Actual C.G. forces [Fx N, Fy N, Gz N m] from accelerations and consecutive yaw rates.

    ``method`` ``bdf2`` (default): ṙ from the last three yaw rates (second-order backward
    difference: no lag for a yaw rate that is locally quadratic in time; its noise gain on a real
    gyro is 2.5/dt against 1.4/dt); ``backward``: from the last two (the mean yaw acceleration of
    the last period, half a period — 5 ms — late). The first sample has ṙ = 0, the second the
    backward difference; a gap longer than ``max_gap`` restarts the history. ``update`` must see
    the samples in time order (one per control step); a sample whose time is not after the
    previous one (a repeat) keeps the previous ṙ.
    """

    def __init__(self, mass: float, yaw_inertia: float, method: str = "bdf2",
                 max_gap: float = 0.1) -> None:
        """mass [kg], yaw_inertia I_z [kg m²]; ``max_gap`` [s]."""
        if not (mass > 0.0 and yaw_inertia > 0.0):
            raise ValueError(f"mass {mass} and yaw inertia {yaw_inertia} must be > 0")
        if method not in YAW_ACCELERATION:
            raise ValueError(f"yaw acceleration {method!r}: expected one of "
                             f"{', '.join(YAW_ACCELERATION)}")
        if not max_gap > 0.0:
            raise ValueError(f"max_gap {max_gap} must be > 0")
        self.mass = float(mass)
        self.yaw_inertia = float(yaw_inertia)
        self.order = 3 if method == "bdf2" else 2
        self.max_gap = float(max_gap)
        self.reset()

    @classmethod
    def from_controller_array(cls, c: np.ndarray, **kwargs: object) -> ImuForces:
        """With the mass and yaw inertia of a controller array (`params.controller_array`)."""
        return cls(float(c[C_M]), float(c[C_IZ]), **kwargs)

    def reset(self) -> None:
        """Forget the yaw-rate history (the next sample has ṙ = 0)."""
        self.times: list[float] = []
        self.rates: list[float] = []
        self.r_dot = 0.0

    def update(self, t: float, a_x: float, a_y: float, r: float) -> np.ndarray:
        """Forces (3,) of the sample at time t [s]: a_x, a_y [m/s²] (base_link), r [rad/s]."""
        if self.times and t <= self.times[-1]:  # a repeated or older sample
            return self.forces(a_x, a_y)
        if self.times and t - self.times[-1] > self.max_gap:
            self.reset()
        self.times.append(t)
        self.rates.append(r)
        if len(self.times) > self.order:
            del self.times[0], self.rates[0]
        n = len(self.times)
        self.r_dot = 0.0 if n == 1 else yaw_acceleration(tuple(self.rates), tuple(self.times))
        return self.forces(a_x, a_y)

    def forces(self, a_x: float, a_y: float) -> np.ndarray:
        """[m a_x, m a_y, I_z ṙ] with the current ṙ."""
        return np.array([self.mass * a_x, self.mass * a_y, self.yaw_inertia * self.r_dot])


@dataclass(frozen=True)
class StandardSample:
    """The standard inputs of one control step (SI, ISO 8855): time t [s]; from the odometry
    vx, vy [m/s] and r [rad/s] in base_link and X, Y [m], ψ [rad] in odom (ψ already unwrapped,
    see `Unwrapper`); from the IMU a_x, a_y [m/s²] and the gyro's yaw rate ``gyro_z`` [rad/s]
    (what ṙ is taken from) in base_link; from the driver input the steer δ [rad] and the driver
    torques T_ff (4,) [N m]."""

    t: float
    vx: float
    vy: float
    yaw: float
    r: float
    x: float
    y: float
    a_x: float
    a_y: float
    gyro_z: float
    delta: float
    tff: np.ndarray

    @property
    def sideslip(self) -> float:
        """β = atan2(vy, vx) [rad] (from the twist)."""
        return math.atan2(self.vy, self.vx)


class Unwrapper:
    """Continuous yaw from the odometry's quaternions (each in (−π, π]), sample by sample."""

    def __init__(self) -> None:
        self.previous: float | None = None

    def __call__(self, qx: float, qy: float, qz: float, qw: float) -> float:
        """Unwrapped yaw [rad] of the next quaternion."""
        self.previous = unwrap_angle(self.previous, quaternion_to_yaw(qx, qy, qz, qw))
        return self.previous


class StandardObserver:
    """The tuner's observation s = [e_x, e_y, e_Mz, vx, vy, ψ, r, X, Y] (SPEC §5) from standard
    inputs: the controller's CIM on the measured C.G. forces (`ImuForces`).

    The tuner sees no wheel torques, so the delivered torques the envelope's friction estimate
    takes are the driver's T_ff (the controller uses its own last command instead): with the
    paper's CIM, which reads neither, the observation is the controller's error exactly.
    `step` must see every control step in order (it updates ṙ and the CIM state); `peek` does
    not change the state. ``layout`` ``driver`` (`tv_controller.observation`) puts the driver's
    δ, T̄_ff and its rate over ``dt_control`` (s) since the last `step`'s sample in place of
    ψ, X, Y.
    """

    def __init__(self, c: np.ndarray, layout: str = "pose", dt_control: float = 0.01,
                 **imu_kwargs: float) -> None:
        self.cim = CommandInterpreter(c)
        self.imu = ImuForces.from_controller_array(c, **imu_kwargs)
        self.layout = check_layout(layout)
        self.dt_control = float(dt_control)
        self._prev_tff: np.ndarray | None = None

    def reset(self) -> None:
        self.cim.reset()
        self.imu.reset()
        self._prev_tff = None

    def step(self, s: StandardSample) -> np.ndarray:
        """Observation (9,) of this control step; the state follows it."""
        obs = self._in_layout(self._observe(s, self.imu.update(s.t, s.a_x, s.a_y, s.gyro_z),
                                            self.cim.step), s)
        self._prev_tff = np.array(s.tff, dtype=np.float64)
        return obs

    def peek(self, s: StandardSample) -> np.ndarray:
        """Observation (9,) of ``s`` with the current ṙ, without changing any state."""
        return self._in_layout(self._observe(s, self.imu.forces(s.a_x, s.a_y), self.cim.peek), s)

    def _in_layout(self, obs: np.ndarray, s: StandardSample) -> np.ndarray:
        if self.layout == "pose":
            return obs
        return with_layout(obs, self.layout,
                           driver_features(s.delta, s.tff, self._prev_tff, self.dt_control))

    @staticmethod
    def _observe(s: StandardSample, actual: np.ndarray, cim: object) -> np.ndarray:
        tff = np.asarray(s.tff, dtype=np.float64)
        desired, _ = cim(s.delta, tff, s.vx, s.vy, s.r, actual, tff)
        err = desired - actual
        return np.array([*err, s.vx, s.vy, s.yaw, s.r, s.x, s.y])


def sample_from_messages(t: float, odom: object, imu: object, driver: object | None,
                         yaw: float) -> StandardSample:
    """The `StandardSample` of one stamp t [s] from a ``nav_msgs/Odometry``, a
    ``sensor_msgs/Imu`` and a ``tv_msgs/DriverInput`` (None: none received yet — straight ahead,
    no torque), with the unwrapped yaw [rad] (`Unwrapper`) of the odometry's orientation."""
    tw, pos = odom.twist.twist, odom.pose.pose.position
    if driver is None:
        delta, tff = 0.0, np.zeros(4)
    else:
        delta, tff = float(driver.steering_angle), np.asarray(driver.drive_torque,
                                                              dtype=np.float64)
    return StandardSample(t=t, vx=float(tw.linear.x), vy=float(tw.linear.y), yaw=yaw,
                          r=float(tw.angular.z), x=float(pos.x), y=float(pos.y),
                          a_x=float(imu.linear_acceleration.x),
                          a_y=float(imu.linear_acceleration.y),
                          gyro_z=float(imu.angular_velocity.z), delta=delta, tff=tff)
