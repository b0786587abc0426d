"""``tv_tuner`` node: publishes the control weights W_df on ``/tv/w_df`` every agent period.

Modes: ``manual`` (the paper's diag(100, 100, 100, 100)), ``ga`` (the constant weights of a
``tv ga`` result), ``policy`` (a trained DDPG actor; only the actor is loaded and run with
numpy: no torch, replay buffer, critic or optimiser) and ``random`` (uniform in the bounds,
seeded: exploration data for offline training).

The observation of SPEC.md §5, s = [e_x, e_y, e_Mz, vx, vy, ψ, r, X, Y], is built from
``/tv/vehicle_state`` and ``/tv/driver_input`` with the controller's own CIM (the node never reads
the ground-truth μ); with ``inputs:=standard`` from ``/tv/odom`` + ``/tv/imu`` +
``/tv/driver_input`` instead (`standard_tuner`). With ``lifecycle:=true`` it is a managed node
(`managed`): it publishes only while active.
The node follows every state/input pair in order through a `CommandInterpreter`, so the
``envelope`` CIM's friction estimate is the controller's. Triggers:
``timer`` publishes every ``agent_period`` on the node clock (a deployment next to another vehicle
stack); ``state`` publishes when a VehicleState starts an agent period (step % (agent_period /
control_period) == 0), so a lockstep run is deterministic.
When the state is older than ``state_timeout`` the node publishes the manual weights with source
``fallback``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.lifecycle import LifecycleNodeMixin
from rclpy.node import Node

from tv_common import topics
from tv_common.diagnostics import Diagnostics
from tv_common.ros_params import Param, declare, run_node
from tv_controller.allocation import cg_forces
from tv_controller.cim import CommandInterpreter
from tv_controller.observation import driver_features, with_layout
from tv_controller.params import (
    RECOMMENDED_PRESET,
    controller_array,
    load_controller_params,
    validate_w_df,
)
from tv_controller.standard_inputs import STANDARD_PARAMS
from tv_msgs.msg import ControlWeights, DriverInput, VehicleState
from tv_rl_tuner.domain_guard import GuardedTuner
from tv_rl_tuner.managed import ManagedTunerMixin
from tv_rl_tuner.shipped import SHIPPED_POLICY, shipped_ga, shipped_policy  # noqa: F401
from tv_rl_tuner.standard_tuner import StandardTunerMixin
from tv_rl_tuner.tuners import (
    MANUAL_W_DF,
    ConstantTuner,
    DeployedPolicyTuner,
    ManualTuner,
    Tuner,
    load_ga_result,
)
from tv_sim.params import load_params

MODES = ("manual", "ga", "policy", "random")

PARAMS = [
    Param("mode", "manual", "where W_df comes from", choices=MODES),
    Param("manual_w_df", list(MANUAL_W_DF), "manual W_df diagonal FL, FR, RL, RR"),
    Param("ga_path", "", "tv ga result JSON (mode ga); empty: the shipped result of the preset"),
    Param("policy_path", "", "tv train checkpoint (mode policy); empty: the shipped policy of "
          "the preset"),
    Param("domain_guard", False, "mode policy: manual W_df in agent periods whose observation "
          "leaves the box the policy meets on its training distribution (beyond the paper, "
          "tv_rl_tuner/domain_guard.py; the controller's half: its domain_guard_box)"),
    Param("domain_guard_box", "", "domain guard boxes (tv guard); empty: POLICY.guard.json "
          "beside the policy (inputs:=standard: POLICY.standard.guard.json if there is one), "
          "else calibrated at configure (4–7 s)"),
    Param("seed", 0, "seed of mode random", 0, 2**31 - 1),
    Param("trigger", "timer", "when to publish", choices=("timer", "state")),
    Param("agent_period", 0.5, "agent period [s]", 0.01, 60.0),
    Param("control_period", 0.01, "control period of the incoming state [s]", 1e-4, 1.0),
    Param("state_timeout", 0.1, "state older than this -> manual weights (fallback) [s]",
          0.0, 3600.0),
    Param("preset", RECOMMENDED_PRESET, "controller parameter set (CIM of the observation; "
          "the default policy is this preset's shipped one)"),
    Param("vehicle", "paper", "vehicle parameter set (geometry of the observation)"),
    Param("lifecycle", False, "managed node: start unconfigured, a lifecycle manager "
          "configures/activates it; inactive: nothing on /tv/w_df (tv_rl_tuner/managed.py)"),
    *STANDARD_PARAMS,  # inputs:=standard: odometry + IMU + driver input (standard_tuner.py)
]




class RandomTuner(Tuner):
    """Uniformly random W_df in the bounds each agent period (seeded): exploration data."""

    name = "random"

    def __init__(self, seed: int, bounds: tuple[float, float]) -> None:
        self.rng = np.random.default_rng(seed)
        self.low, self.high = bounds

    def batch(self, obs: np.ndarray) -> np.ndarray:
        return self.rng.uniform(self.low, self.high, size=(np.asarray(obs).shape[0], 4))


def make_tuner(mode: str, manual: np.ndarray, ga_path: Path | None, policy_path: Path | None,
               seed: int, bounds: tuple[float, float], preset: str = "paper") -> Tuner:
    """The tuner core of ``mode``; clear errors for a missing GA result or checkpoint. Without
    a path, ``ga`` and ``policy`` use the shipped result / policy of ``preset``."""
    if mode == "manual":
        return ManualTuner(manual)
    if mode == "ga":
        ga_path = ga_path or shipped_ga(preset)
        if ga_path is None:
            raise ValueError(f"mode ga needs ga_path (a 'tv ga' result JSON): no GA result is "
                             f"shipped for preset {preset!r}")
        return load_ga_result(ga_path)
    if mode == "policy":
        # numpy forward pass from the checkpoint's weights: no torch in this process
        return DeployedPolicyTuner.from_checkpoint(policy_path or shipped_policy(preset),
                                                   bounds)
    if mode == "random":
        return RandomTuner(seed, bounds)
    return ConstantTuner(manual)  # unreachable: the parameter's choices are checked


class TunerNode(ManagedTunerMixin, StandardTunerMixin, LifecycleNodeMixin, Node):
    """Thin adapter: observation from topics → tuner core → ``/tv/w_df``."""

    def __init__(self) -> None:
        Node.__init__(self, "tv_tuner")
        self.cfg = declare(self, PARAMS)
        # lifecycle services only for a managed node; unmanaged: configured and active now
        LifecycleNodeMixin.__init__(self, enable_communication_interface=self.cfg["lifecycle"])
        self._start_managed(self.cfg["lifecycle"])

    def configure(self) -> None:
        """Load the preset and the tuner, create publishers and subscriptions (the lifecycle's
        configure; ValueError / OSError for a bad parameter or file)."""
        cfg = self.cfg
        cparams = load_controller_params(cfg["preset"])
        self.c = controller_array(load_params(cfg["vehicle"]), cparams, cfg["control_period"])
        self.cim = CommandInterpreter(self.c)
        self.tracked: tuple[int, np.ndarray] | None = None  # (step, observation) last followed
        self.unpaired: dict[int, VehicleState] = {}  # states waiting for their DriverInput
        self.inputs = topics.DriverInputs()
        self.manual, _ = validate_w_df(np.array(cfg["manual_w_df"], dtype=np.float64),
                                       cparams.w_df_min, cparams.w_df_max)
        self.tuner = make_tuner(cfg["mode"], manual=self.manual,
                                ga_path=Path(cfg["ga_path"]) if cfg["ga_path"] else None,
                                policy_path=Path(cfg["policy_path"]) if cfg["policy_path"]
                                else None, seed=cfg["seed"],
                                bounds=(cparams.w_df_min, cparams.w_df_max),
                                preset=cfg["preset"])
        self.source = {"manual": "manual", "ga": "ga", "policy": "ddpg",
                       "random": "random"}[cfg["mode"]]
        self.guard = None
        if cfg["domain_guard"] and cfg["mode"] != "policy":
            self.get_logger().warning(f"domain_guard applies to mode policy: ignored in mode "
                                      f"{cfg['mode']}")
        elif cfg["domain_guard"]:
            box = self._guard_box(cfg, cparams)
            self.tuner = self.guard = GuardedTuner(self.tuner, box, self.manual)
        if cfg["inputs"] == "standard" and getattr(self.tuner, "reads_pose", False):
            self.get_logger().warning(
                "this policy reads the pose (psi, X, Y) of /tv/odom, and it was trained with the "
                "odom origin at the start of every run: on a stack whose odometry starts "
                "elsewhere its weights change (max |e_x| 2.4x manual's with the origin 200 m "
                "away, docs/results.md); a policy of 'tv train --observation no_pose' does not")
        self.n_agent = max(1, round(cfg["agent_period"] / cfg["control_period"]))
        obs = self.observation(VehicleState(vx=20.0), None)  # compiles the CIM kernels now
        self.cim.reset()
        if cfg["mode"] == "policy":
            self.tuner(obs)  # and the actor (a random tuner must not draw here: determinism)
        self.state: VehicleState | None = None
        self.state_received = -math.inf
        self.pending: VehicleState | None = None
        self.agent_step = 0
        self.published = 0
        self.fallbacks = 0
        qos = topics.qos_for(topics.W_DF)
        self.pub = self.create_publisher(ControlWeights, topics.W_DF, qos)
        log = self.get_logger().warning
        self.in_state = topics.Inbox(topics.VEHICLE_STATE, VehicleState,
                                     topics.validate_vehicle_state, self._on_state, log)
        self.in_input = topics.Inbox(topics.DRIVER_INPUT, DriverInput,
                                     topics.validate_driver_input, self._on_input, log)
        if cfg["inputs"] == "standard":
            self._init_standard()
            self.std_in.subscribe_inputs()
            self.std_in.subscribe_odom()  # the odometry last (see tv_sim's start)
        for inbox in () if cfg["inputs"] == "standard" else (self.in_input, self.in_state):
            # a deep reader history: the CIM must follow every step in order (the envelope's
            # friction estimate), and nothing waits for this node between agent steps, so a
            # moment of lag must queue states, not overwrite them (the publisher keeps 1)
            qos = topics.qos_for(inbox.topic, cfg["control_period"])
            qos.depth = 1000
            self.create_subscription(inbox.msg_type, inbox.topic, inbox, qos, raw=True)
        if cfg["trigger"] == "timer":
            self.create_timer(cfg["agent_period"], self._on_timer)
        Diagnostics(self, lambda: {"mode": cfg["mode"], "published": self.published,
                                   "fallbacks": self.fallbacks, "active": self.active,
                                   "domain_guard_replaced": self.guard.replaced
                                   if self.guard is not None else 0,
                                   "inputs": cfg["inputs"],
                                   "rejected_vehicle_state": self.in_state.rejected,
                                   "rejected_driver_input": self.in_input.rejected,
                                   **(self.std_in.diagnostics() if cfg["inputs"] == "standard"
                                      else {})},
                    lambda: (DiagnosticStatus.OK, "ok") if self.active else
                    (DiagnosticStatus.WARN, "inactive: publishing nothing"))
        self.get_logger().info(f"mode {cfg['mode']}, trigger {cfg['trigger']}, "
                               f"every {cfg['agent_period']} s")

    # ------------------------------------------------------------------ inputs
    def _on_input(self, msg: DriverInput) -> None:
        self.inputs.add(msg)
        st = self.unpaired.pop(msg.step, None)
        if st is not None:
            self._track(st, msg)
        if self.pending is not None and self.pending.step == msg.step:
            self._publish_for(self.pending, msg)

    def _track(self, st: VehicleState, di: DriverInput) -> None:
        """Follow one state/input pair through the CIM (in step order, as the controller)."""
        if self.tracked is not None and st.step <= self.tracked[0]:
            return  # a repeated or late state: the estimate has moved past it
        self.tracked = (st.step, self.observation(st, di, update=True))

    def _on_state(self, msg: VehicleState) -> None:
        self.state = msg
        self.state_received = self.get_clock().now().nanoseconds * 1e-9
        di = self.inputs.get(msg.step)
        if di is None:
            self.unpaired[msg.step] = msg
            while len(self.unpaired) > 10:
                self.unpaired.pop(min(self.unpaired))
        else:
            self._track(msg, di)
        if self.cfg["trigger"] == "state" and msg.step % self.n_agent == 0:
            if di is None:
                self.pending = msg  # answered when its DriverInput arrives
            else:
                self._publish_for(msg, di)

    def _on_timer(self) -> None:
        if self.cfg["inputs"] == "standard":
            self._on_timer_standard()
            return
        age = self.get_clock().now().nanoseconds * 1e-9 - self.state_received
        fresh = self.state is not None and age <= self.cfg["state_timeout"]
        if not fresh and not self.tuner.constant:
            # no current observation: the policy cannot answer, so say so on the topic
            self._publish(self.manual, "fallback", self.agent_step)
            self.fallbacks += 1
            self.agent_step += 1
            return
        st = self.state if self.state is not None else VehicleState()
        di = self.inputs.get(st.step) or self.inputs.latest
        self._publish_for(st, di, self.agent_step)

    # ------------------------------------------------------------------ output
    def _guard_box(self, cfg: dict, cparams: object) -> object:
        """The tuner's domain-guard box: from ``domain_guard_box``, else the policy's
        ``POLICY.guard.json`` (with ``inputs:=standard`` ``POLICY.standard.guard.json`` if there
        is one), else calibrated now on the policy's training distribution (the checkpoint's
        own record, `domain_guard.training_distribution`, as ``tv guard`` does; 4–7 s, loads
        numba)."""
        from tv_rl_tuner.domain_guard import GuardBoxes, calibrate_for_policy, deployed_guard_path

        policy = Path(cfg["policy_path"]) if cfg["policy_path"] else shipped_policy(cfg["preset"])
        path = Path(cfg["domain_guard_box"]) if cfg["domain_guard_box"] \
            else deployed_guard_path(policy, cfg["inputs"])
        if cfg["domain_guard_box"] or path.is_file():
            boxes = GuardBoxes.load(path)
            if not boxes.made_for(cfg["preset"]):
                self.get_logger().warning(
                    f"{path} was made for controller preset {boxes.controller_params!r}, this "
                    f"tuner runs {cfg['preset']!r}: its box may not be what the policy meets")
            return boxes.period
        self.get_logger().info(f"no {path}: calibrating the domain guard (tv guard stores it)")
        return calibrate_for_policy(policy, self.tuner, cparams,
                                    vehicle_params=load_params(cfg["vehicle"])).period

    def observation(self, st: VehicleState, di: DriverInput | None,
                    update: bool = False) -> np.ndarray:
        """s = [e_x, e_y, e_Mz, vx, vy, ψ, r, X, Y] (SI) from a state and its driver input
        (``update``: this pair is the next control step, the CIM's estimate follows it); with a
        policy that reads the ``driver`` layout, δ, T̄_ff and its rate since the input of the
        step before in place of ψ, X, Y (`tv_controller.observation`)."""
        if not update and self.tracked is not None and self.tracked[0] == st.step:
            return self.tracked[1]
        delta = st.steering_angle if di is None else di.steering_angle
        tff = np.zeros(4) if di is None else np.asarray(di.drive_torque, dtype=np.float64)
        actual = cg_forces(np.asarray(st.tire_fx), np.asarray(st.tire_fy), delta, self.c)
        cim = self.cim.step if update else self.cim.peek
        desired, _ = cim(delta, tff, st.vx, st.vy, st.yaw_rate, actual,
                         np.asarray(st.wheel_torque, dtype=np.float64))
        err = desired - actual
        obs = np.array([*err, st.vx, st.vy, st.yaw, st.yaw_rate, st.x, st.y])
        if self.tuner.observation_layout == "pose":
            return obs
        prev = self.inputs.get(st.step - 1)  # the rate over the last control step (0 at step 0)
        return with_layout(obs, self.tuner.observation_layout, driver_features(
            delta, tff, None if prev is None else np.asarray(prev.drive_torque, dtype=float),
            self.cfg["control_period"]))

    def _publish_for(self, st: VehicleState, di: DriverInput | None,
                     agent_step: int | None = None) -> None:
        self.pending = None
        step = agent_step if agent_step is not None else st.step // self.n_agent
        w = self.tuner(self.observation(st, di))
        guarded = self.guard is not None and self.guard.last_replaced
        self._publish(w, "domain_guard" if guarded else self.source, step)
        self.agent_step = step + 1

    def _publish(self, w: np.ndarray, source: str, step: int) -> None:
        if not self.active:  # a managed node that is not active publishes nothing
            return
        msg = ControlWeights(step=step, w_df=np.asarray(w, dtype=np.float64), source=source)
        if self.state is not None:
            msg.header.stamp = self.state.header.stamp
        else:
            msg.header.stamp = self.get_clock().now().to_msg()
        self.pub.publish(msg)
        self.published += 1


def main(argv: list[str] | None = None) -> int:
    """Console script ``tv_tuner``."""
    return run_node("tv_tuner", TunerNode, argv=argv)


if __name__ == "__main__":
    raise SystemExit(main())
