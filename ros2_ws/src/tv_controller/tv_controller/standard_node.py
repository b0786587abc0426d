"""The controller node on standard inputs (``inputs:=standard``), mixed into `ControllerNode`.

Each ``/tv/odom`` message is one control step, k = round(t / control_period): it waits for the
``/tv/imu`` and ``/tv/driver_input`` of its stamp (`StandardInputs`; exact matches at once,
otherwise, after ``driver_input_wait`` — or ``weights_timeout`` with ``stamp_tolerance`` 0,
lockstep — the nearest within the tolerance, else the latest), and, like a VehicleState, for the
tuner's weights of its agent period with ``wait_for_weights``. Then `StandardInputController`
computes the command, published for step k with the odometry's stamp. The node never reads
``/tv/vehicle_state``. Without any IMU message the step is not answered (counted as
``steps_without_imu``; the sim holds the last command).
"""

from __future__ import annotations

import time

import numpy as np
from std_msgs.msg import Header

from tv_common import topics
from tv_controller.measured import StandardSample
from tv_controller.standard_controller import StandardInputController
from tv_controller.standard_inputs import StandardInputs


class StandardControllerMixin:
    """The standard-input half of the controller node (it uses the node's ``cfg``, ``pending``
    timer, ``_weights_for`` and ``_publish_step``)."""

    def _init_standard(self, cfg: dict, vehicle: object, params: object) -> None:
        self.std_core = StandardInputController(
            vehicle, params, cfg["control_period"], cfg["yaw_acceleration"], cfg["wheel_model"])
        # compile / load the numba kernels now, not on the first message of a run
        warm = StandardSample(t=0.0, vx=20.0, vy=0.0, yaw=0.0, r=0.0, x=0.0, y=0.0, a_x=0.0,
                              a_y=0.0, gyro_z=0.0, delta=0.0, tff=np.zeros(4))
        self.std_core.step(warm)
        self.std_core.reset()
        self.std_in = StandardInputs(self, cfg, self._on_odom, self._check_pending_odom)
        self.pending_odom: tuple[object, int, int] | None = None  # (odometry, stamp ns, step)
        self.steps_without_imu = 0

    def _on_odom(self, msg: object, ns: int) -> None:
        if self.pending_odom is not None:  # superseded before it could be answered
            self._compute_odom()
        self.pending_odom = (msg, ns, self.std_in.step_of(ns))
        self.pending_since = time.monotonic()
        self._check_pending_odom()
        if self.pending_odom is not None:
            self.pending_timer.reset()

    def _check_pending_odom(self) -> None:
        if self.pending_odom is None:
            return
        waited = time.monotonic() - self.pending_since
        limit = self.cfg["weights_timeout"] if self.cfg["stamp_tolerance"] == 0.0 else \
            self.cfg["driver_input_wait"]
        pair = self.std_in.pairing.pair(self.pending_odom[1], waited >= limit)
        if pair is None:
            return
        step = self.pending_odom[2]
        weights = self._weights_for(step, force=waited >= self.cfg["weights_timeout"])
        if weights is None:
            return
        if self.cfg["wait_for_weights"] and waited >= self.cfg["weights_timeout"] and \
                step % self.n_agent == 0:
            self.weight_waits_timed_out += 1
        self._compute_odom(pair, weights)

    def _compute_odom(self, pair: tuple | None = None,
                      weights: tuple[np.ndarray, str] | None = None) -> None:
        """Answer the pending odometry (``pair``/``weights`` None: whatever is there now)."""
        msg, ns, step = self.pending_odom
        self.pending_odom = None
        self.pending_timer.cancel()
        if pair is None:
            pair = self.std_in.pairing.pair(ns, force=True)
        if weights is None:
            weights = self._weights_for(step, force=True)
        if pair[0] is None:
            self.steps_without_imu += 1
            return
        imu, di = pair
        sample = self.std_in.sample(msg, ns, imu, di)
        w, source = self._shielded(step, lambda: self.std_core.model_state(sample),
                                   self.std_core.core, sample.delta, sample.tff, *weights)
        out = self.std_core.step(sample, w, checked=True,
                                 choose=self._guard(step, sample.vx, sample.vy, sample.r,
                                                    sample.delta))
        self._publish_step(step, Header(stamp=msg.header.stamp, frame_id=topics.BASE_FRAME), out,
                           out.w_df, self._guarded_source(source))

    def _standard_diagnostics(self) -> dict[str, object]:
        return {**self.std_in.diagnostics(), "steps_without_imu": self.steps_without_imu,
                "wheel_model_mu": round(self.std_core.wheels.mu, 4)
                if self.std_core.wheels is not None else None}
