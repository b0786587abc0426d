"""Planar frame conventions of the standard inputs (``nav_msgs/Odometry``, ``sensor_msgs/Imu``).

Axes are ISO 8855 / REP 103: ``base_link`` x forward, y left, z up, at the centre of gravity;
``odom`` the fixed (inertial) frame, z up. The vehicle moves in the plane, so an orientation is
the yaw ψ about z alone, as a unit quaternion (x, y, z, w) = (0, 0, sin ψ/2, cos ψ/2).

Pure Python (no rclpy): the sim node, the controller and tuner nodes and the in-process reference
of the standard-input graph share these conversions, so they give the same numbers.
"""

from __future__ import annotations

import math


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a rotation by ``yaw`` [rad] about z."""
    half = 0.5 * yaw
    return 0.0, 0.0, math.sin(half), math.cos(half)


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw [rad] in (−π, π] of the quaternion (x, y, z, w) (any norm > 0): the rotation about
    z of its x axis projected on the xy plane (ZYX Euler yaw)."""
    return math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)


def unwrap_angle(previous: float | None, angle: float) -> float:
    """``angle`` [rad] shifted by a multiple of 2π to within π of ``previous`` (the last
    unwrapped value; None: no history, ``angle`` as it is). A yaw from a quaternion lies in
    (−π, π]; unwrapping consecutive samples gives the continuous yaw the tyre-force topics carry
    (``VehicleState.yaw``), valid while the yaw changes by less than π between two samples."""
    if previous is None:
        return angle
    return previous + math.remainder(angle - previous, 2.0 * math.pi)
