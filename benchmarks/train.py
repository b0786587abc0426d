"""``tv bench train``: the full DDPG training, timed, against Stable-Baselines3 DDPG (JSON).

Both learners get the same budget (``--episodes`` episodes of the SPEC §5 training distribution,
seeded by ``--seed``) in the same process, one torch thread each, flush-to-zero on for both, and
the same environment (`TorqueVectoringEnv`; for SB3 behind a wrapper that applies our fixed
observation scaling and, if ours uses one, the same internal reward scale). SB3 settings mirror
ours: actor and critic ``net_arch=[100, 100]`` (ReLU, tanh actor), batch 70, τ 1e-3, γ 0.99,
critic lr 1e-3 and actor lr 1e-4 (SB3 has one learning rate: a subclass sets each optimiser's
own), Adam weight decay 1e-4, buffer 1e6, ``train_freq=1`` step with ``gradient_steps=1``,
``learning_starts=70`` and ``OrnsteinUhlenbeckActionNoise`` (θ 0.15, dt 0.5 s, σ 30 W_df units =
30/480 in SB3's normalised action space). Differences that SB3 does not let us remove are listed
in the JSON's ``sb3.differences`` (σ cannot decay; random warm-up actions; weight decay on
biases too; MSE without the ½).

Then both greedy policies are evaluated on the same fixed, seeded set of evaluation episodes from
the training distribution (`train.evaluation_conditions`, returns in paper units); the manual
W_df = diag(100, …) is evaluated on the same episodes as a reference.

Targets: ≤ 120 s for the full paper training and ≥ 2× faster than SB3 at an equal or better
evaluation return (issue 6); ≤ 60 s (issue 13); ≤ 20 s (issue 16, missed: docs/design.md). The
training and the evaluation returns use ``--objective`` (default: ``tv train``'s; the returns
are then that objective's rewards, ``paper``: paper units). SB3 is optional
(``requirements-bench.txt``); without it, or with ``--skip-sb3``, only our training is timed.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from tv_bringup.commands.bench import report

SB3_INSTALL = ".venv/bin/pip install -r requirements-bench.txt -c constraints.txt"
TARGET_WALL_S = 120.0
TARGET_SPEEDUP = 2.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", type=Path, default=None, help="also write the JSON here")
    parser.add_argument("--episodes", type=int, default=650, help="training episodes (650)")
    parser.add_argument("--seed", type=int, default=0, help="seed of both trainings (0)")
    parser.add_argument("--eval-episodes", type=int, default=10,
                        help="fixed evaluation episodes (10)")
    parser.add_argument("--skip-sb3", action="store_true", help="time our training only")
    parser.add_argument("--objective", default=None,
                        help="objective of the training and the evaluation returns (default: "
                             "tv train's; 'paper' = the paper's reward)")
    parser.add_argument("--no-reference-prefetch", dest="prefetch", action="store_false",
                        help="compute each episode's manual reference run at its reset, in "
                             "the training thread (the default prefetches it in a worker "
                             "thread: the same numbers, less wall time)")


# ----------------------------------------------------------------------------- ours
def training_observation(objective: str) -> str:
    """``tv train``'s observation for ``objective`` with the paper preset (the benchmark's)."""
    from tv_rl_tuner.training.online import default_observation

    return default_observation(objective, "paper")


def training_config(objective: str):
    """``tv train``'s learner settings for ``objective`` with the paper preset, but the squared
    critic loss: Stable-Baselines3's DDPG has only that one, and the head-to-head compares the
    same algorithm (``tv train --controller-params paper`` uses the Huber loss since session 15,
    the same arithmetic per step)."""
    from tv_rl_tuner.env.spaces import observation_scale
    from tv_rl_tuner.training.online import default_config

    return default_config(objective, critic_loss="mse",
                          obs_scale=observation_scale(training_observation(objective)))


def eval_env(objective: str):
    """The evaluation environment: the objective's returns, the observation the actors read."""
    from tv_rl_tuner.env.spaces import observation_layout
    from tv_rl_tuner.training.online import make_env

    return make_env({"objective": objective,
                     "observation_layout": observation_layout(training_observation(objective))})


def training_env(objective: str, prefetch: bool = True) -> dict[str, Any]:
    """``tv train``'s environment settings for ``objective`` (both learners train on it);
    ``prefetch``: the reference runs in a worker thread (`TorqueVectoringEnv`). The action cost
    is the generic 0.1 the benchmark has always used (the paper preset's ``tv train`` default is
    1 since session 18; the cost is one multiplication per period and leaves the timing alone)."""
    from tv_rl_tuner.env.spaces import observation_layout
    from tv_rl_tuner.training.online import default_action_cost

    return {"objective": objective, "action_cost": default_action_cost(objective),
            "prefetch_reference": prefetch,
            "observation_layout": observation_layout(training_observation(objective))}


def bench_ours(episodes: int, seed: int, conditions: list, objective: str,
               prefetch: bool = True) -> dict[str, Any]:
    from tv_rl_tuner.training.online import make_env, train
    from tv_rl_tuner.training.returns import evaluate_returns, greedy
    from tv_rl_tuner.training.selection import default_select_every, make_selector

    t0 = time.perf_counter()
    env = make_env(training_env(objective, prefetch))
    # as tv train does (this env is the paper preset's: --select-shield auto scores it alone)
    selector = make_selector(env, default_select_every(objective, "paper"))
    res = train(training_config(objective), episodes, seed, env=env, selector=selector)
    wall = time.perf_counter() - t0
    env.close()
    if selector is not None and selector.best_actor_state is not None:
        res.agent.actor.load_state_dict(selector.best_actor_state)  # the policy.pt of tv train
    ev = evaluate_returns(greedy(res.agent), conditions, eval_env(objective))
    t = res.timing
    return {
        "wall_s": wall,
        "sim_s": t.sim_s,
        "learn_s": t.learn_s,
        "act_s": t.act_s,
        "select_s": t.select_s,
        "selected_episode": selector.best.episode if selector and selector.best else None,
        "other_s": wall - t.sim_s - t.learn_s - t.act_s - t.select_s,
        "agent_steps": res.agent_steps,
        "gradient_steps": res.agent.updates,
        "steps_per_s": res.agent_steps / wall if wall > 0 else None,
        "episodes": len(res.records),
        "train_return_mean_last_50": float(np.mean(res.returns[-50:])),
        "eval_returns": ev,
        "eval_mean": float(np.mean(ev)),
    }


# ----------------------------------------------------------------------------- SB3
def sb3_version() -> str | None:
    try:
        import stable_baselines3
    except ImportError:
        return None
    return str(stable_baselines3.__version__)


def make_sb3_env(config, counters: dict[str, float], objective: str, prefetch: bool = True):
    """Our training env behind our observation scaling (and reward scale), timing its calls."""
    import gymnasium as gym
    from gymnasium import spaces

    from tv_rl_tuner.env.spaces import scale_observation
    from tv_rl_tuner.training.online import make_env

    class SB3View(gym.Wrapper):
        def __init__(self, env) -> None:
            super().__init__(env)
            self.observation_space = spaces.Box(-np.inf, np.inf, env.observation_space.shape,
                                                np.float32)

        def _obs(self, obs):
            return scale_observation(obs, config.obs_scale, config.obs_offset)

        def reset(self, **kwargs):
            t0 = time.perf_counter()
            obs, info = self.env.reset(**kwargs)
            counters["sim_s"] += time.perf_counter() - t0
            return self._obs(obs), info

        def step(self, action):
            t0 = time.perf_counter()
            obs, r, term, trunc, info = self.env.step(action)
            counters["sim_s"] += time.perf_counter() - t0
            return self._obs(obs), r * config.reward_scale, term, trunc, info

    return SB3View(make_env(training_env(objective, prefetch)))


def bench_sb3(episodes: int, seed: int, conditions: list, objective: str,
              prefetch: bool = True) -> dict[str, Any]:
    import torch
    from stable_baselines3 import DDPG
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import OrnsteinUhlenbeckActionNoise

    from tv_rl_tuner.env.spaces import scale_observation
    from tv_rl_tuner.training.returns import evaluate_returns

    c = training_config(objective)
    counters = {"sim_s": 0.0, "learn_s": 0.0}
    env = make_sb3_env(c, counters, objective, prefetch)
    half = 0.5 * (c.action_high - c.action_low)

    class PaperDDPG(DDPG):
        """SB3 DDPG with separate actor/critic learning rates and a timed ``train``."""

        def _update_learning_rate(self, optimizers) -> None:
            for opt, lr in ((self.actor.optimizer, c.actor_lr),
                            (self.critic.optimizer, c.critic_lr)):
                for group in opt.param_groups:
                    group["lr"] = lr

        def train(self, gradient_steps: int, batch_size: int = 100) -> None:
            t0 = time.perf_counter()
            super().train(gradient_steps, batch_size)
            counters["learn_s"] += time.perf_counter() - t0

    class StopAfterEpisodes(BaseCallback):
        def __init__(self, n: int) -> None:
            super().__init__()
            self.n, self.episodes = n, 0

        def _on_step(self) -> bool:
            self.episodes += int(np.sum(self.locals["dones"]))
            return self.episodes < self.n

    noise = OrnsteinUhlenbeckActionNoise(
        mean=np.zeros(c.action_dim), sigma=np.full(c.action_dim, c.noise_sigma / half),
        theta=c.noise_theta, dt=c.noise_dt)
    t0 = time.perf_counter()
    model = PaperDDPG(
        "MlpPolicy", env, learning_rate=c.critic_lr, buffer_size=c.buffer_size,
        learning_starts=c.learning_starts, batch_size=c.batch_size, tau=c.tau, gamma=c.gamma,
        train_freq=(1, "step"), gradient_steps=1, action_noise=noise,
        policy_kwargs={"net_arch": [c.hidden, c.hidden],
                       "optimizer_kwargs": {"weight_decay": c.weight_decay}},
        seed=seed, device="cpu", verbose=0)
    stop = StopAfterEpisodes(episodes)
    model.learn(total_timesteps=episodes * env.unwrapped.max_episode_steps, callback=stop)
    wall = time.perf_counter() - t0
    torch.set_num_threads(1)  # SB3 may change it on construction; keep the evaluation equal

    def policy(obs):
        action, _ = model.predict(scale_observation(obs, c.obs_scale, c.obs_offset),
                                  deterministic=True)
        return action

    ev = evaluate_returns(policy, conditions, eval_env(objective))
    return {
        "version": sb3_version(),
        "wall_s": wall,
        "sim_s": counters["sim_s"],
        "learn_s": counters["learn_s"],
        "other_s": wall - counters["sim_s"] - counters["learn_s"],
        "agent_steps": int(model.num_timesteps),
        "gradient_steps": int(model._n_updates),
        "steps_per_s": model.num_timesteps / wall if wall > 0 else None,
        "episodes": stop.episodes,
        "eval_returns": ev,
        "eval_mean": float(np.mean(ev)),
        "settings": {"net_arch": [c.hidden, c.hidden], "batch_size": c.batch_size, "tau": c.tau,
                     "gamma": c.gamma, "actor_lr": c.actor_lr, "critic_lr": c.critic_lr,
                     "weight_decay": c.weight_decay, "buffer_size": c.buffer_size,
                     "train_freq": 1, "gradient_steps": 1, "learning_starts": c.learning_starts,
                     "ou_sigma_normalised": c.noise_sigma / half, "ou_theta": c.noise_theta,
                     "ou_dt": c.noise_dt, "reward_scale": c.reward_scale},
        "differences": [
            f"OU sigma stays {c.noise_sigma:g} W_df units for the whole run: SB3's "
            f"OrnsteinUhlenbeckActionNoise cannot decay sigma (ours decays "
            f"{c.noise_sigma_decay:g} per agent step)",
            *([f"our actor starts at W_df {c.initial_action:g} (the objective's default), "
               "SB3's is randomly initialised"] if c.initial_action is not None else []),
            "the first learning_starts (70) actions are uniform random (SB3 warm-up), ours are "
            "the actor's with OU noise",
            "Adam weight decay 1e-4 applies to biases too (ours: weights only, as MATLAB)",
            "critic loss is MSE without the factor 1/2 (same minimiser; Adam is scale-invariant)",
        ],
    }


def manual_reference(conditions: list, objective: str) -> dict[str, Any]:
    from tv_rl_tuner.training.returns import evaluate_returns
    from tv_rl_tuner.tuners import MANUAL_W_DF

    w = np.asarray(MANUAL_W_DF)
    ev = evaluate_returns(lambda _obs: w, conditions, eval_env(objective))
    return {"w_df": list(MANUAL_W_DF), "eval_returns": ev, "eval_mean": float(np.mean(ev))}


# ----------------------------------------------------------------------------- main
def main(args: argparse.Namespace) -> int:
    import torch

    from tv_rl_tuner.env.objective import DEFAULT_OBJECTIVE, make_objective
    from tv_rl_tuner.rl.ddpg import configure_torch
    from tv_rl_tuner.training.artefacts import git_revision
    from tv_rl_tuner.training.online import default_config
    from tv_rl_tuner.training.returns import evaluation_conditions

    objective = args.objective or DEFAULT_OBJECTIVE
    configure_torch(1)
    conditions = evaluation_conditions(args.eval_episodes)
    version = None if args.skip_sb3 else sb3_version()
    if not args.skip_sb3 and version is None:
        print(f"tv bench train: stable-baselines3 is not installed; timing our training only. "
              f"Install the benchmark extras with: {SB3_INSTALL}", file=sys.stderr)
    print(f"tv bench train: our DDPG, {args.episodes} episodes …", file=sys.stderr)
    ours = bench_ours(args.episodes, args.seed, conditions, objective, args.prefetch)
    print(f"  {ours['wall_s']:.1f} s (simulation {ours['sim_s']:.1f} s, learning "
          f"{ours['learn_s']:.1f} s), eval mean return {ours['eval_mean']:.4g}", file=sys.stderr)
    sb3: dict[str, Any] | None = None
    if version is not None:
        print(f"tv bench train: Stable-Baselines3 {version} DDPG, same budget …", file=sys.stderr)
        configure_torch(1)
        sb3 = bench_sb3(args.episodes, args.seed, conditions, objective, args.prefetch)
        print(f"  {sb3['wall_s']:.1f} s, eval mean return {sb3['eval_mean']:.4g}",
              file=sys.stderr)
    out: dict[str, Any] = {
        "benchmark": "tv bench train",
        "episodes": args.episodes,
        "seed": args.seed,
        "eval_conditions": [{"mu": m, "v0_kmh": v} for m, v in conditions],
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                    "torch": torch.__version__, "torch_threads": torch.get_num_threads(),
                    "platform": platform.platform()},
        "git_revision": git_revision(),
        "objective": objective,
        "observation": training_observation(objective),
        "reward_scale": default_config(objective).reward_scale,
        "reference_prefetch": args.prefetch and make_objective(objective).needs_reference,
        "ours": ours,
        "manual_reference": manual_reference(conditions, objective),
        "sb3": sb3 if sb3 is not None else {
            "skipped": "--skip-sb3" if args.skip_sb3 else "stable-baselines3 not installed",
            "install": SB3_INSTALL},
    }
    targets: dict[str, Any] = {"wall_le_120s": ours["wall_s"] <= TARGET_WALL_S,
                               "wall_le_60s_issue13": ours["wall_s"] <= 60.0,
                               "wall_le_20s_issue16": ours["wall_s"] <= 20.0}
    if sb3 is not None:
        speedup = sb3["wall_s"] / ours["wall_s"]
        out["speedup_vs_sb3"] = speedup
        targets["speedup_ge_2x"] = speedup >= TARGET_SPEEDUP
        targets["eval_ge_sb3"] = ours["eval_mean"] >= sb3["eval_mean"]
    out["targets_met"] = targets
    report(out, args.json)
    return 0
