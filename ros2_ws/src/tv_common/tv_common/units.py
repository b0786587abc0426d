"""Unit conversions at the user-facing edges (SI inside; km/h and degrees on the command line,
in tables and plots). Pure Python: the cores import it without rclpy."""

from __future__ import annotations

import math

KMH_PER_MPS = 3.6  #: km/h in one m/s
DEG_PER_RAD = 180.0 / math.pi  #: degrees in one radian


def kmh_to_mps(v_kmh: float) -> float:
    """Speed km/h -> m/s."""
    return v_kmh / KMH_PER_MPS


def mps_to_kmh(v_mps: float) -> float:
    """Speed m/s -> km/h."""
    return v_mps * KMH_PER_MPS
