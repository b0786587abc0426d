"""Composed mode (``tv launch --composed``): sim, controller and tuner in one process, one executor.

Separate processes cost every lockstep step a few cross-process hops (input and state to the
controller and the tuner, the command back, ``/clock``), each a wake-up of another process and
a trip through the scheduler, on a machine whose two cores the nodes share. Composed, the three
nodes live in one process: Fast DDS hands messages between them in-process and every callback
runs on the sim's thread between two steps. Nodes, topics, QoS and parameters are the same as in
the multi-process graph (each node reads its own section of one parameter file), so a lockstep
run still equals the in-process closed loop bit for bit; the recorder, the Foxglove bridge and
the launcher's monitor stay separate processes and see the same topics.

`compose` turns the launcher's children into that layout; `main` is the composed process.
"""

from __future__ import annotations

import argparse
import gc
import signal
import sys
from dataclasses import dataclass
from pathlib import Path

from tv_bringup.supervisor import Child

#: node name -> the child of ``build_children`` it replaces, in construction order
MEMBERS = ("tv_sim", "tv_controller", "tv_tuner")


@dataclass
class MemberChild(Child):
    """A node that runs inside the composed process: nothing to start or stop of its own (the
    launcher keeps it for its name and parameters, e.g. the run summary's controller)."""

    def start(self, env: dict[str, str]) -> None:
        return None

    def stop(self, timeout: float = 0.0) -> int | None:
        return None


def compose(children: list[Child], log_dir: Path) -> list[Child]:
    """``children`` with the sim, controller and tuner replaced by one composed process (named
    ``sim``, first: the launcher ends the run when it exits; log ``sim.log``) and two
    `MemberChild` entries; the other children (recorder, bridge) are kept as they are."""
    import yaml

    by_node = {child.cmd[0]: child for child in children}
    missing = [name for name in MEMBERS if name not in by_node]
    if missing:
        raise ValueError(f"compose: no child runs {', '.join(missing)}")
    sections = {name: {"ros__parameters": dict(by_node[name].parameters)} for name in MEMBERS}
    params = log_dir / "composed_parameters.yaml"
    params.write_text(yaml.safe_dump(sections, sort_keys=False))
    sim = by_node["tv_sim"]
    graph = Child(sim.name, [sys.executable, "-m", "tv_bringup.composed", "--ros-args",
                             "--params-file", str(params)], sim.log_path, sim.parameters)
    members = [MemberChild(c.name, c.cmd, sim.log_path, c.parameters)
               for c in children if c.cmd[0] in MEMBERS[1:]]
    others = [c for c in children if c.cmd[0] not in MEMBERS]
    return [graph, *members, *others]


def main(argv: list[str] | None = None) -> int:
    """The composed process: build the three nodes, spin them on one executor until the sim's
    scenario ends (or SIGINT/SIGTERM); exit code as ``tv_sim``'s (2 for bad parameters)."""
    from tv_common.jit import without_scipy_linalg

    without_scipy_linalg()
    import rclpy
    from rclpy.exceptions import (
        InvalidParameterTypeException,
        InvalidParameterValueException,
        ParameterException,
    )
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import remove_ros_args

    from tv_common import realtime
    from tv_common.proc_stats import cpu_seconds, peak_rss_mb
    from tv_common.ros_params import make_executor
    from tv_controller.node import ControllerNode
    from tv_rl_tuner.node import TunerNode
    from tv_sim.node import SimNode

    argv = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(prog="python -m tv_bringup.composed")
    realtime.add_arguments(parser)
    rt = realtime.from_options(parser.parse_args(remove_ros_args(argv)[1:]))
    if rt is not None:  # before rclpy starts its threads: they inherit the policy
        realtime.apply(rt)
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = {"requested": False}

    def on_signal(_signum: int, _frame: object) -> None:
        stop["requested"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    nodes: list[object] = []
    try:
        for make in (SimNode, ControllerNode, TunerNode):
            nodes.append(make())
    except (InvalidParameterValueException, InvalidParameterTypeException, ParameterException,
            ValueError, OSError) as exc:
        print(f"tv composed graph: {' '.join(str(exc).split())}", file=sys.stderr)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        return 2
    sim = nodes[0]
    for node in nodes:
        node.stop_requested = lambda: stop["requested"]
    sim.get_logger().info(f"composed: {', '.join(n.get_name() for n in nodes)} in one process "
                          f"(CPU {cpu_seconds():.2f} s, peak RSS {peak_rss_mb():.0f} MB)")
    if rt is not None:
        sim.get_logger().info(realtime.describe(realtime.apply(rt)))
    gc.collect()
    gc.freeze()
    executor = make_executor()
    for node in nodes:
        executor.add_node(node)
    code = 0
    try:
        code = sim.spin(executor)
    except KeyboardInterrupt:
        pass
    finally:
        for node in reversed(nodes):
            if hasattr(node, "shutdown"):
                node.shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
