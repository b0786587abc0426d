"""The tuner node on standard inputs (``inputs:=standard``), mixed into `TunerNode`.

The node follows every ``/tv/odom`` message, paired by stamp with its ``/tv/imu`` and
``/tv/driver_input`` (`tv_controller.standard_inputs.StandardInputs`), in stamp order through a
`StandardObserver` (measured C.G. forces, the controller's CIM), and never reads
``/tv/vehicle_state``. An odometry message waits for its exact partners until ``WAITING`` newer
ones wait too; then it is paired with the nearest within ``stamp_tolerance`` or the latest.
Triggers as on tyre-force inputs: ``state`` — on the odometry whose step,
round(t / control_period), starts an agent period; ``timer`` — the last observation.
"""

from __future__ import annotations

import math

import numpy as np

from tv_controller.measured import StandardObserver
from tv_controller.standard_inputs import StandardInputs

WAITING = 5  #: odometry messages waiting for their IMU / driver input before the oldest is forced


class StandardTunerMixin:
    """The standard-input half of the tuner node (it uses the node's ``cfg``, ``c``,
    ``tracked``, ``tuner``, ``_publish``; ``state`` holds the last odometry, whose stamp stamps
    ``/tv/w_df``)."""

    def _init_standard(self) -> None:
        cfg = self.cfg
        # deep histories, as for the state: the observer must see every step in order
        self.std_in = StandardInputs(self, cfg, self._on_odom, self._drain_odom, depth=1000)
        self.observer = StandardObserver(self.c, self.tuner.observation_layout,
                                         cfg["control_period"], method=cfg["yaw_acceleration"])
        self.odom_waiting: dict[int, object] = {}  # stamp ns -> odometry waiting for partners

    def _on_odom(self, msg: object, ns: int) -> None:
        self.state = msg
        self.state_received = self.get_clock().now().nanoseconds * 1e-9
        self.odom_waiting[ns] = msg
        self._drain_odom()

    def _drain_odom(self) -> None:
        """Follow the waiting odometry messages that can be paired, oldest first."""
        while self.odom_waiting:
            ns = min(self.odom_waiting)
            pair = self.std_in.pairing.pair(ns, force=len(self.odom_waiting) > WAITING)
            if pair is None:
                return
            msg = self.odom_waiting.pop(ns)
            if pair[0] is not None:  # no IMU ever: nothing to observe
                self._track_odom(msg, ns, pair)

    def _track_odom(self, msg: object, ns: int, pair: tuple) -> None:
        step = self.std_in.step_of(ns)
        if self.tracked is not None and step <= self.tracked[0]:
            return  # a repeated or late message: the observer has moved past it
        obs = self.observer.step(self.std_in.sample(msg, ns, *pair))
        self.tracked = (step, obs)
        if self.cfg["trigger"] == "state" and step % self.n_agent == 0:
            self._publish_obs(obs, step // self.n_agent)

    def _publish_obs(self, obs: np.ndarray, agent_step: int) -> None:
        self._publish(self.tuner(obs), self.source, agent_step)
        self.agent_step = agent_step + 1

    def _on_timer_standard(self) -> None:
        """Timer trigger: the observation of the last odometry, if fresh (else the manual
        weights as ``fallback``, as on tyre-force inputs)."""
        age = self.get_clock().now().nanoseconds * 1e-9 - self.state_received
        fresh = self.tracked is not None and math.isfinite(age) and \
            age <= self.cfg["state_timeout"]
        if not fresh and not self.tuner.constant:
            self._publish(self.manual, "fallback", self.agent_step)
            self.fallbacks += 1
            self.agent_step += 1
            return
        obs = self.tracked[1] if self.tracked is not None else np.zeros(9)
        self._publish_obs(obs, self.agent_step)
