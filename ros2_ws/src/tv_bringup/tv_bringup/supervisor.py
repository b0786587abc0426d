"""The graph's node processes: their commands, start, watch and clean stop (used by ``tv launch``,
the benchmarks and the graph tests).

There is no ``ros2 launch`` in the PyPI wheels, so this is the project's own supervisor. Each node
runs as a separate OS process in its own session with its YAML parameter file plus command-line
overrides (`build_children`), in a localhost-only environment with a fresh ROS domain
(`graph_environment`); `watch` polls them until the scenario ends or one of them dies, and
`stop_all` stops each one with SIGINT, then SIGKILL after `STOP_TIMEOUT` s.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

STOP_TIMEOUT = 5.0  # s a child gets to exit after SIGINT before SIGKILL
POLL_PERIOD = 0.05  # s between two looks at the children


def launch_policy(args: argparse.Namespace) -> Path:
    """The checkpoint ``tv launch --weights policy`` runs: ``--policy``, else the shipped policy
    of the controller preset (the recommended one when none is given, as the tuner node's
    ``preset`` default)."""
    from tv_controller.params import RECOMMENDED_PRESET
    from tv_rl_tuner.shipped import shipped_policy

    preset = getattr(args, "controller_params", None) or RECOMMENDED_PRESET
    return Path(getattr(args, "policy", None) or shipped_policy(preset))


def domain_guard_file(args: argparse.Namespace) -> Path:
    """The guard file (`tv guard`) of the policy ``tv launch`` runs behind its guard: with
    ``--inputs standard`` the one calibrated on standard inputs if the policy has one
    (``POLICY.standard.guard.json``), else ``POLICY.guard.json``."""
    from tv_rl_tuner.domain_guard import deployed_guard_path

    return deployed_guard_path(launch_policy(args), getattr(args, "inputs", "vehicle_state"))


def launch_guard(args: argparse.Namespace) -> bool:
    """Whether ``tv launch`` runs the policy behind its domain guard: ``--domain-guard`` /
    ``--no-domain-guard``, else on for ``--weights policy`` when the policy has a guard file
    calibrated on the inputs in use beside it (``POLICY.guard.json`` on tyre forces,
    ``POLICY.standard.guard.json`` on standard inputs; the shipped ``paper`` policy has both,
    the ``envelope`` one the first), else off: a guard is deployed where it was made for."""
    from tv_rl_tuner.domain_guard import guard_path

    flag = getattr(args, "domain_guard", None)
    if flag is not None:
        return bool(flag)
    if getattr(args, "weights", "") != "policy":
        return False
    return guard_path(launch_policy(args), getattr(args, "inputs", "vehicle_state")).is_file()


def launch_shield(args: argparse.Namespace) -> bool:
    """Whether ``tv launch`` runs the controller's sideslip shield: ``--sideslip-shield`` /
    ``--no-sideslip-shield``, else on for ``--weights policy`` with a preset whose tuner runs
    behind it by default (`sideslip_shield.shield_by_default`: the recommended envelope)."""
    from tv_controller.sideslip_shield import shield_flag

    return shield_flag(getattr(args, "sideslip_shield", None),
                       getattr(args, "controller_params", None),
                       getattr(args, "weights", "") == "policy")


def stop_process(proc: subprocess.Popen, timeout: float = STOP_TIMEOUT) -> int:
    """SIGINT a node process, wait ``timeout`` s, then SIGKILL; return its exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def param_args(params: dict[str, object]) -> list[str]:
    """``-p key:=value`` arguments (booleans as ``true``/``false``) for ``--ros-args``."""
    out: list[str] = []
    for key, value in params.items():
        if isinstance(value, bool):
            value = "true" if value else "false"
        elif value == "":
            value = "''"  # rcl refuses an empty '-p key:=' (YAML '' is the empty string)
        out += ["-p", f"{key}:={value}"]
    return out


@dataclass
class Child:
    """One node process of the graph; ``parameters``: the node's parameters as started (those of
    its YAML file, then the command-line overrides), e.g. for the run summary."""

    name: str
    cmd: list[str]
    log_path: Path
    parameters: dict[str, object] = field(default_factory=dict)
    proc: subprocess.Popen | None = None
    _log: object = field(default=None, repr=False)

    def start(self, env: dict[str, str]) -> None:
        self._log = open(self.log_path, "w")  # noqa: SIM115 - closed in stop()
        # own session: a terminal Ctrl-C reaches only the launcher, which stops children in order
        self.proc = subprocess.Popen(self.cmd, stdout=self._log, stderr=subprocess.STDOUT, env=env,
                                     start_new_session=True)

    def poll(self) -> int | None:
        return None if self.proc is None else self.proc.poll()

    def stop(self, timeout: float = STOP_TIMEOUT) -> int | None:
        """SIGINT, wait ``timeout`` s, then SIGKILL; return the exit code."""
        code = None if self.proc is None else stop_process(self.proc, timeout)
        if self._log is not None:
            self._log.close()
            self._log = None
        return code

    def tail(self, n: int = 15) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-n:])
        except OSError:
            return ""


def graph_environment() -> dict[str, str]:
    """Environment of the children: localhost discovery, a fresh domain unless the user set one."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    # fast discovery of nodes that start up to seconds apart (tv_common/config/fastdds.xml)
    env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", config_path("tv_common", "fastdds.xml"))
    if "ROS_DOMAIN_ID" not in env:
        env["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 100))
    return env


def config_path(package: str, name: str) -> str:
    """Path of the installed parameter file ``share/<package>/config/<name>``."""
    from ament_index_python.packages import get_package_share_directory

    return str(Path(get_package_share_directory(package), "config", name))


def file_parameters(path: str | os.PathLike[str], node: str) -> dict[str, object]:
    """The ``<node>: ros__parameters:`` mapping of a ROS 2 parameter file (empty if absent)."""
    import yaml

    data = yaml.safe_load(Path(path).read_text()) or {}
    return dict((data.get(node) or {}).get("ros__parameters") or {})


def build_children(args: argparse.Namespace, log_dir: Path) -> list[Child]:
    """The graph's processes for ``tv launch`` options ``args``: sim (first), controller, tuner
    and, with ``--record``, the recorder, with ``--foxglove`` the Foxglove bridge; their output
    goes to ``log_dir/<name>.log``. The sim waits for every one of them to subscribe."""
    from tv_sim.manoeuvres import scenario_parameters

    lockstep = args.mode == "lockstep"
    foxglove = getattr(args, "foxglove", None)
    # --inputs standard: controller and tuner read /tv/odom + /tv/imu (not the state): the sim
    # waits for the monitor, recorder, bridge on the state and for those two on the odometry
    standard = getattr(args, "inputs", "vehicle_state") == "standard"
    sim_params: dict[str, object] = {"mode": args.mode, "min_subscribers": (1 if standard else 3)
                                     + (args.record is not None) + (foxglove is not None)}
    if standard:
        sim_params["min_odom_subscribers"] = 2
    # as tv run maps them; a bad name, key or value is refused here, before any process starts
    sim_params.update(scenario_parameters(args.scenario, getattr(args, "manoeuvre_arg", [])))
    for key, value in (("mu", args.mu), ("v0_kmh", args.v0), ("duration", args.duration)):
        if value is not None:
            sim_params[key] = float(value)
    common = {"use_sim_time": lockstep}
    tuner_params: dict[str, object] = {**common, "mode": args.weights, "trigger":
                                       "state" if lockstep else "timer", "seed": args.seed}
    if args.policy is not None:
        tuner_params["policy_path"] = str(args.policy.resolve())
    if args.ga is not None:
        tuner_params["ga_path"] = str(args.ga.resolve())
    # wait_for_sim: the controller subscribes to the state once the sim hears its answers
    ctrl_params = {**common, "wait_for_weights": lockstep, "wait_for_sim": True}
    if launch_guard(args):  # both halves, from the policy's guard file
        tuner_params["domain_guard"] = True
        tuner_params["domain_guard_box"] = ctrl_params["domain_guard_box"] = \
            str(domain_guard_file(args).resolve())
    ctrl_params["sideslip_shield"] = "enabled" if launch_shield(args) else "disabled"
    preset = getattr(args, "controller_params", None)
    if preset:  # the controller and the tuner's observation use one controller parameter set
        preset = str(Path(preset).resolve()) if Path(preset).suffix in (".yaml", ".yml") \
            else preset
        ctrl_params["preset"] = tuner_params["preset"] = preset
    if standard:  # pairing by stamp: exact in lockstep, nearest within half a period realtime
        for params in (ctrl_params, tuner_params):
            params["inputs"] = "standard"
            if lockstep:
                params["stamp_tolerance"] = 0.0
    specs = [  # name, executable (= node name), package, parameter file, overrides
        ("sim", "tv_sim", "tv_sim", "sim.yaml", sim_params),
        ("controller", "tv_controller", "tv_controller", "controller.yaml", ctrl_params),
        ("tuner", "tv_tuner", "tv_rl_tuner", "tuner.yaml", tuner_params),
    ]
    if args.record is not None:
        specs.append(("recorder", "tv_recorder", "tv_bag", "recorder.yaml",
                      {**common, "output": str(args.record.resolve())}))
    if foxglove is not None:
        specs.append(("foxglove", "tv_foxglove", "tv_foxglove", "foxglove.yaml",
                      {**common, "port": foxglove, "host": args.foxglove_host}))
    children = []
    for name, exe, package, config, params in specs:
        path = config_path(package, config)
        cmd = [exe, "--ros-args", "--params-file", path, *param_args(params)]
        started = {**file_parameters(path, exe), **params}
        children.append(Child(name, cmd, log_dir / f"{name}.log", started))
    return children


class StopSignals:
    """SIGINT/SIGTERM handlers (installed at construction) that ask the run to stop: ``event`` is
    set and ``reason`` names the first signal received."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.reason: str | None = None
        signal.signal(signal.SIGINT, self._on_signal)
        signal.signal(signal.SIGTERM, self._on_signal)

    def _on_signal(self, signum: int, _frame: object) -> None:
        if self.reason is None:
            self.reason = f"stopped by {signal.Signals(signum).name}"
        self.event.set()


def watch(children: list[Child], stop: threading.Event, timeout: float, t0: float) -> list[str]:
    """Poll until the first child (the sim) exits, another one exits, ``timeout`` s of wall time
    have passed since ``t0`` (``time.monotonic``) or ``stop`` is set; the failures seen."""
    failed: list[str] = []
    sim = children[0]
    while not stop.is_set():
        code = sim.poll()
        if code is not None:
            if code != 0:
                failed.append(f"{sim.name} exited with code {code}")
            break
        for child in children[1:]:
            code = child.poll()
            if code is not None:
                failed.append(f"{child.name} exited with code {code}")
        if failed:
            break
        if time.monotonic() - t0 > timeout:
            failed.append(f"timeout after {timeout:.0f} s")
            break
        stop.wait(POLL_PERIOD)
    return failed


def stop_all(children: list[Child]) -> dict[str, int | None]:
    """Stop every child, the recorder last so that it sees everything; exit codes in stop order."""
    return {child.name: child.stop()
            for child in sorted(children, key=lambda c: c.name == "recorder")}


def shutdown_failures(codes: dict[str, int | None]) -> list[str]:
    """A node other than the sim that did not exit cleanly when stopped (the first one)."""
    for name, code in codes.items():
        if code not in (0, None) and name != "sim":
            return [f"{name} exited with code {code} on shutdown"]
    return []
