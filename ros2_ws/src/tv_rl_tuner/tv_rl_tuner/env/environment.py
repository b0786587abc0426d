"""Gymnasium environment of the W_df tuning MDP (SPEC §5, paper §IV).

One `step` is one agent period (Ts = 0.5 s = 50 control steps of the in-process closed loop,
`tv_controller.closed_loop`) with the chosen W_df diagonal held.

* **Action** — ``Box(40, 1000, (4,), float64)``: the four diagonal entries of W_df (FL, FR, RL,
  RR) in W_df units. The DDPG agent maps its tanh output onto these bounds itself
  (`tv_rl_tuner.env.spaces.action_to_weights`); out-of-bound actions are clipped by the controller
  (counted in ``info["n_clipped"]``).
* **Observation** — ``Box(-inf, inf, (9,), float64)``: the raw ``[e_x, e_y, e_Mz, vx, vy, ψ, r,
  X, Y]`` in SI units (N, N, N m, m/s, m/s, rad, rad/s, m, m) at the agent step; the agent scales
  it (`tv_rl_tuner.env.spaces.scale_observation`). Both spaces are float64, as the plant.
* **Reward** — the ``objective`` (`tv_rl_tuner.env.objective`): ``relative`` (the default: the
  improvement over the manual tuning of the same episode, whose reference run is made at every
  reset — for the next option-free episode already during this one, in a worker thread, so that
  training uses both cores; the same numbers either way) or ``paper`` (paper units,
  `tv_rl_tuner.env.reward.reward_terms`: ``r = −0.01 (10 ē_x² + 5 ē_y² + 5 ē_Mz²) + 6 M + N``,
  with other ``reward_weights`` (w_x, w_y, w_Mz) for the
  experiment of docs/beyond_paper.md).
* **Termination** when |β| > 8° (or a non-finite state); **truncation** after the episode's
  duration (15 s = 30 agent steps).
* **Conditions** — per episode μ ~ U[0.4, 0.6] and v0 ~ U[80, 130] km/h from ``self.np_random``
  (seeded by ``reset(seed=…)``), manoeuvre ``paper``. ``reset(options={"mu": …, "v0_kmh": …,
  "scenario": …})`` fixes any of them; both draws are made on every reset anyway so that the
  random stream does not depend on the options.

`BatchTorqueVectoringEnv` steps N such episodes at once on `BatchClosedLoop` (same numbers as N
single environments with the same conditions; no auto-reset, see its docstring).
"""

from __future__ import annotations

import copy
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from numpy.typing import ArrayLike, NDArray

from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import N_OBS, BatchClosedLoop, ClosedLoop
from tv_controller.params import ControllerParams
from tv_rl_tuner.env.objective import (
    DEFAULT_OBJECTIVE,
    LearnerTerms,
    Objective,
    PeriodStats,
    Reference,
    make_objective,
    reference_of,
    reference_run,
)
from tv_rl_tuner.env.reward import (
    ERROR_WEIGHTS,
    batch_reward_terms,
    check_error_weights,
    reward_terms,
)
from tv_sim.params import SimConfig, VehicleParams

#: Training distribution (SPEC §5).
MU_RANGE = (0.4, 0.6)
V0_KMH_RANGE = (80.0, 130.0)
#: width of the low-μ end of a μ range (-): ``low_mu_fraction``'s band, and the checkpoint
#: selection's low-μ conditions (`training.selection.low_mu_selection_conditions`)
LOW_MU_BAND = 0.05


def low_mu_band(mu_range: tuple[float, float]) -> tuple[float, float]:
    """The low-μ end of ``mu_range``: [μ_lo, min(μ_lo + `LOW_MU_BAND`, μ_hi)]."""
    lo = float(mu_range[0])
    return lo, min(lo + LOW_MU_BAND, float(mu_range[1]))
TRAIN_SCENARIO = "paper"
EPISODE_DURATION_S = 15.0

DTYPE = np.float64


# ----------------------------------------------------------------------------- helpers
def _observation_space() -> spaces.Box:
    return spaces.Box(-np.inf, np.inf, shape=(N_OBS,), dtype=DTYPE)


def _action_space(cp: ControllerParams) -> spaces.Box:
    return spaces.Box(cp.w_df_min, cp.w_df_max, shape=(4,), dtype=DTYPE)


def _check_range(name: str, rng: tuple[float, float]) -> tuple[float, float]:
    lo, hi = float(rng[0]), float(rng[1])
    if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 < lo <= hi):
        raise ValueError(f"{name} must be a finite (low, high) with 0 < low <= high, got {rng!r}")
    return lo, hi


_OPTION_KEYS = {"mu", "v0_kmh", "scenario"}


def _check_options(options: dict[str, Any] | None) -> dict[str, Any]:
    options = dict(options or {})
    unknown = set(options) - _OPTION_KEYS
    if unknown:
        raise ValueError(
            f"unknown reset option(s) {sorted(unknown)}; known: {sorted(_OPTION_KEYS)}")
    return options


class _Common:
    """Shared construction of the single and batched environments."""

    def _init_common(self, vehicle_params, controller_params, sim_config, scenario, mu_range,
                     v0_kmh_range, duration, reward_weights=ERROR_WEIGHTS,
                     objective: str | Objective = DEFAULT_OBJECTIVE,
                     action_cost: float = 0.0, beta_hinge: str = "episode",
                     beta_step: float = 0.0, ex_hinge: float = 0.0) -> None:
        self.reward_weights = check_error_weights(reward_weights)
        self.objective = objective if isinstance(objective, Objective) else \
            make_objective(objective, self.reward_weights)
        if self.objective.name != "paper" and self.reward_weights != ERROR_WEIGHTS:
            raise ValueError("reward_weights apply to the paper objective only")
        self.action_cost = float(action_cost)
        if not (np.isfinite(self.action_cost) and self.action_cost >= 0.0):
            raise ValueError(f"action_cost must be a finite number >= 0, got {action_cost}")
        if self.action_cost and self.objective.name == "paper":
            raise ValueError("action_cost applies to the objectives beyond the paper's only")
        self.learner_terms = LearnerTerms(beta_hinge, beta_step, ex_hinge)
        if self.learner_terms.changes_reward and self.objective.name == "paper":
            raise ValueError("beta_hinge, beta_step and ex_hinge apply to the objectives beyond "
                             "the paper's only")
        self.controller_params = controller_params or ControllerParams()
        self._w_manual = np.asarray(self.controller_params.w_df_manual, dtype=np.float64)
        self.sim_config = sim_config or SimConfig()
        self.vehicle_params = vehicle_params
        self.scenario = scenario
        self.mu_range = _check_range("mu_range", mu_range)
        self.v0_kmh_range = _check_range("v0_kmh_range", v0_kmh_range)
        self.duration = float(duration)
        steps = self.duration / self.sim_config.dt_agent
        self.max_episode_steps = int(np.ceil(steps - 1e-9))
        self.ref_loop = ClosedLoop(vehicle_params, self.controller_params, self.sim_config) \
            if self.objective.needs_reference else None

    def _shaped(self, reward: float, w_df: NDArray[np.float64]) -> float:
        """``reward − λ_a · mean_i ln(W_i / W_manual,i)²`` (``action_cost`` λ_a, W clipped to
        the bounds): the learner's action regularisation towards the manual W_df."""
        if not self.action_cost:
            return reward
        cp = self.controller_params
        dev = np.log(np.clip(w_df, cp.w_df_min, cp.w_df_max) / self._w_manual)
        return reward - self.action_cost * float(np.mean(dev ** 2))

    def _reference(self, mu: float, v0_kmh: float, scenario: Any) -> Reference | None:
        """The manual run of this episode (``relative`` objective), else None."""
        if self.ref_loop is None:
            return None
        return reference_run(self.ref_loop, mu, kmh_to_mps(v0_kmh), scenario, self.duration)

    low_mu_fraction: float = 0.0

    def _set_low_mu_fraction(self, fraction: float) -> None:
        fraction = float(fraction)
        if not (np.isfinite(fraction) and 0.0 <= fraction <= 1.0):
            raise ValueError(f"low_mu_fraction must be in [0, 1], got {fraction}")
        self.low_mu_fraction = fraction

    def _draw(self, rng: np.random.Generator, n: int | None) -> tuple[Any, Any]:
        """An episode's (μ, v0 km/h): uniform over the ranges; with ``low_mu_fraction`` p > 0,
        μ is then redrawn from the low-μ band U[μ_lo, μ_lo + `LOW_MU_BAND`] with probability p
        (two more draws per episode; none with p = 0, so the paper's draws are unchanged)."""
        mu = rng.uniform(*self.mu_range, size=n)
        v0 = rng.uniform(*self.v0_kmh_range, size=n)
        if self.low_mu_fraction > 0.0:
            band = rng.uniform(*low_mu_band(self.mu_range), size=n)
            mu = np.where(rng.uniform(size=n) < self.low_mu_fraction, band, mu)
            mu = float(mu) if n is None else mu
        return mu, v0


# ----------------------------------------------------------------------------- single env
class TorqueVectoringEnv(_Common, gym.Env):
    """Single-vehicle W_df tuning environment (see the module docstring).

    Args:
        vehicle_params: plant parameters (None → ``paper``), or a parameter-set name.
        controller_params: controller parameters (W_df bounds, manual W_df, …).
        sim_config: time steps (dt_agent = 0.5 s).
        scenario: default manoeuvre/scenario name (``paper``).
        mu_range, v0_kmh_range: training distribution of μ (-) and v0 (km/h).
        duration: episode length, s (15 s = 30 agent steps).
        reward_weights: error weights (w_x, w_y, w_Mz) of the paper objective's reward; default
            (10, 5, 5) = the paper's (other values: docs/beyond_paper.md).
        objective: ``relative`` (default) or ``paper`` (`tv_rl_tuner.env.objective`).
        action_cost: λ_a ≥ 0 of the learner's action regularisation (beyond the paper; not
            with ``paper``): every period's reward loses λ_a · mean_i ln(W_i / W_manual,i)², so
            weights away from manual must pay for themselves; 0 = none (the env's default).
            The objective itself (`tv eval`, the GA) does not contain it.
        beta_hinge: the β hinge's threshold in the learner's reward (beyond the paper; not with
            ``paper``): ``episode`` (default) the manual run's max |β| over the episode, as the
            objective; ``so_far`` its peak up to the end of the period
            (`tv_rl_tuner.env.objective.BETA_HINGES`).
        beta_step: C ≥ 0 added to the cost of every period above the β hinge's threshold
            (beyond the paper; not with ``paper``; 0 = none, the default).
        ex_hinge: λ_x ≥ 0 of the learner's hinge on max |e_x| above the manual run's (beyond the
            paper; not with ``paper``; 0 = none, the default;
            `tv_rl_tuner.env.objective.LearnerTerms`).
        prefetch_reference: after a reset without ``mu``/``v0_kmh`` options, start the manual
            reference run of the next such episode (its conditions drawn from a copy of
            ``np_random``) in a worker thread while this episode runs (``relative`` only; the
            kernel releases the GIL). A next reset with other conditions (a seed, options)
            computes its own; results are identical with and without. False: no thread.
        observation_layout: ``pose`` (ψ, X, Y: the paper's) or ``driver`` (the driver's inputs
            δ, T̄_ff, dT̄_ff/dt in their entries, `tv_controller.observation`; beyond the paper,
            ``tv train --observation driver``).
        low_mu_fraction: share p ∈ [0, 1] of the drawn episodes whose μ is redrawn from the
            low-μ end of ``mu_range`` (within `LOW_MU_BAND`; beyond the paper, ``tv train
            --low-mu-fraction``); 0 (default): the paper's uniform μ.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        vehicle_params: VehicleParams | str | None = None,
        controller_params: ControllerParams | None = None,
        sim_config: SimConfig | None = None,
        scenario: str = TRAIN_SCENARIO,
        mu_range: tuple[float, float] = MU_RANGE,
        v0_kmh_range: tuple[float, float] = V0_KMH_RANGE,
        duration: float = EPISODE_DURATION_S,
        reward_weights: ArrayLike = ERROR_WEIGHTS,
        objective: str | Objective = DEFAULT_OBJECTIVE,
        action_cost: float = 0.0,
        beta_hinge: str = "episode",
        beta_step: float = 0.0,
        ex_hinge: float = 0.0,
        prefetch_reference: bool = True,
        observation_layout: str = "pose",
        low_mu_fraction: float = 0.0,
    ) -> None:
        super().__init__()
        self._init_common(vehicle_params, controller_params, sim_config, scenario, mu_range,
                          v0_kmh_range, duration, reward_weights, objective, action_cost,
                          beta_hinge, beta_step, ex_hinge)
        self._set_low_mu_fraction(low_mu_fraction)
        self.loop = ClosedLoop(vehicle_params, self.controller_params, self.sim_config)
        self.loop.set_observation_layout(observation_layout)
        self.prefetch_reference = bool(prefetch_reference)
        self._executor: ThreadPoolExecutor | None = None  # created at the first prefetch
        self._pending: tuple[tuple[float, float], Future] | None = None
        self.observation_space = _observation_space()
        self.action_space = _action_space(self.controller_params)
        self.mu: float | None = None
        self.v0_kmh: float | None = None
        self.episode_scenario: str | None = None
        self._over = True

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[NDArray[np.float64], dict]:
        super().reset(seed=seed)
        options = _check_options(options)
        mu, v0 = self._draw(self.np_random, None)
        self.mu = float(options.get("mu", mu))
        self.v0_kmh = float(options.get("v0_kmh", v0))
        self.episode_scenario = options.get("scenario", self.scenario)
        obs = self.loop.reset(self.mu, kmh_to_mps(self.v0_kmh), self.episode_scenario,
                              self.duration)
        self.ref = self._episode_reference()
        if not ({"mu", "v0_kmh", "scenario"} & options.keys()):
            self._prefetch_next_reference()
        self._over = False
        return obs.astype(DTYPE), self._info_base()

    def _episode_reference(self) -> Reference | None:
        """This episode's reference run: the prefetched one if it has these conditions."""
        pending = self._pending
        if pending is not None:
            conditions, future = pending
            try:
                future.result()  # waited for in any case: ref_loop is then free
            finally:  # interrupted while waiting (Ctrl-C): the next reset waits again
                if future.done():
                    self._pending = None
            if conditions == (self.mu, self.v0_kmh) and self.episode_scenario is self.scenario:
                return reference_of(self.ref_loop)
        return self._reference(self.mu, self.v0_kmh, self.episode_scenario)

    def _prefetch_next_reference(self) -> None:
        """Start the reference run of the next option-free, unseeded reset (`reset`'s draw on a
        copy of ``np_random``): its reset here, its kernel in the worker thread (only the
        kernel: Python work there would hold the GIL against this thread's learning)."""
        if self.ref_loop is None or not self.prefetch_reference:
            return
        mu, v0 = self._draw(copy.deepcopy(self.np_random), None)
        mu, v0 = float(mu), float(v0)
        self.ref_loop.reset(mu, kmh_to_mps(v0), self.scenario, self.duration)
        if self._executor is None:
            self._executor = ThreadPoolExecutor(1, thread_name_prefix="tv-reference")
        self._pending = ((mu, v0), self._executor.submit(self.ref_loop.run_rest))

    def close(self) -> None:
        """Stop the reference worker thread (if any); the environment stays usable."""
        pending, self._pending = self._pending, None
        if pending is not None:
            pending[1].cancel()
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None
        super().close()

    def step(self, action: ArrayLike) -> tuple[NDArray[np.float64], float, bool, bool, dict]:
        if self._over:
            raise RuntimeError("episode is over; call reset()")
        action = np.asarray(action, dtype=np.float64)
        res = self.loop.run_agent_period(action)
        if self.objective.name == "paper":
            terms = reward_terms(res.mean_sq_error, res.max_abs_error, res.terminated,
                                 self.reward_weights).as_dict()
        else:
            stats = PeriodStats(res.mean_sq_error, res.max_abs_error, res.max_abs_beta,
                                bool(res.terminated))
            r = self._shaped(self.objective.period_reward(stats, int(res.agent_step), self.ref,
                                                       self.learner_terms),
                             action)
            terms = {"reward": r, "cost": -r}
        terminated, truncated = bool(res.terminated), bool(res.truncated)
        self._over = terminated or truncated or self.loop.done
        info = self._info_base()
        info.update(
            agent_step=int(res.agent_step),
            t=float(res.t),
            mean_sq_error=np.asarray(res.mean_sq_error),
            max_abs_error=np.asarray(res.max_abs_error),
            n_clipped=int(res.n_clipped),
            max_abs_beta=float(res.max_abs_beta),
            **terms,
        )
        return res.observation.astype(DTYPE), terms["reward"], terminated, truncated, info

    def _info_base(self) -> dict[str, Any]:
        return {"mu": self.mu, "v0_kmh": self.v0_kmh, "scenario": self.episode_scenario}


# ----------------------------------------------------------------------------- batch env
class BatchTorqueVectoringEnv(_Common):
    """N episodes stepped at once on `BatchClosedLoop`; equals N `TorqueVectoringEnv`.

    ``reset(seed, options) -> (obs (N, 9), info)``; ``step(actions (N, 4)) -> (obs (N, 9),
    rewards (N,), terminated (N,), truncated (N,), info)``. Options as for the single env, with
    ``mu``/``v0_kmh`` scalars or (N,) arrays and one ``scenario`` for all N (one manoeuvre).

    All episodes start together and there is **no auto-reset**: once an episode has
    terminated or been truncated, its row keeps its final observation, gets reward 0 and
    ``terminated = truncated = False`` (``info["active"]`` is False for it). ``done`` is True
    when every episode is over; call ``reset`` then. Since all episodes truncate at the same agent
    step this costs nothing but the terminated rows' idle time.

    The conditions of a seeded reset are drawn as ``uniform(μ range, size=N)`` then
    ``uniform(v0 range, size=N)`` from ``self.np_random``, so they differ from N single
    environments' draws; pass them through options to compare. ``reward_weights`` as for
    `TorqueVectoringEnv`.
    """

    def __init__(
        self,
        num_envs: int,
        vehicle_params: VehicleParams | str | None = None,
        controller_params: ControllerParams | None = None,
        sim_config: SimConfig | None = None,
        scenario: str = TRAIN_SCENARIO,
        mu_range: tuple[float, float] = MU_RANGE,
        v0_kmh_range: tuple[float, float] = V0_KMH_RANGE,
        duration: float = EPISODE_DURATION_S,
        parallel: bool = False,
        reward_weights: ArrayLike = ERROR_WEIGHTS,
        objective: str | Objective = DEFAULT_OBJECTIVE,
        action_cost: float = 0.0,
        beta_hinge: str = "episode",
        beta_step: float = 0.0,
        ex_hinge: float = 0.0,
        observation_layout: str = "pose",
        low_mu_fraction: float = 0.0,
    ) -> None:
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = int(num_envs)
        self._init_common(vehicle_params, controller_params, sim_config, scenario, mu_range,
                          v0_kmh_range, duration, reward_weights, objective, action_cost,
                          beta_hinge, beta_step, ex_hinge)
        self._set_low_mu_fraction(low_mu_fraction)
        self.loop = BatchClosedLoop(vehicle_params, self.controller_params, self.sim_config,
                                    parallel=parallel)
        self.loop.set_observation_layout(observation_layout)
        self.single_observation_space = _observation_space()
        self.single_action_space = _action_space(self.controller_params)
        n = self.num_envs
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(n, N_OBS), dtype=DTYPE)
        lo, hi = self.controller_params.w_df_min, self.controller_params.w_df_max
        self.action_space = spaces.Box(lo, hi, shape=(n, 4), dtype=DTYPE)
        self.np_random, _ = seeding.np_random(None)
        self.active = np.zeros(n, dtype=bool)
        self.mu = np.full(n, np.nan)
        self.v0_kmh = np.full(n, np.nan)
        self.episode_scenario: str | None = None

    @property
    def done(self) -> bool:
        """Every episode has terminated or been truncated."""
        return not bool(np.any(self.active))

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[NDArray[np.float64], dict]:
        if seed is not None:
            self.np_random, _ = seeding.np_random(seed)
        options = _check_options(options)
        n = self.num_envs
        mu, v0 = self._draw(self.np_random, n)
        self.mu = np.broadcast_to(np.asarray(options.get("mu", mu), dtype=np.float64), (n,)).copy()
        self.v0_kmh = np.broadcast_to(
            np.asarray(options.get("v0_kmh", v0), dtype=np.float64), (n,)).copy()
        self.episode_scenario = options.get("scenario", self.scenario)
        obs = self.loop.reset(self.mu, kmh_to_mps(self.v0_kmh), self.episode_scenario,
                              self.duration)
        self.refs = [self._reference(float(m), float(v), self.episode_scenario)
                     for m, v in zip(self.mu, self.v0_kmh, strict=True)]
        self.active = np.ones(n, dtype=bool)
        return obs.astype(DTYPE), self._info_base()

    def step(self, actions: ArrayLike):
        if self.done:
            raise RuntimeError("all episodes are over; call reset()")
        w = np.asarray(actions, dtype=np.float64)
        if w.shape != (self.num_envs, 4):
            raise ValueError(f"actions must have shape ({self.num_envs}, 4), got {w.shape}")
        active = self.active.copy()
        res = self.loop.run_agent_period(w)
        terminated = np.asarray(res.terminated, dtype=bool) & active
        truncated = np.asarray(res.truncated, dtype=bool) & active
        if self.objective.name == "paper":
            terms = batch_reward_terms(res.mean_sq_error, res.max_abs_error, terminated, active,
                                       self.reward_weights)
        else:
            rew = np.zeros(self.num_envs)
            for i in np.flatnonzero(active):
                stats = PeriodStats(res.mean_sq_error[i], res.max_abs_error[i],
                                    float(res.max_abs_beta[i]), bool(terminated[i]))
                rew[i] = self._shaped(
                    self.objective.period_reward(stats, int(res.agent_step), self.refs[i],
                                                 self.learner_terms), w[i])
            terms = {"reward": rew, "cost": -rew}
        self.active = active & ~terminated & ~truncated
        info = self._info_base()
        info.update(
            active=active,
            agent_step=int(res.agent_step),
            t=np.asarray(res.t, dtype=np.float64),
            mean_sq_error=res.mean_sq_error,
            max_abs_error=res.max_abs_error,
            n_clipped=np.asarray(res.n_clipped),
            **terms,
        )
        return res.observation.astype(DTYPE), terms["reward"], terminated, truncated, info

    def _info_base(self) -> dict[str, Any]:
        return {"mu": self.mu.copy(), "v0_kmh": self.v0_kmh.copy(),
                "scenario": self.episode_scenario}
