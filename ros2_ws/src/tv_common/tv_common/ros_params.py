"""Declared ROS 2 parameters with descriptors and ranges, shared by the tv nodes.

A node lists its parameters as :class:`Param` specs; :func:`declare` declares them all with a
description and, for numbers, an inclusive range, so a value out of range (from a YAML params
file, ``-p name:=value`` or ``ros2 param set``) is refused by rclpy with the range in the message.
:func:`run_node` turns such a refusal at start-up into a one-line error and exit code 2.
"""

from __future__ import annotations

import argparse
import gc
import os
import re
import signal
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

from tv_common import realtime
from tv_common.proc_stats import cpu_seconds, peak_rss_mb, start_monotonic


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


class _OptionError(argparse.ArgumentParser):
    """argparse with its usage errors as ValueError (one line, exit 2 in `run_node`)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise ValueError(f"{message} (see '{self.prog} --help')")


def node_options(name: str, argv: list[str]) -> argparse.Namespace:
    """The options of a node's command line outside ``--ros-args`` (``--verbose``; ``--help``
    prints how to set parameters); ValueError for any other."""
    from rclpy.utilities import remove_ros_args

    parser = _OptionError(
        prog=name, description=f"The ROS 2 node {name}.",
        epilog=f"parameters: {name} --ros-args [--params-file FILE.yaml] [-p NAME:=VALUE ...] "
               f"(each one's description and range: ros2 param describe, or the package's "
               f"config/*.yaml)")
    parser.add_argument("--verbose", action="store_true",
                        help="on a start-up error, also show the Python traceback")
    realtime.add_arguments(parser)
    return parser.parse_args(remove_ros_args(argv)[1:])


def _one_line(exc: BaseException) -> str:
    """An exception's text on one line, without rcl's C source locations."""
    text = re.sub(r",? at /\S+:\d+", "", " ".join(str(exc).split()))
    return text if len(text) <= 400 else text[:399] + "…"


def run_node(name: str, make: Callable[[], object],
             spin: Callable[[object, object], int] | None = None,
             argv: list[str] | None = None, executor: str | None = None) -> int:
    """Init rclpy, build the node with ``make()``, spin it until SIGINT/SIGTERM; exit code.

    ``executor`` is a :func:`make_executor` kind. ``spin(node, executor)`` replaces the default
    loop (it should return when ``node.stop_requested()`` turns true). The node's own
    ``shutdown()`` (if any) runs before the context goes down, so a node can publish a last
    message or close a file. Bad parameters, an unreadable ``--params-file``, a bad ``-p`` rule
    or an unknown option before ``--ros-args`` give a one-line error and exit code 2 (with
    ``--verbose`` after the traceback).
    """
    import rclpy
    from rclpy.exceptions import (
        InvalidParameterTypeException,
        InvalidParameterValueException,
        ParameterException,
    )
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    argv = list(sys.argv if argv is None else argv)
    try:
        options = node_options(name, argv)
        verbose = options.verbose
        rt = realtime.from_options(options)
        if rt is not None:  # before rclpy starts its threads: they inherit the policy
            realtime.apply(rt)
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except (ValueError, RuntimeError) as exc:  # a bad option; rcl's RCLError (a RuntimeError)
        print(f"{name}: {_one_line(exc)}", file=sys.stderr)
        return 2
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
        if verbose:
            traceback.print_exc()
        print(f"{name}: {_one_line(exc)}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    node.stop_requested = lambda: stop["requested"]
    started = start_monotonic()
    if started is not None:
        node.started_at = started
        node.get_logger().info(f"constructed {time.monotonic() - started:.2f} s after the "
                               f"process started (CPU {cpu_seconds():.2f} s, peak RSS "
                               f"{peak_rss_mb():.0f} MB)")
    if rt is not None:
        rt_done = realtime.apply(rt)  # again: the threads rclpy and DDS started meanwhile
        node.get_logger().info(realtime.describe(rt_done))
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
