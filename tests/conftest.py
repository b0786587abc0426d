"""Test-wide ROS 2 environment: DDS traffic stays on this host, in a domain private to this run."""

from __future__ import annotations

import os

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
# A private domain per pytest process so parallel runs on one machine do not see each other.
os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 100)
