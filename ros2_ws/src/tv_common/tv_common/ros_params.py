"""Declared ROS 2 parameters with descriptors and ranges, shared by the tv nodes.

A node lists its parameters as :class:`Param` specs; :func:`declare` declares them all with a
description and, for numbers, an inclusive range, so a value out of range (from a YAML params
file, ``-p name:=value`` or ``ros2 param set``) is refused by rclpy with the range in the message.
:func:`run_node` turns such a refusal at start-up into a one-line error and exit code 2.
"""

from __future__ import annotations

import gc
import os
import signal
import sys
from collections.abc import Callable
from dataclasses import dataclass

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor


@dataclass(frozen=True)
class Param:
    """One parameter: name, default (its type fixes the parameter type), text, optional range."""

    name: str
    default: object
    description: str
    low: float | int | None = None
    high: float | int | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = True  # the nodes read their parameters once, at start-up


def descriptor(spec: Param) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of ``spec``."""
    text = spec.description
    if spec.choices:
        text += f" (one of: {', '.join(spec.choices)})"
    desc = ParameterDescriptor(description=text, read_only=spec.read_only)
    if spec.low is not None and spec.high is not None:
        if isinstance(spec.default, float):
            desc.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                            to_value=float(spec.high))]
        elif isinstance(spec.default, int) and not isinstance(spec.default, bool):
            desc.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                               step=1)]
    return desc


def declare(node: object, specs: list[Param]) -> dict[str, object]:
    """Declare every spec on ``node``; return ``{name: value}``; a bad choice raises ValueError."""
    values = {}
    for spec in specs:
        value = node.declare_parameter(spec.name, spec.default, descriptor(spec)).value
        if spec.choices and value not in spec.choices:
            raise ValueError(f"parameter '{spec.name}' = {value!r} is not one of {spec.choices}")
        values[spec.name] = value
    return values


def make_executor(kind: str | None = None) -> object:
    """An executor: ``events`` is rclpy's C++ EventsExecutor (about half the per-callback
    overhead of the Python SingleThreadedExecutor: twice the lockstep rate), ``single`` the
    latter. Default: ``$TV_EXECUTOR`` or ``events``.

    rclpy 7.1's EventsExecutor fails on ``raw=True`` subscriptions with a two-argument callback
    (message info), so nodes that need the receive timestamps ask for ``single``.
    """
    from rclpy.executors import SingleThreadedExecutor

    if (kind or os.environ.get("TV_EXECUTOR", "events")) == "single":
        return SingleThreadedExecutor()
    from rclpy.experimental import EventsExecutor

    return EventsExecutor()


def run_node(name: str, make: Callable[[], object],
             spin: Callable[[object, object], int] | None = None,
             argv: list[str] | None = None, executor: str | None = None) -> int:
    """Init rclpy, build the node with ``make()``, spin it until SIGINT/SIGTERM; exit code.

    ``executor`` is a :func:`make_executor` kind. ``spin(node, executor)`` replaces the default
    loop (it should return when ``node.stop_requested()`` turns true). The node's own
    ``shutdown()`` (if any) runs before the context goes down, so a node can publish a last
    message or close a file. Bad parameters give a one-line error and exit code 2.
    """
    import rclpy
    from rclpy.exceptions import (
        InvalidParameterTypeException,
        InvalidParameterValueException,
        ParameterException,
    )
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=argv if argv is not None else sys.argv,
               signal_handler_options=SignalHandlerOptions.NO)
    stop = {"requested": False}

    def on_signal(_signum: int, _frame: object) -> None:
        stop["requested"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = None
    try:
        node = make()
    except (InvalidParameterValueException, InvalidParameterTypeException, ParameterException,
            ValueError, OSError) as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    node.stop_requested = lambda: stop["requested"]
    gc.collect()
    gc.freeze()  # start-up objects (modules, numba, torch) are never scanned again: fewer pauses
    executor = make_executor(executor)
    executor.add_node(node)
    code = 0
    try:
        if spin is not None:
            code = spin(node, executor)
        else:
            while rclpy.ok() and not stop["requested"]:
                executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if hasattr(node, "shutdown"):
            node.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return code
