"""tv_msgs: every message imports, round-trips through CDR, and guards its fixed array lengths."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

import tv_msgs.msg as tvm

# name -> {field: fixed array length} (0 = scalar float)
ARRAYS = {
    "DriverInput": {"drive_torque": 4},
    "VehicleState": {"tire_fx": 4, "tire_fy": 4, "wheel_torque": 4},
    "WheelTorques": {"torque": 4, "correction": 4},
    "CgForces": {"desired": 3, "actual": 3, "error": 3, "w_df": 4},
    "ControlWeights": {"w_df": 4},
}


def _filled(name: str, rng: np.random.Generator):
    """A message of type ``name`` with every field set to a distinct non-default value."""
    msg = getattr(tvm, name)()
    msg.header.stamp.sec = int(rng.integers(1, 2**31 - 1))
    msg.header.stamp.nanosec = int(rng.integers(1, 10**9))
    msg.header.frame_id = "base_link"
    msg.step = int(rng.integers(1, 2**63))
    for field, ftype in msg.get_fields_and_field_types().items():
        if field in ("header", "step"):
            continue
        if ftype == "double":
            setattr(msg, field, float(rng.normal()))
        elif ftype == "boolean":
            setattr(msg, field, True)
        elif ftype == "string":
            setattr(msg, field, "ddpg")
        elif ftype.startswith("double["):
            setattr(msg, field, rng.normal(size=ARRAYS[name][field]))
        else:  # pragma: no cover - a new field type needs a case here
            raise AssertionError(f"untested field type {ftype} of {name}.{field}")
    return msg


def _as_dict(msg) -> dict:
    out = {}
    for field in msg.get_fields_and_field_types():
        value = getattr(msg, field)
        if field == "header":
            value = (value.stamp.sec, value.stamp.nanosec, value.frame_id)
        elif isinstance(value, np.ndarray):
            value = value.tolist()
        out[field] = value
    return out


@pytest.mark.parametrize("name", sorted(ARRAYS))
def test_round_trip_preserves_every_field(name: str) -> None:
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
    msg = _filled(name, rng)
    back = deserialize_message(serialize_message(msg), getattr(tvm, name))
    assert _as_dict(back) == _as_dict(msg)
    assert _as_dict(back) != _as_dict(getattr(tvm, name)())  # the test filled in real values


@pytest.mark.parametrize("name", sorted(ARRAYS))
def test_wrong_array_length_is_rejected(name: str) -> None:
    assert os.environ.get("ROS_PYTHON_CHECK_FIELDS") == "1", "source scripts/env.sh"
    msg = getattr(tvm, name)()
    for field, length in ARRAYS[name].items():
        for bad in ([1.0] * (length - 1), np.zeros(length + 1)):
            with pytest.raises(AssertionError, match=f"'{field}'.*(length|size of) {length}"):
                setattr(msg, field, bad)
        setattr(msg, field, [1.0] * length)  # the right length is accepted


def test_installed_msg_files_match_sources() -> None:
    from ament_index_python.packages import get_package_share_directory

    share = Path(get_package_share_directory("tv_msgs")) / "msg"
    src = Path(__file__).resolve().parents[2] / "ros2_ws/src/tv_msgs/msg"
    for name in ARRAYS:
        installed = share / f"{name}.msg"
        assert installed.is_file(), f"{installed} missing: rebuild with scripts/bootstrap.sh"
        assert installed.read_text() == (src / f"{name}.msg").read_text()
