"""``tv launch --rt``: which node processes run under realtime scheduling (`tv_common.realtime`).

The sim and the controller (the control loop: a state out and its command back within the
period) get ``--rt-priority``; the tuner (2 Hz, off the loop between agent steps) 10 less; the
recorder and the Foxglove bridge stay on the normal scheduler, so a burst of their work can
never delay a step; the launcher's monitor thread runs at priority − 30 (its receipt times are
the start-up and rate ``tv launch`` reports). Every process gets the same CPUs (``--rt-cpus``)
and memory locking. The processes are started through ``chrt --fifo`` (util-linux) when it is
there, so that their imports and numba cache loads already run at that priority: start-up
under load.
"""

from __future__ import annotations

import shutil
from dataclasses import replace

from tv_bringup.supervisor import Child
from tv_common.realtime import RtConfig, to_arguments

#: executable (or the composed module) -> priority offset from --rt-priority
PRIORITY_OFFSET = {"tv_sim": 0, "tv_controller": 0, "tv_bringup.composed": 0, "tv_tuner": -10}


def with_realtime(children: list[Child], config: RtConfig) -> list[str]:
    """Add the realtime options to the commands of the children of `PRIORITY_OFFSET` (before
    ``--ros-args``); the names of the children changed."""
    changed = []
    for child in children:
        key = next((part for part in child.cmd[:3] if part in PRIORITY_OFFSET), None)
        if key is None or "--ros-args" not in child.cmd:
            continue
        priority = max(1, min(99, config.priority + PRIORITY_OFFSET[key]))
        at = child.cmd.index("--ros-args")
        child.cmd[at:at] = to_arguments(replace(config, priority=priority))
        if shutil.which("chrt"):  # FIFO from exec on: the imports (numba) too, not only the run
            child.cmd[:0] = ["chrt", "--fifo", str(priority)]
        changed.append(child.name)
    return changed
