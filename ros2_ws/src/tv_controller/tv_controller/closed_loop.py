"""In-process closed loop: plant (tv_sim) + manoeuvre + torque-vectoring controller (SPEC §2–4, 7).

Timing: physics step dt_physics (1 ms, RK4), control period dt_control (10 ms), agent period
dt_agent (0.5 s = 50 control steps). Control step k at t_k = k dt_control:

1. driver inputs (δ_k, T_ff,k) = manoeuvre sampled at t_k, held over the period;
2. wheel-frame tyre forces f_x, f_y at the current state x(t_k) (what the sim publishes);
3. `controller_step_nb` → T_cmd,k (same kernel as the ROS controller node);
4. the trace row k records x(t_k), the inputs, forces, errors, P, T_cmd, u_k and W_df;
5. `advance_nb`: dt_control / dt_physics RK4 steps with (δ_k, T_cmd,k) held;
6. terminated if |β(x(t_{k+1}))| > 8° (or the state is non-finite): stop, t_end = t_{k+1}.

W_df is held over an agent period j (control steps 50 j … 50 j + 49). The **observation** at agent
step j is ``[e_x, e_y, e_Mz, vx, vy, ψ, r, X, Y]`` at t_j: the force error the controller computes
at control step 50 j (it depends on the state and driver input only, not on W_df) and the state
x(t_j). So the observation that chooses W_df for period j is exactly row 50 j's error of the trace.
After termination it is the error/state at the terminal state (inputs at that time).

Each agent period is one numba call (`run_steps_nb`); a whole episode with a fixed W_df is one
call. The batch kernels loop over vehicles calling the single-vehicle kernel, so a batch equals the
single runs bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from tv_controller.loop_kernels import (
    errors_batch_nb,
    errors_nb,
    run_batch_nb,
    run_batch_par_nb,
    run_steps_guarded_nb,
    run_steps_nb,
)
from tv_controller.metrics import Metrics, compute_metrics
from tv_controller.observation import (  # noqa: F401 - N_OBS, OBS_NAMES re-exported
    DRIVER_SLOTS,
    N_OBS,
    OBS_NAMES,
    check_layout,
    driver_table,
)
from tv_controller.observation_box import ObservationBox, check_hold
from tv_controller.params import (
    ControllerParams,
    controller_array,
    initial_estimate,
    validate_w_df,
)
from tv_controller.scenario import ResolvedScenario, resolve_scenario, sample_driver_inputs
from tv_controller.sideslip_shield import SideslipShield
from tv_controller.trace import N_TRACE, T_BETA, T_ERR, Trace
from tv_sim.params import SimConfig, VehicleParams, load_params, validate_mu
from tv_sim.vehicle import N_STATE, initial_state

WdfSpec = (
    None | float | Sequence[float] | np.ndarray | Callable[[int, np.ndarray], Any]
)


@dataclass(frozen=True)
class PeriodResult:
    """Outcome of one agent period (single vehicle; batch: leading axis N on every array).

    observation: [e_x, e_y, e_Mz, vx, vy, ψ, r, X, Y] at the next agent step (see module doc);
    mean_sq_error: mean over the period's control steps of (e_x², e_y², e_Mz²);
    max_abs_error: max over the period of (|e_x|, |e_y|, |e_Mz|);
    terminated: |β| > 8° reached in this period; truncated: episode time is up (not terminated);
    agent_step: index of the period just run; t: time of the observation, s;
    n_steps: control steps run in the period; n_clipped: W_df entries clipped to the bounds;
    max_abs_beta: max |β| over the period's control steps, rad.
    """

    observation: np.ndarray
    mean_sq_error: np.ndarray
    max_abs_error: np.ndarray
    terminated: Any
    truncated: Any
    agent_step: int
    t: Any
    n_steps: Any
    n_clipped: Any
    max_abs_beta: Any = None


class _Base:
    def __init__(
        self,
        vehicle_params: VehicleParams | str | None = None,
        controller_params: ControllerParams | None = None,
        sim_config: SimConfig | None = None,
        tv_enabled: bool = True,
        controller_vehicle_params: VehicleParams | None = None,
        parallel: bool = False,
    ) -> None:
        if vehicle_params is None or isinstance(vehicle_params, str):
            vehicle_params = load_params(vehicle_params or "paper")
        self.vehicle_params = vehicle_params
        self.controller_params = controller_params or ControllerParams()
        self.sim_config = sim_config or SimConfig()
        self.tv_enabled = bool(tv_enabled)
        self.parallel = bool(parallel)
        self.p = vehicle_params.as_array()
        self.controller_vehicle_params = controller_vehicle_params
        self.c = controller_array(controller_vehicle_params or vehicle_params,
                                  self.controller_params, self.sim_config.dt_control)
        self.n_sub = self.sim_config.substeps
        self.steps_per_agent = self.sim_config.control_steps_per_agent
        self.dt_control = self.sim_config.dt_control
        self.dt_physics = self.sim_config.dt_physics
        self.scenario: ResolvedScenario | None = None

    #: what entries 5, 7, 8 of the observation hold: ``pose`` (ψ, X, Y, the paper's) or
    #: ``driver`` (δ, T̄_ff, dT̄_ff/dt: `tv_controller.observation`)
    observation_layout = "pose"

    def set_observation_layout(self, layout: str) -> None:
        """From the next observation on, entries 5, 7, 8 in ``layout`` (`OBSERVATION_LAYOUTS`)."""
        self.observation_layout = check_layout(layout)

    def _run_layout(self, w_df: Any) -> str:
        """The layout a `run` with ``w_df`` observes in: a callable's ``observation_layout``
        (`tv_rl_tuner.tuners.schedule`) if it has one, else the loop's."""
        layout = getattr(w_df, "observation_layout", None) if callable(w_df) else None
        return self.observation_layout if layout is None else check_layout(layout)

    _driver: np.ndarray | None = None  # the episode's `observation.driver_table`, when needed

    def _driver_entries(self, k: Any) -> np.ndarray:
        """(…, 3) driver entries at control step(s) ``k`` (`observation.driver_features`)."""
        if self._driver is None:
            self._driver = driver_table(self.delta_seq, self.tff_seq, self.dt_control)
        if self.delta_seq.ndim == 1:
            return self._driver[min(int(k), self.delta_seq.shape[-1] - 1)]
        return self._driver[np.arange(len(k)), np.minimum(k, self.delta_seq.shape[-1] - 1)]

    #: box, fallback W_df, hold (agent periods)
    in_period_guard: tuple[ObservationBox, np.ndarray, int] | None = None
    guard_steps = 0  # control steps of this episode the in-period guard ran on the fallback

    def set_in_period_guard(self, box: ObservationBox | None,
                            fallback: Any = None, hold: int = 0) -> None:
        """From now on, from the first control step of an agent period whose force error,
        (vx, vy, r), friction estimate μ̂ and, if ``box`` bounds them, the driver's road-wheel
        angle and its rate leave ``box`` (one of `observation_box.STEP_BOX_ENTRIES`; a box of the
        `GUARDED` entries only leaves μ̂ out), the rest of that period runs on ``fallback``
        (default the manual W_df), and so do the ``hold`` agent periods after it, as the
        controller node with ``domain_guard_box`` does (`observation_box.InPeriodGuard`; the
        controller's half of the domain guard, beyond the paper); None removes the guard.
        Single-vehicle loops only."""
        if box is None:
            self.in_period_guard = None
            return
        w, _ = self._w(self.controller_params.w_df_manual if fallback is None else fallback)
        self.in_period_guard = (box, w, check_hold(hold))

    sideslip_shield: SideslipShield | None = None

    @property
    def shield_periods(self) -> int:
        """Agent periods of this episode the shield put on the manual W_df."""
        return 0 if self.sideslip_shield is None else self.sideslip_shield.periods_vetoed

    def set_sideslip_shield(self, on: bool = True, horizon: int = 1) -> None:
        """Turn the sideslip shield (`tv_controller.sideslip_shield`, beyond the paper) on or
        off: at the start of every agent period a W_df whose one-period model prediction
        reaches a larger peak |β| than the manual W_df's is replaced by the manual W_df, as the
        controller node with ``sideslip_shield: enabled`` does. The model is the controller's
        nominal vehicle on μ̂; a constant W_df then runs period by period as well. ``horizon``:
        agent periods predicted (`SideslipShield.horizon`; 1, the default, was chosen on
        validation). Single-vehicle loops only (`ClosedLoop`, `StandardInputLoop`)."""
        if not on:
            self.sideslip_shield = None
            return
        vp = self.controller_vehicle_params or self.vehicle_params
        self.sideslip_shield = SideslipShield(vp.as_array(), self.c,
                                              self.controller_params.w_df_manual_array,
                                              self.steps_per_agent, self.dt_control,
                                              horizon=horizon)

    def _w(self, w: Any) -> tuple[np.ndarray, int]:
        cp = self.controller_params
        return validate_w_df(w, cp.w_df_min, cp.w_df_max)

    def _setup(self, scenario: Any, duration: float | None) -> None:
        self.scenario = resolve_scenario(scenario, duration)
        dur = float(self.scenario.duration)
        if not (math.isfinite(dur) and dur > 0):
            raise ValueError(f"duration must be finite and > 0, got {dur}")
        self.n_steps = int(round(dur / self.dt_control))
        self.n_agent_steps = -(-self.n_steps // self.steps_per_agent)
        self.duration = self.n_steps * self.dt_control


class ClosedLoop(_Base):
    """Single-vehicle in-process closed loop.

    Typical use (Gymnasium env)::

        cl = ClosedLoop()
        obs = cl.reset(mu=0.5, v0=27.8, scenario="paper")       # obs (9,), SI
        while not cl.done:
            res = cl.run_agent_period(w_df)                       # 50 control steps
        trace, metrics = cl.trace(), cl.metrics()

    or a whole run: ``trace, metrics = cl.run(0.4, 27.8, "paper", w_df=[100] * 4)``.

    `set_in_period_guard` adds the controller's half of the domain guard and
    `set_sideslip_shield` the sideslip shield (both beyond the paper).
    """

    def reset(self, mu: float | None = None, v0: float | None = None, scenario: Any = "paper",
              duration: float | None = None) -> np.ndarray:
        """Start an episode: μ (-), v0 (m/s; None → scenario default), scenario, duration (s).
        Returns the observation at agent step 0."""
        self._setup(scenario, duration)
        sc = self.scenario
        mu = sc.mu if mu is None else mu
        v0 = sc.v0 if v0 is None else v0
        if mu is None or v0 is None:
            raise ValueError("mu and v0 are required for this scenario")
        self.mu = float(validate_mu(mu))
        self.v0 = float(v0)
        self.x = initial_state(self.v0)
        self.u = np.zeros(4)
        self.est = initial_estimate(self.c)
        self.delta_seq, self.tff_seq = sample_driver_inputs(sc.manoeuvre, self.n_steps,
                                                            self.dt_control)
        self._driver = None
        self.buf = np.empty((self.n_steps, N_TRACE))
        self.k = 0
        self.agent_step = 0
        self.terminated = False
        self.n_clipped = 0
        self.guard_steps = 0
        self._latch = np.zeros(2, dtype=np.int64)  # the in-period guard's (run_steps_guarded_nb)
        if self.sideslip_shield is not None:
            self.sideslip_shield.reset()
        return self.observation()

    @property
    def done(self) -> bool:
        """Episode over (terminated or time up)."""
        return self.terminated or self.k >= self.n_steps

    def observation(self) -> np.ndarray:
        """[e_x, e_y, e_Mz, vx, vy, ψ, r, X, Y] at the current control step (SI; δ, T̄_ff,
        dT̄_ff/dt in place of ψ, X, Y with the ``driver`` layout)."""
        err = np.empty(3)
        k = min(self.k, self.n_steps)
        errors_nb(self.x, self.delta_seq[k], self.tff_seq[k], self.mu, self.p, self.c, self.est,
                  err)
        obs = np.concatenate([err, self.x[:6]])
        if self.observation_layout == "driver":
            obs[list(DRIVER_SLOTS)] = self._driver_entries(k)
        return obs

    def _run_to(self, k1: int, w: np.ndarray) -> None:
        if self.in_period_guard is not None:
            box, fallback, hold = self.in_period_guard
            low, high = box.arrays()
            kn, term, replaced = run_steps_guarded_nb(
                self.x, self.u, self.est, self.mu, self.p, self.c, self.delta_seq, self.tff_seq,
                w, fallback, low, high, self.steps_per_agent, self.k, k1, self.n_sub,
                self.dt_physics, self.dt_control, self.tv_enabled, self.buf, hold, self._latch)
            self.guard_steps += int(replaced)
        else:
            kn, term = run_steps_nb(
                self.x, self.u, self.est, self.mu, self.p, self.c, self.delta_seq, self.tff_seq,
                w, self.k, k1, self.n_sub, self.dt_physics, self.dt_control, self.tv_enabled,
                self.buf)
        self.k = int(kn)
        self.terminated = bool(term)

    def run_agent_period(self, w_df: Any = None) -> PeriodResult:
        """Run one agent period with W_df (4,) (None → manual); returns a `PeriodResult`."""
        if self.done:
            raise RuntimeError("episode is over; call reset()")
        w, n = self._w(self.controller_params.w_df_manual if w_df is None else w_df)
        self.n_clipped += n
        k0 = self.k
        shield = self.sideslip_shield
        if shield is not None and self.tv_enabled:
            w = shield.choose(self.x, self.u, self.est, self.delta_seq[k0], self.tff_seq[k0], w)
        self._run_to(min(k0 + self.steps_per_agent, self.n_steps), w)
        e = self.buf[k0 : self.k, T_ERR : T_ERR + 3]
        j = self.agent_step
        self.agent_step += 1
        return PeriodResult(
            observation=self.observation(),
            mean_sq_error=np.mean(e**2, axis=0),
            max_abs_error=np.max(np.abs(e), axis=0),
            terminated=self.terminated,
            truncated=(not self.terminated) and self.k >= self.n_steps,
            agent_step=j,
            t=self.k * self.dt_control,
            n_steps=self.k - k0,
            n_clipped=n,
            max_abs_beta=float(np.max(np.abs(self.buf[k0 : self.k, T_BETA]))),
        )

    def run_rest(self, w_df: Any = None) -> None:
        """Run the rest of the episode on one W_df (4,) (None → manual) in one kernel call,
        without the sideslip shield (`run`'s fast path). The kernel releases the GIL, so this
        may run in a worker thread while other threads use other loops."""
        w, n = self._w(self.controller_params.w_df_manual if w_df is None else w_df)
        self.n_clipped += n
        self._run_to(self.n_steps, w)

    def trace(self) -> Trace:
        """Trace of the control steps run so far (copy)."""
        return Trace(self.buf[: self.k].copy(), self.x.copy(), self.terminated,
                     self.k * self.dt_control, self.mu, self.v0, self.tv_enabled, self.n_clipped)

    def metrics(self) -> Metrics:
        return compute_metrics(self.trace(), self.c)

    def run(self, mu: float | None = None, v0: float | None = None, scenario: Any = "paper",
            w_df: WdfSpec = None, duration: float | None = None) -> tuple[Trace, Metrics]:
        """Whole episode. w_df: None (manual), constant (4,), per-agent-step array
        (n_agent_steps, 4) (the last row is held if shorter), or a callable
        ``policy(agent_step, observation (9,)) -> w_df (4,)``; a callable with an
        ``observation_layout`` attribute (`tv_rl_tuner.tuners.schedule`) gets its observations
        in that layout (the loop's own is restored afterwards)."""
        layout = self._run_layout(w_df)
        if layout != self.observation_layout:
            own = self.observation_layout
            self.set_observation_layout(layout)
            try:
                return self.run(mu, v0, scenario, w_df, duration)
            finally:
                self.observation_layout = own
        obs = self.reset(mu, v0, scenario, duration)
        if self.sideslip_shield is None and (
                w_df is None or (not callable(w_df) and np.ndim(w_df) == 1)):
            self.run_rest(w_df)  # fast path: one kernel call
        else:
            sched = None if callable(w_df) else np.asarray(
                self.controller_params.w_df_manual if w_df is None else w_df, dtype=np.float64)
            if sched is not None and sched.ndim == 1:
                sched = sched[None, :]  # a constant W_df, period by period (the shield)
            if sched is not None and (sched.ndim != 2 or len(sched) == 0):
                raise ValueError(f"w_df schedule must have shape (n_agent_steps, 4), "
                                 f"got {sched.shape}")
            while not self.done:
                j = self.agent_step
                w = w_df(j, obs) if sched is None else sched[min(j, len(sched) - 1)]
                obs = self.run_agent_period(w).observation
        tr = self.trace()
        return tr, compute_metrics(tr, self.c)


class BatchClosedLoop(_Base):
    """N independent vehicles (own μ, v0, W_df), same manoeuvre; equals N single runs.

    ``reset(mu (N,), v0 (N,), scenario) -> obs (N, 9)``; ``run_agent_period(w_df (N, 4) or (4,))``
    returns a `PeriodResult` with a leading N axis. Vehicles that are done are skipped.
    """

    def reset(self, mu: Any = None, v0: Any = None, scenario: Any = "paper",
              duration: float | None = None) -> np.ndarray:
        """Start N episodes: μ (N,) or scalar, v0 (N,) m/s or scalar. Returns obs (N, 9)."""
        self._setup(scenario, duration)
        mu = self.scenario.mu if mu is None else mu
        v0 = self.scenario.v0 if v0 is None else v0
        if mu is None or v0 is None:
            raise ValueError("mu and v0 are required for this scenario")
        mu_a = np.atleast_1d(validate_mu(mu)).astype(np.float64)
        v0_a = np.atleast_1d(np.asarray(v0, dtype=np.float64))
        n = max(mu_a.size, v0_a.size)
        self.mu = np.ascontiguousarray(np.broadcast_to(mu_a, (n,)))
        self.v0 = np.ascontiguousarray(np.broadcast_to(v0_a, (n,)))
        if not np.all(np.isfinite(self.v0)):
            raise ValueError("v0 must be finite")
        self.N = n
        self.X = np.zeros((n, N_STATE))
        self.X[:, 0] = self.v0
        self.U = np.zeros((n, 4))
        self.EST = np.tile(initial_estimate(self.c), (n, 1))
        d, t = sample_driver_inputs(self.scenario.manoeuvre, self.n_steps, self.dt_control)
        self.delta_seq = np.ascontiguousarray(np.broadcast_to(d, (n, d.size)))
        self.tff_seq = np.ascontiguousarray(np.broadcast_to(t, (n, *t.shape)))
        self._driver = None
        self.buf = np.empty((n, self.n_steps, N_TRACE))
        self.k_next = np.zeros(n, dtype=np.int64)
        self.terminated = np.zeros(n, dtype=np.bool_)
        self.agent_step = 0
        self.n_clipped = np.zeros(n, dtype=np.int64)
        return self.observation()

    @property
    def done(self) -> bool:
        """All vehicles done."""
        return bool(np.all(self.terminated | (self.k_next >= self.n_steps)))

    def observation(self) -> np.ndarray:
        err = np.empty((self.N, 3))
        k = np.minimum(self.k_next, self.n_steps)
        errors_batch_nb(self.X, self.EST, self.delta_seq, self.tff_seq, k, self.mu, self.p, self.c,
                        err)
        obs = np.concatenate([err, self.X[:, :6]], axis=1)
        if self.observation_layout == "driver":
            obs[:, list(DRIVER_SLOTS)] = self._driver_entries(k)
        return obs

    def set_sideslip_shield(self, on: bool = True, horizon: int = 1) -> None:
        if on:
            raise ValueError("the sideslip shield runs in single-vehicle loops only")

    def _run_to(self, k1: int, W: np.ndarray) -> None:
        kern = run_batch_par_nb if self.parallel else run_batch_nb
        kern(self.X, self.U, self.EST, self.mu, self.p, self.c, self.delta_seq, self.tff_seq, W,
             self.k_next, self.terminated, k1, self.n_sub, self.dt_physics, self.dt_control,
             self.tv_enabled, self.buf)

    def _weights(self, w_df: Any) -> tuple[np.ndarray, np.ndarray]:
        w = self.controller_params.w_df_manual if w_df is None else w_df
        arr = np.asarray(w, dtype=np.float64)
        if arr.ndim == 1:
            arr = np.broadcast_to(arr, (self.N, arr.shape[0]))
        if arr.shape != (self.N, 4):
            raise ValueError(f"W_df must have shape (4,) or ({self.N}, 4), got {arr.shape}")
        out = np.empty((self.N, 4))
        n = np.zeros(self.N, dtype=np.int64)
        for i in range(self.N):
            out[i], n[i] = self._w(arr[i])
        return out, n

    def run_agent_period(self, w_df: Any = None) -> PeriodResult:
        if self.done:
            raise RuntimeError("all episodes are over; call reset()")
        W, n = self._weights(w_df)
        self.n_clipped += n
        k0 = self.k_next.copy()
        k1 = min((self.agent_step + 1) * self.steps_per_agent, self.n_steps)
        was_done = self.terminated | (k0 >= self.n_steps)
        self._run_to(k1, W)
        msq = np.full((self.N, 3), np.nan)
        mabs = np.full((self.N, 3), np.nan)
        mbeta = np.full(self.N, np.nan)
        for i in range(self.N):
            if self.k_next[i] > k0[i]:
                e = self.buf[i, k0[i] : self.k_next[i], T_ERR : T_ERR + 3]
                msq[i] = np.mean(e**2, axis=0)
                mabs[i] = np.max(np.abs(e), axis=0)
                mbeta[i] = np.max(np.abs(self.buf[i, k0[i] : self.k_next[i], T_BETA]))
        j = self.agent_step
        self.agent_step += 1
        return PeriodResult(
            observation=self.observation(),
            mean_sq_error=msq,
            max_abs_error=mabs,
            terminated=self.terminated & ~was_done,
            truncated=~self.terminated & (self.k_next >= self.n_steps) & ~was_done,
            agent_step=j,
            t=self.k_next * self.dt_control,
            n_steps=self.k_next - k0,
            n_clipped=n,
            max_abs_beta=mbeta,
        )

    def traces(self) -> list[Trace]:
        return [
            Trace(self.buf[i, : self.k_next[i]].copy(), self.X[i].copy(),
                  bool(self.terminated[i]), float(self.k_next[i] * self.dt_control),
                  float(self.mu[i]), float(self.v0[i]), self.tv_enabled, int(self.n_clipped[i]))
            for i in range(self.N)
        ]

    def metrics(self) -> list[Metrics]:
        return [compute_metrics(tr, self.c) for tr in self.traces()]

    def run(self, mu: Any, v0: Any, scenario: Any = "paper", w_df: Any = None,
            duration: float | None = None) -> tuple[list[Trace], list[Metrics]]:
        """Whole batch episode. w_df: None, (4,), (N, 4) constant, (n_agent_steps, N, 4)
        schedule, or ``policy(agent_step, obs (N, 9)) -> (N, 4)``."""
        obs = self.reset(mu, v0, scenario, duration)
        arr = None if (w_df is None or callable(w_df)) else np.asarray(w_df, dtype=np.float64)
        if w_df is None or (arr is not None and arr.ndim <= 2):
            W, n = self._weights(w_df)
            self.n_clipped += n
            self._run_to(self.n_steps, W)
        else:
            while not self.done:
                j = self.agent_step
                w = w_df(j, obs) if arr is None else arr[min(j, len(arr) - 1)]
                obs = self.run_agent_period(w).observation
        trs = self.traces()
        return trs, [compute_metrics(tr, self.c) for tr in trs]
