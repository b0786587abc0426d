"""DDPG training loops (no CLI): the paper's on-policy loop and pure off-policy training.

* `train` — the paper's single-environment loop (SPEC §5): per episode a fresh condition from the
  environment's training distribution (μ ~ U[0.4, 0.6], v0 ~ U[80, 130] km/h, seeded once by
  ``reset(seed=seed)`` and then continuing that stream), the OU state reset, then per agent step
  ``act`` (OU noise in W_df units, σ decaying per agent step) → ``env.step`` → ``observe`` (one
  gradient step per agent step once 70 transitions exist). Truncation (30 steps) bootstraps,
  termination (|β| > 8°) does not: both flags are passed on to the agent, whose TD target uses
  ``1 − terminated``. Returns are reported in paper units. Simulation time (reset + step) and
  agent time (act, observe = store + gradient step) are measured separately.
* `train_offline` — gradient steps on a fixed dataset of transitions (``obs, action`` in W_df
  units, ``reward`` in paper units, ``next_obs, terminated, truncated``; the format written by
  ``tv bag dataset``) without the simulator, optionally from a checkpoint; reports the critic TD
  loss over the whole dataset before and after.
* `write_outputs` — the files of ``tv train --out DIR`` (checkpoint.pt, policy.pt, returns.csv,
  reward_curve.png, config.json); every file is written to a temporary sibling and renamed, so
  an interruption never leaves a corrupt file.
* `evaluate_returns` — deterministic returns on a fixed, seeded set of training-distribution
  episodes (used by ``tv bench train`` for both our agent and Stable-Baselines3).

Ctrl-C (KeyboardInterrupt) inside `train` stops the loop after the current agent step: the
result holds the completed episodes and ``interrupted=True``; the caller saves it.

Same ``seed`` and same torch thread count → bit-identical returns (the agent's networks, noise and
replay sampling are seeded from ``seed``; the environment's conditions too; the plant is
deterministic).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import subprocess
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from tv_rl_tuner.env.environment import MU_RANGE, V0_KMH_RANGE, TorqueVectoringEnv
from tv_rl_tuner.env.spaces import scaling_description
from tv_rl_tuner.rl.checkpoint import load_checkpoint, save_actor, save_checkpoint
from tv_rl_tuner.rl.ddpg import DDPGAgent, DDPGConfig, Losses, Transition, bootstrapped_target
from tv_rl_tuner.rl.replay import ReplayBuffer

#: Columns of returns.csv, in order (wall_s: cumulative wall time at the episode's end).
CSV_COLUMNS = ("episode", "return", "sigma", "terminated", "steps", "wall_s", "mu", "v0_kmh",
               "critic_loss", "w_fl", "w_fr", "w_rl", "w_rr")
#: The keys a transition dataset (.npz) must hold.
DATASET_KEYS = ("obs", "action", "reward", "next_obs", "terminated", "truncated")
EVAL_SEED = 12_345
EVAL_EPISODES = 10
#: Learner-internal reward scale of ``tv train`` (SPEC §5 allows it; reported returns stay in
#: paper units). Paper-unit rewards are ~ −3e5 per agent step here (dominated by e_y), so the
#: critic's targets are ~ −1e7: at reward_scale 1 a 2×100 ReLU critic with Adam 1e-3 and L2
#: 1e-4 never gets near that scale in 19 500 updates (TD loss ~1e11 throughout) and the actor
#: follows noise. 1e-5 brings per-step rewards to O(1). A positive scale leaves the optimal
#: policy unchanged. See docs/results.md.
DEFAULT_REWARD_SCALE = 1e-5


def default_config(**overrides: Any) -> DDPGConfig:
    """The DDPG configuration of ``tv train``: the paper's (`DDPGConfig`) with
    ``reward_scale = DEFAULT_REWARD_SCALE``; ``overrides`` replace any field."""
    return DDPGConfig(**{"reward_scale": DEFAULT_REWARD_SCALE, **overrides})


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
    forward + noise), learning (store + gradient steps) and the rest (loop, callbacks)."""

    total_s: float = 0.0
    sim_s: float = 0.0
    act_s: float = 0.0
    learn_s: float = 0.0

    @property
    def other_s(self) -> float:
        return self.total_s - self.sim_s - self.act_s - self.learn_s

    def as_dict(self) -> dict[str, float]:
        return {"total_s": self.total_s, "sim_s": self.sim_s, "act_s": self.act_s,
                "learn_s": self.learn_s, "other_s": self.other_s}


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

    @property
    def returns(self) -> list[float]:
        return [r.ret for r in self.records]

    @property
    def agent_steps(self) -> int:
        return sum(r.steps for r in self.records)


EpisodeCallback = Callable[[EpisodeRecord, TrainResult], None]


# ----------------------------------------------------------------------------- on-policy
def make_env(env_kwargs: Mapping[str, Any] | None = None) -> TorqueVectoringEnv:
    """The training environment (SPEC §5 defaults; ``env_kwargs`` e.g. ``duration`` for tests)."""
    return TorqueVectoringEnv(**dict(env_kwargs or {}))


def env_settings(env: TorqueVectoringEnv) -> dict[str, Any]:
    """Plain-python description of the training environment."""
    return {"scenario": env.scenario, "mu_range": list(env.mu_range),
            "v0_kmh_range": list(env.v0_kmh_range), "duration_s": env.duration,
            "max_episode_steps": env.max_episode_steps,
            "reward_weights": list(env.reward_weights)}


def train(
    config: DDPGConfig | None = None,
    episodes: int = 650,
    seed: int = 0,
    *,
    env: TorqueVectoringEnv | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    agent: DDPGAgent | None = None,
    on_episode: EpisodeCallback | None = None,
) -> TrainResult:
    """Train DDPG for ``episodes`` episodes of the single environment (see the module docstring).

    ``config`` (default: `default_config`) gets ``seed`` as its seed; ``agent`` (e.g. warm-started
    from a checkpoint) replaces the freshly built one. ``on_episode(record, result)`` is called
    after each episode (progress bars; raising KeyboardInterrupt there stops training like
    Ctrl-C). A KeyboardInterrupt ends the loop and returns the completed episodes with
    ``interrupted=True``.
    """
    if episodes < 0:
        raise ValueError(f"episodes must be >= 0, got {episodes}")
    if agent is None:
        agent = DDPGAgent(dataclasses.replace(config or default_config(), seed=seed))
    env = env if env is not None else make_env(env_kwargs)
    result = TrainResult(agent, seed, episodes, env_settings=env_settings(env))
    t_start = time.perf_counter()
    try:
        for episode in range(1, episodes + 1):
            record = _run_episode(env, agent, episode, seed if episode == 1 else None,
                                  result.timing, t_start)
            result.records.append(record)
            result.timing.total_s = time.perf_counter() - t_start
            if on_episode is not None:
                on_episode(record, result)
    except KeyboardInterrupt:
        result.interrupted = True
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


# ----------------------------------------------------------------------------- evaluation
def evaluation_conditions(n: int = EVAL_EPISODES,
                          seed: int = EVAL_SEED) -> list[tuple[float, float]]:
    """``n`` fixed (μ, v0 km/h) pairs drawn from the training distribution by ``seed``."""
    rng = np.random.default_rng(seed)
    return [(float(rng.uniform(*MU_RANGE)), float(rng.uniform(*V0_KMH_RANGE))) for _ in range(n)]


def evaluate_returns(policy: Callable[[NDArray[np.float64]], NDArray[np.float64]],
                     conditions: list[tuple[float, float]] | None = None,
                     env: TorqueVectoringEnv | None = None) -> list[float]:
    """Episode returns (paper units) of a deterministic ``policy`` (SI obs → W_df) on each
    (μ, v0) condition (default: `evaluation_conditions`)."""
    env = env if env is not None else make_env()
    out = []
    for mu, v0 in conditions if conditions is not None else evaluation_conditions():
        obs, _ = env.reset(options={"mu": mu, "v0_kmh": v0})
        ret, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(policy(obs))
            ret += r
            done = term or trunc
        out.append(float(ret))
    return out


def greedy(agent: DDPGAgent) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    """The agent's deterministic policy as an SI obs → W_df function."""
    return lambda obs: agent.act(obs, explore=False)


# ----------------------------------------------------------------------------- off-policy
@dataclass(frozen=True)
class OfflineResult:
    """Critic TD loss (0.5 · mean (Q − y)², learner reward units) over the whole dataset."""

    agent: DDPGAgent
    transitions: int
    updates: int
    td_loss_before: float
    td_loss_after: float
    wall_s: float
    interrupted: bool = False


def load_dataset(path: str | os.PathLike[str]) -> dict[str, NDArray]:
    """Arrays of a transition dataset (.npz) with `DATASET_KEYS`; raises ValueError if not."""
    with np.load(path, allow_pickle=False) as data:
        missing = [k for k in DATASET_KEYS if k not in data]
        if missing:
            raise ValueError(f"{path}: dataset lacks {missing} (needs {list(DATASET_KEYS)})")
        out = {k: np.asarray(data[k]) for k in DATASET_KEYS}
    n = out["obs"].shape[0]
    if n == 0:
        raise ValueError(f"{path}: dataset is empty")
    for k, v in out.items():
        if v.shape[0] != n:
            raise ValueError(f"{path}: {k} has {v.shape[0]} rows, obs has {n}")
    return out


def fill_buffer(agent: DDPGAgent, data: Mapping[str, NDArray]) -> int:
    """Store every transition of ``data`` in the agent's replay buffer; returns the count."""
    return agent.store(Transition(
        obs=np.asarray(data["obs"], dtype=np.float64).reshape(-1, agent.config.obs_dim),
        action=np.asarray(data["action"], dtype=np.float64).reshape(-1, agent.config.action_dim),
        reward=np.asarray(data["reward"], dtype=np.float64).reshape(-1),
        next_obs=np.asarray(data["next_obs"], dtype=np.float64).reshape(-1, agent.config.obs_dim),
        terminated=np.asarray(data["terminated"], dtype=np.float64).reshape(-1),
        truncated=np.asarray(data["truncated"], dtype=np.float64).reshape(-1)))


def td_loss(agent: DDPGAgent, buffer: ReplayBuffer | None = None) -> float:
    """Critic TD loss ``0.5 · mean (Q(s, a) − r − γ (1 − term) Q'(s', μ'(s')))²`` over every
    transition stored in ``buffer`` (default: the agent's), without gradient."""
    buffer = buffer or agent.buffer
    rows = torch.from_numpy(buffer._data[: len(buffer)])
    batch = buffer._split(rows)
    y = bootstrapped_target(batch, agent.actor_target, agent.critic_target, agent.config.gamma)
    with torch.no_grad():
        return float(0.5 * (agent.critic(batch.obs, batch.action) - y).square().mean())


def train_offline(
    data: Mapping[str, NDArray],
    updates: int,
    config: DDPGConfig | None = None,
    seed: int = 0,
    *,
    agent: DDPGAgent | None = None,
    on_update: Callable[[int, Losses], None] | None = None,
) -> OfflineResult:
    """``updates`` gradient steps of DDPG (critic, actor, soft targets) on the dataset only.

    ``agent`` (e.g. from `load_checkpoint`) is used as is, its buffer refilled from ``data``;
    otherwise a fresh agent of ``config`` (default: `default_config`) with ``seed``. A
    KeyboardInterrupt stops early.
    """
    if agent is None:
        agent = DDPGAgent(dataclasses.replace(config or default_config(), seed=seed))
    n = fill_buffer(agent, data)
    before = td_loss(agent)
    t0 = time.perf_counter()
    done, interrupted = 0, False
    try:
        for i in range(updates):
            losses = agent.update()
            done = i + 1
            if on_update is not None:
                on_update(done, losses)
    except KeyboardInterrupt:
        interrupted = True
    wall = time.perf_counter() - t0
    return OfflineResult(agent, n, done, before, td_loss(agent), wall, interrupted)


def load_agent(path: str | os.PathLike[str]) -> DDPGAgent:
    """A full agent from a ``checkpoint.pt`` (raises `CheckpointError`)."""
    return load_checkpoint(path).agent


# ----------------------------------------------------------------------------- outputs
def git_revision() -> str:
    """``git rev-parse HEAD`` of the source tree, or "unknown"."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5, cwd=Path(__file__).resolve().parent)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else "unknown"


def git_dirty() -> bool | None:
    """True if the source tree has uncommitted changes (None if git is unavailable)."""
    try:
        out = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                             capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
    except (OSError, subprocess.SubprocessError):
        return None
    return bool(out.stdout.strip()) if out.returncode == 0 else None


def checkpoint_extra(result: TrainResult, threads: int, **more: Any) -> dict[str, Any]:
    """The ``extra`` dict of the checkpoints (plain python only); ``reward_weights`` are the
    environment's error weights (w_x, w_y, w_Mz) of the reward, (10, 5, 5) = the paper's."""
    returns = result.returns
    return {
        "git_revision": git_revision(),
        "git_dirty": git_dirty(),
        "seed": result.seed,
        "episodes": len(result.records),
        "episodes_requested": result.episodes_requested,
        "interrupted": result.interrupted,
        "threads": threads,
        "agent_steps": result.agent_steps,
        "scaling": scaling_description(),
        "env": result.env_settings,
        "reward_weights": result.env_settings.get("reward_weights"),
        "timing": result.timing.as_dict(),
        "final_return": returns[-1] if returns else None,
        "mean_return_last_50": float(np.mean(returns[-50:])) if returns else None,
        **more,
    }


def write_csv(path: str | os.PathLike[str], records: list[EpisodeRecord]) -> Path:
    """returns.csv (`CSV_COLUMNS`, one row per episode), written atomically."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        w.writerows(r.row() for r in records)
    os.replace(tmp, path)
    return path


def write_json(path: str | os.PathLike[str], data: Any) -> Path:
    """Pretty JSON, written atomically."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(tmp, path)
    return path


def write_outputs(out: str | os.PathLike[str], result: TrainResult, threads: int = 1,
                  plot: bool = True, **extra: Any) -> dict[str, Path]:
    """Write checkpoint.pt, policy.pt, returns.csv, reward_curve.png, config.json into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    meta = checkpoint_extra(result, threads, **extra)
    paths = {
        "checkpoint": save_checkpoint(out / "checkpoint.pt", result.agent, meta),
        "policy": save_actor(out / "policy.pt", result.agent, meta),
        "returns": write_csv(out / "returns.csv", result.records),
        "config": write_json(out / "config.json", {
            "ddpg": dataclasses.asdict(result.agent.config), **meta}),
    }
    if plot and result.records:
        from tv_rl_tuner.evaluation.plots import plot_reward_curve

        png = out / "reward_curve.png"
        tmp = out / "reward_curve.tmp.png"
        plot_reward_curve(paths["returns"], tmp,
                          title=f"DDPG training, seed {result.seed}")
        os.replace(tmp, png)
        paths["reward_curve"] = png
    return paths

