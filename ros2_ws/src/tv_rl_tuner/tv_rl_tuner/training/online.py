"""The paper's on-policy DDPG training loop (no CLI), SPEC §5.

`train` — the single-environment loop: per episode a fresh condition from the environment's
training distribution (μ ~ U[0.4, 0.6], v0 ~ U[80, 130] km/h, seeded once by
``reset(seed=seed)`` and then continuing that stream), the OU state reset, then per agent step
``act`` (OU noise in W_df units, σ decaying per agent step) → ``env.step`` → ``observe`` (one
gradient step per agent step once 70 transitions exist). Truncation (30 steps) bootstraps,
termination (|β| > 8°) does not: both flags are passed on to the agent, whose TD target uses
``1 − terminated``. Returns are reported in paper units. Simulation time (reset + step) and
agent time (act, observe = store + gradient step) are measured separately.

Ctrl-C (KeyboardInterrupt) inside `train` stops the loop after the current agent step: the
result holds the completed episodes and ``interrupted=True``; the caller saves it
(`tv_rl_tuner.training.artefacts.write_outputs`).

Same ``seed`` and same torch thread count → bit-identical returns (the agent's networks, noise and
replay sampling are seeded from ``seed``; the environment's conditions too; the plant is
deterministic).

With a ``selector`` (`tv_rl_tuner.training.selection.CheckpointSelector`, ``tv train
--select-every``) the greedy actor is scored at the selector's candidate episodes; the training
itself (returns, agent, seeds) is the same with and without it.

Next to it: `tv_rl_tuner.training.offline` (gradient steps on a recorded dataset),
`tv_rl_tuner.training.returns` (deterministic evaluation returns) and
`tv_rl_tuner.training.artefacts` (the files of ``tv train --out``).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from tv_rl_tuner.env.environment import MU_RANGE, TorqueVectoringEnv
from tv_rl_tuner.env.objective import DEFAULT_OBJECTIVE, make_objective
from tv_rl_tuner.env.spaces import layout_of, observation_name
from tv_rl_tuner.rl.ddpg import DDPGAgent, DDPGConfig, Losses, Transition

if TYPE_CHECKING:
    from tv_rl_tuner.training.selection import CheckpointSelector

#: Columns of returns.csv, in order (wall_s: cumulative wall time at the episode's end).
CSV_COLUMNS = ("episode", "return", "sigma", "terminated", "steps", "wall_s", "mu", "v0_kmh",
               "critic_loss", "w_fl", "w_fr", "w_rl", "w_rr")
#: Learner-internal reward scale of ``tv train`` (SPEC §5 allows it; reported returns stay in
#: paper units). Paper-unit rewards are ~ −3e5 per agent step here (dominated by e_y), so the
#: critic's targets are ~ −1e7: at reward_scale 1 a 2×100 ReLU critic with Adam 1e-3 and L2
#: 1e-4 never gets near that scale in 19 500 updates (TD loss ~1e11 throughout) and the actor
#: follows noise. 1e-5 brings per-step rewards to O(1). A positive scale leaves the optimal
#: policy unchanged. See docs/results.md.
DEFAULT_REWARD_SCALE = 1e-5


#: Learner settings of ``tv train`` for the objectives beyond the paper's, chosen by the seed
#: study on validation conditions (docs/results.md, "Seed study"): the actor starts at the manual
#: W_df (a randomly initialised actor sits near W ≈ 520 and σ 30 never explores down to the
#: region that beats manual) and σ decays ten times slower than the paper's 1e-3 per step.
STUDY_SETTINGS: dict[str, Any] = {"initial_action": 100.0, "noise_sigma_decay": 1e-4}
#: The learner's action regularisation towards the manual W_df (`TorqueVectoringEnv`
#: ``action_cost``) of ``tv train`` for the objectives beyond the paper's, chosen by the same
#: seed study (docs/results.md: over 10 seeds 18.5 [0 … 20] validation wins and mean max |e_x|
#: ratio 0.956 against 17 [4 … 20] and 0.986 without).
STUDY_ACTION_COST = 0.1
#: Per controller preset where a later seed study chose otherwise (docs/results.md, "Adopted
#: (session 18): a larger action cost"; rule docs/study/action_cost_paper_rule.txt): with
#: ``paper`` λ_a = 1 over 20 seeds 64.5 [18 … 80] of the four validation sets' 80 wins and a
#: median worst max |e_x| ratio of 1.13, against 64.5 [11 … 80] and 1.36 with 0.3 and 61.5
#: [10 … 80] and 1.68 with 0.1 (paired against 0.1: 8 more, 10 fewer, within the spread).
STUDY_ACTION_COST_BY_PRESET: dict[str, float] = {"paper": 1.0}


#: The observation of ``tv train`` per controller preset for the objectives beyond the paper's,
#: from the seed studies (docs/results.md): with ``envelope`` the pose-free policies won a
#: median 19 [4 … 20] validation conditions against 14 [0 … 20] with the pose (session 7), and
#: since session 12 ``driver`` (the driver's inputs in the pose's entries): over 20 seeds 75
#: [63 … 80] of the four validation sets' 80 wins behind the shield against 72 [46 … 80] with
#: ``no_pose``; with ``paper`` no_pose did worse than the paper's nine entries (0 [0 … 0]
#: against 0 [0 … 5] wins), ``driver`` better: over 10 seeds 55 [1 … 78] of 80 wins against
#: 44 [3 … 76], standard-set mean max |e_x| ratio 0.930 against 1.053.
STUDY_OBSERVATION: dict[str, str] = {"envelope": "driver", "paper": "driver"}


def default_observation(objective: str, preset: str) -> str:
    """``tv train``'s observation for ``objective`` and controller ``preset`` (a name or a YAML
    path): ``paper`` (all nine entries) for the paper's objective and any preset the seed study
    did not choose otherwise for, else `STUDY_OBSERVATION`'s."""
    return "paper" if objective == "paper" else STUDY_OBSERVATION.get(str(preset), "paper")


#: The training distribution of the road friction μ per controller preset for the objectives
#: beyond the paper's, from the session-10 seed study (docs/results.md, "Adopted: the test
#: table's range of μ as the training range of `envelope`"): μ ~ U[0.4, 0.7] (up to the test
#: table's highest μ) against the paper's U[0.4, 0.6], over 20 seeds each on four validation
#: sets: a tie on wins (median 69.5 of 80) decided by the mean max |e_x| ratio (0.943 against
#: 0.953 on the standard set). The ``paper`` preset was not studied and keeps the paper's.
STUDY_MU_RANGE: dict[str, tuple[float, float]] = {"envelope": (0.4, 0.7)}


def default_mu_range(objective: str, preset: str) -> tuple[float, float]:
    """``tv train``'s μ range for ``objective`` and controller ``preset`` (a name or a YAML
    path): the paper's `MU_RANGE` for the paper's objective and any preset the seed study did
    not choose otherwise for, else `STUDY_MU_RANGE`'s."""
    if objective == "paper":
        return tuple(MU_RANGE)
    return tuple(STUDY_MU_RANGE.get(str(preset), MU_RANGE))


#: The critic's discount per controller preset for the objectives beyond the paper's, from the
#: session-13 seed study (docs/results.md, "Adopted (session 13): a shorter discount"; rule
#: docs/study/discount_rule.txt): with ``envelope`` γ 0.7 against the paper's 0.99 over 20
#: seeds, 78 [44 … 80] of the four validation sets' 80 wins behind the shield against 75 [63 …
#: 80] (γ 0.9: 77 [59 … 80]; γ 0.5, a second rule: 74 [55 … 80]). Other presets keep the
#: paper's `DDPGConfig.gamma`.
STUDY_GAMMA: dict[str, float] = {"envelope": 0.7}


def default_gamma(objective: str, preset: str) -> float:
    """``tv train``'s discount for ``objective`` and controller ``preset`` (a name or a YAML
    path): the paper's 0.99 for the paper's objective and any preset the seed study did not
    choose otherwise for, else `STUDY_GAMMA`'s."""
    paper = DDPGConfig.gamma
    return paper if objective == "paper" else STUDY_GAMMA.get(str(preset), paper)


#: The critic's loss per controller preset for the objectives beyond the paper's, from the seed
#: studies (docs/results.md, "Adopted (session 15): a Huber critic loss"): with ``paper`` over 30
#: seeds 56 [1 … 70] of the four validation sets' 80 wins against 42.5 [0 … 78] with the squared
#: loss (docs/study/huber_critic_paper_rule.txt); with ``envelope`` (session 16,
#: docs/study/huber_critic_envelope_rule.txt) over 20 seeds behind the shield 78.5 [50 … 80]
#: against 78 [44 … 80], within the spread (paired 8 more, 11 fewer). Other presets keep the
#: paper's `DDPGConfig.critic_loss`.
STUDY_CRITIC_LOSS: dict[str, str] = {"paper": "huber", "envelope": "huber"}


def default_critic_loss(objective: str, preset: str) -> str:
    """``tv train``'s critic loss for ``objective`` and controller ``preset`` (a name or a YAML
    path): the paper's squared loss for the paper's objective and any preset the seed study did
    not choose otherwise for, else `STUDY_CRITIC_LOSS`'s."""
    paper = DDPGConfig.critic_loss
    return paper if objective == "paper" else STUDY_CRITIC_LOSS.get(str(preset), paper)


#: The Huber loss's δ per controller preset for the objectives beyond the paper's (``tv train
#: --huber-delta``), from the session-20 seed study (docs/results.md, "Adopted (session 20): the
#: Huber δ 3 on the paper preset"; rule docs/study/huber_delta_paper_rule.txt): with ``paper``
#: over 20 seeds 66.5 [26 … 79] of the four validation sets' 80 wins against 64.5 [21 … 80] with
#: δ 1 (paired 11 more, 8 fewer), δ 10 57 [31 … 78]. Other presets keep `DDPGConfig.huber_delta`.
STUDY_HUBER_DELTA: dict[str, float] = {"paper": 3.0}


def default_huber_delta(objective: str, preset: str) -> float:
    """``tv train``'s Huber δ for ``objective`` and controller ``preset`` (a name or a YAML
    path): `DDPGConfig.huber_delta` (1) for the paper's objective and presets not studied, else
    `STUDY_HUBER_DELTA`'s."""
    plain = DDPGConfig.huber_delta
    return plain if objective == "paper" else STUDY_HUBER_DELTA.get(str(preset), plain)


#: The β hinge of the learner's reward per controller preset for the objectives beyond the
#: paper's (``tv train --beta-hinge``, `tv_rl_tuner.env.objective.BETA_HINGES`), from the
#: session-21 seed study (docs/results.md, "Adopted (session 21): the β hinge on the manual
#: run's peak so far"; rule docs/study/beta_hinge_paper_rule.txt): with ``paper`` ``so_far``
#: over 20 seeds 69 [24 … 80] of the four validation sets' 80 wins against 66.5 [26 … 79] with
#: ``episode`` (paired 10 more, 9 fewer). Presets not listed keep ``episode``, the objective's
#: own hinge.
STUDY_BETA_HINGE: dict[str, str] = {"paper": "so_far"}


def default_beta_hinge(objective: str, preset: str) -> str:
    """``tv train``'s β hinge for ``objective`` and controller ``preset`` (a name or a YAML
    path): ``episode`` for the paper's objective and presets not studied, else
    `STUDY_BETA_HINGE`'s."""
    return "episode" if objective == "paper" else STUDY_BETA_HINGE.get(str(preset), "episode")


#: The fixed step cost above the β hinge's threshold in the learner's reward per controller
#: preset for the objectives beyond the paper's (``tv train --beta-step``), from the session-21
#: seed study (docs/results.md, "Adopted (session 21): a step cost above the β threshold"; rule
#: docs/study/beta_step_paper_rule.txt): with ``paper`` C = 1 over 20 seeds 73 [47 … 80] of the
#: four validation sets' 80 wins against 69 [24 … 80] without (paired 13 more, 7 fewer) and 59.5
#: [0 … 79] with C = 3 (C = 2, a second rule: 62.5 [2 … 80]). Presets not listed: 0 (none).
STUDY_BETA_STEP: dict[str, float] = {"paper": 1.0}


def default_beta_step(objective: str, preset: str) -> float:
    """``tv train``'s β step for ``objective`` and controller ``preset`` (a name or a YAML path):
    0 for the paper's objective and presets not studied, else `STUDY_BETA_STEP`'s."""
    return 0.0 if objective == "paper" else STUDY_BETA_STEP.get(str(preset), 0.0)


def default_action_cost(objective: str = DEFAULT_OBJECTIVE, preset: str = "") -> float:
    """``tv train``'s action cost for ``objective`` and controller ``preset`` (a name or a YAML
    path; "" none): 0 for the ``paper`` objective, else `STUDY_ACTION_COST_BY_PRESET`'s for the
    preset, else `STUDY_ACTION_COST`."""
    if objective == "paper":
        return 0.0
    return STUDY_ACTION_COST_BY_PRESET.get(str(preset), STUDY_ACTION_COST)


#: The W_df range of the actor's tanh map per controller preset for the objectives beyond the
#: paper's (``tv train --action-range``), from the session-17 seed study (docs/results.md,
#: "Adopted (session 17): a W_df range centred on manual"; rule
#: docs/study/action_range_paper_rule.txt): with ``paper`` [40, 160] (the manual 100 at the
#: middle) over 20 seeds 61.5 [10 … 80] of the four validation sets' 80 wins against 60.5 [1 …
#: 70] with the paper's [40, 1000] ([40, 300]: 54 [25 … 80]); paired 13 more, 7 fewer, within
#: the spread. Presets not listed keep the paper's [`DDPGConfig.action_low`,
#: `DDPGConfig.action_high`] = [40, 1000].
STUDY_ACTION_RANGE: dict[str, tuple[float, float]] = {"paper": (40.0, 160.0)}


def default_action_range(objective: str, preset: str) -> tuple[float, float]:
    """``tv train``'s action range for ``objective`` and controller ``preset`` (a name or a YAML
    path): the paper's for the paper's objective and any preset the seed study did not choose
    otherwise for, else `STUDY_ACTION_RANGE`'s."""
    paper = (DDPGConfig.action_low, DDPGConfig.action_high)
    return paper if objective == "paper" else tuple(STUDY_ACTION_RANGE.get(str(preset), paper))


def default_config(objective: str = DEFAULT_OBJECTIVE, **overrides: Any) -> DDPGConfig:
    """The DDPG configuration of ``tv train`` for ``objective``. ``paper``: the paper's
    (`DDPGConfig`) with the learner reward scale ``DEFAULT_REWARD_SCALE``; any other: the
    objective's reward scale and `STUDY_SETTINGS`. ``overrides`` replace any field."""
    if objective == "paper":
        base: dict[str, Any] = {"reward_scale": DEFAULT_REWARD_SCALE}
    else:
        base = {"reward_scale": make_objective(objective).learner_reward_scale, **STUDY_SETTINGS}
    return DDPGConfig(**{**base, **overrides})


# ----------------------------------------------------------------------------- records
@dataclass(frozen=True)
class EpisodeRecord:
    """One training episode; ``ret`` in paper units, ``sigma`` the OU σ after the episode,
    ``critic_loss`` the mean TD loss of its gradient steps (NaN before learning starts),
    ``mean_w_df`` the mean applied (noisy) W_df entries (FL, FR, RL, RR)."""

    episode: int
    ret: float
    sigma: float
    terminated: bool
    steps: int
    wall_s: float
    mu: float
    v0_kmh: float
    critic_loss: float
    mean_w_df: tuple[float, float, float, float]

    def row(self) -> list[Any]:
        return [self.episode, repr(self.ret), repr(self.sigma), int(self.terminated), self.steps,
                f"{self.wall_s:.3f}", repr(self.mu), repr(self.v0_kmh), repr(self.critic_loss),
                *(f"{w:.3f}" for w in self.mean_w_df)]


@dataclass
class Timing:
    """Wall-clock split of a training run, s: simulation (env reset + step), agent act (actor
    forward + noise), learning (store + gradient steps), checkpoint selection (what the
    training loop waits for it: copying the candidates, and the scoring still running at the
    end; the scoring itself runs in a worker thread) and the rest (loop, callbacks)."""

    total_s: float = 0.0
    sim_s: float = 0.0
    act_s: float = 0.0
    learn_s: float = 0.0
    select_s: float = 0.0

    @property
    def other_s(self) -> float:
        return self.total_s - self.sim_s - self.act_s - self.learn_s - self.select_s

    def as_dict(self) -> dict[str, float]:
        return {"total_s": self.total_s, "sim_s": self.sim_s, "act_s": self.act_s,
                "learn_s": self.learn_s, "select_s": self.select_s, "other_s": self.other_s}


@dataclass
class TrainResult:
    """What `train` produced: the agent (trained in place), one record per completed episode."""

    agent: DDPGAgent
    seed: int
    episodes_requested: int
    records: list[EpisodeRecord] = field(default_factory=list)
    timing: Timing = field(default_factory=Timing)
    interrupted: bool = False
    env_settings: dict[str, Any] = field(default_factory=dict)
    #: the checkpoint selector of the run (None: the final actor is the policy)
    selector: CheckpointSelector | None = None

    @property
    def returns(self) -> list[float]:
        return [r.ret for r in self.records]

    @property
    def agent_steps(self) -> int:
        return sum(r.steps for r in self.records)


EpisodeCallback = Callable[[EpisodeRecord, TrainResult], None]


# ----------------------------------------------------------------------------- loop
def make_env(env_kwargs: Mapping[str, Any] | None = None) -> TorqueVectoringEnv:
    """The training environment (SPEC §5 defaults; ``env_kwargs`` e.g. ``duration`` for tests)."""
    return TorqueVectoringEnv(**dict(env_kwargs or {}))


def env_settings(env: TorqueVectoringEnv) -> dict[str, Any]:
    """Plain-python description of the training environment."""
    return {"scenario": env.scenario, "mu_range": list(env.mu_range),
            "v0_kmh_range": list(env.v0_kmh_range), "duration_s": env.duration,
            "max_episode_steps": env.max_episode_steps,
            "reward_weights": list(env.reward_weights), "objective": env.objective.name,
            "objective_terms": list(env.objective.terms), "action_cost": env.action_cost,
            "beta_hinge": env.learner_terms.beta_hinge,
            "beta_step": env.learner_terms.beta_step, "ex_hinge": env.learner_terms.ex_hinge,
            "observation_layout": env.loop.observation_layout,
            "low_mu_fraction": env.low_mu_fraction}


def check_observation_match(obs_scale: Any, layout: str) -> None:
    """ValueError unless an actor with input scaling ``obs_scale`` reads the loop's observation
    ``layout`` (a ``driver`` policy on ψ, X, Y or the reverse would act on the wrong inputs)."""
    wanted = layout_of(obs_scale)
    if wanted != layout:
        raise ValueError(f"the actor reads the {observation_name(obs_scale)!r} observation "
                         f"({wanted} layout), the environment gives the {layout} layout")


def train(
    config: DDPGConfig | None = None,
    episodes: int = 650,
    seed: int = 0,
    *,
    env: TorqueVectoringEnv | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    agent: DDPGAgent | None = None,
    on_episode: EpisodeCallback | None = None,
    selector: CheckpointSelector | None = None,
) -> TrainResult:
    """Train DDPG for ``episodes`` episodes of the single environment (see the module docstring).

    ``config`` (default: `default_config`) gets ``seed`` as its seed; ``agent`` (e.g. warm-started
    from a checkpoint) replaces the freshly built one. ``on_episode(record, result)`` is called
    after each episode (progress bars; raising KeyboardInterrupt there stops training like
    Ctrl-C). A KeyboardInterrupt ends the loop and returns the completed episodes with
    ``interrupted=True``. ``selector`` (a `selection.CheckpointSelector`) scores the greedy
    actor at its candidate episodes, before ``on_episode``.
    """
    if episodes < 0:
        raise ValueError(f"episodes must be >= 0, got {episodes}")
    env = env if env is not None else make_env(env_kwargs)
    if agent is None:
        config = config or default_config(env.objective.name)
        agent = DDPGAgent(dataclasses.replace(config, seed=seed))
    check_observation_match(agent.config.obs_scale, env.loop.observation_layout)
    result = TrainResult(agent, seed, episodes, env_settings=env_settings(env),
                         selector=selector)
    t_start = time.perf_counter()
    try:
        for episode in range(1, episodes + 1):
            record = _run_episode(env, agent, episode, seed if episode == 1 else None,
                                  result.timing, t_start)
            result.records.append(record)
            if selector is not None and selector.wants(episode, episodes):
                t0 = time.perf_counter()
                for source in selector.sources:
                    selector.offer_in_background(episode, agent, source)
                result.timing.select_s += time.perf_counter() - t0
            result.timing.total_s = time.perf_counter() - t_start
            if on_episode is not None:
                on_episode(record, result)
    except KeyboardInterrupt:
        result.interrupted = True
    if selector is not None:
        t0 = time.perf_counter()
        try:
            selector.wait(drop_queued=result.interrupted)
        except KeyboardInterrupt:
            result.interrupted = True
        result.timing.select_s += time.perf_counter() - t0
    result.timing.total_s = time.perf_counter() - t_start
    return result


def _run_episode(env: TorqueVectoringEnv, agent: DDPGAgent, episode: int, seed: int | None,
                 timing: Timing, t_start: float) -> EpisodeRecord:
    """One exploring episode with learning; accumulates the time split into ``timing``."""
    clock = time.perf_counter
    t0 = clock()
    obs, info = env.reset(seed=seed)
    t1 = clock()
    timing.sim_s += t1 - t0
    agent.reset_noise()
    ret, steps, terminated, done = 0.0, 0, False, False
    losses: list[float] = []
    w_sum = np.zeros(4)
    while not done:
        t0 = clock()
        action = agent.act(obs, explore=True)
        t1 = clock()
        next_obs, reward, terminated, truncated, _ = env.step(action)
        t2 = clock()
        loss: Losses | None = agent.observe(
            Transition(obs, action, reward, next_obs, terminated, truncated))
        t3 = clock()
        timing.act_s += t1 - t0
        timing.sim_s += t2 - t1
        timing.learn_s += t3 - t2
        if loss is not None:
            losses.append(loss.critic)
        ret += reward
        steps += 1
        w_sum += action
        obs, done = next_obs, terminated or truncated
    mean_w = w_sum / max(steps, 1)
    return EpisodeRecord(
        episode=episode, ret=float(ret), sigma=float(agent.noise.sigma),
        terminated=bool(terminated), steps=steps, wall_s=clock() - t_start,
        mu=float(info["mu"]), v0_kmh=float(info["v0_kmh"]),
        critic_loss=float(np.mean(losses)) if losses else float("nan"),
        mean_w_df=tuple(float(w) for w in mean_w))  # type: ignore[arg-type]
