"""``tv train``: train the DDPG tuner (SPEC §5) and write its checkpoint, returns and plot.

Examples::

    tv train --out runs/env/          # recommended: envelope preset, relative objective, driver
    tv train --controller-params paper --objective paper --episodes 650 --seed 0 \
             --out runs/ddpg-0/                                   # the paper's training
    tv train --controller-params paper --out runs/paper/   # the paper preset, relative objective
    tv train --offline data.npz --updates 20000 --init runs/ddpg-0/checkpoint.pt --out runs/off/
    tv train --controller-params paper --objective paper --reward-weights 10,0,5 \
             --out runs/ddpg-ctrl-0/                # the paper's reward, other weights (below)

On-policy output in ``--out``: ``checkpoint.pt`` (actor, critic, targets, optimisers, config,
git revision, seed, episodes, threads, scalings), ``policy.pt`` (actor only, for ``tv eval``
and the tuner node), ``returns.csv`` (episode, return, sigma, terminated, steps, wall_s, mu,
v0_kmh, critic_loss, w_fl, w_fr, w_rl, w_rr), ``reward_curve.png`` and ``config.json``.
Ctrl-C saves what exists and exits with status 130.

``--offline`` trains from a transition dataset (``tv bag dataset`` format) without the
simulator and prints the critic TD loss over the dataset before and after.

``--reward-weights WX,WY,WMZ`` replaces the paper's error weights (10, 5, 5) of the reward
``−0.01 (WX ē_x² + WY ē_y² + WMZ ē_Mz²) + 6 M + N`` (docs/beyond_paper.md); the weights are
recorded as ``reward_weights`` in the checkpoints' extra and config.json. Offline training takes
its rewards from the dataset (``tv bag dataset --reward-weights``), so the option is refused there.

``--mu-range LO,HI`` and ``--v0-range LO,HI`` (km/h) replace the training distribution: the
paper's μ ~ U[0.4, 0.6], v0 ~ U[80, 130] km/h (SPEC §5), except μ ~ U[0.4, 0.7] with the
``envelope`` preset and an objective beyond the paper's (the seed study's choice,
`tv_rl_tuner.training.online.STUDY_MU_RANGE`); they are recorded in config.json, and
``scripts/tuner_study.py --mu-range --v0-range`` validates on the same range.

For the objectives beyond the paper's (default ``relative``) the learner settings default to the
seed study's (docs/results.md): the actor started at the manual W_df, σ decay 1e-4, and an action
cost ``--action-cost 0.1`` (each period's reward loses 0.1 · mean ln(W/W_manual)²; a learner
term, not part of the objective that ``tv eval`` and the GA report; 1 with the ``paper`` preset
since its own study in session 18). ``--objective paper`` keeps
the paper's settings, bit for bit.

``--population K`` trains K learners that differ only in their seed (member j: seed SEED·K + j,
in ``OUT/member-j/``) and keeps the one whose chosen candidate scores best on the selection
conditions; ``OUT`` then holds its files and ``population.json``. The ``paper`` preset's default
is 2 where a checkpoint selection scores candidates (session 23's study,
`tv_rl_tuner.training.population`); every other preset trains one learner.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from tv_bringup.arguments import (
    add_controller_params,
    controller_params,
    error_weights_arg,
    finite_float,
    input_file,
    nonnegative_float,
    nonnegative_int,
    objective_terms_arg,
    output_dir,
    positive_float,
    positive_int,
    probability,
    range_arg,
)
from tv_bringup.errors import CliError, reading
from tv_rl_tuner.env.objective import BETA_HINGES, DEFAULT_OBJECTIVE, OBJECTIVES
from tv_rl_tuner.env.spaces import (
    OBSERVATIONS,
    layout_of,
    observation_layout,
    observation_name,
    observation_scale,
)
from tv_rl_tuner.rl.ddpg import DDPGConfig

if TYPE_CHECKING:
    from pathlib import Path

    from tv_controller.params import ControllerParams

#: ``--select-shield``'s modes: the controller node's ``sideslip_shield`` modes
#: (`tv_controller.sideslip_shield.SHIELD_MODES`, not imported here: it loads the numba kernels)
SELECT_SHIELD_MODES = ("auto", "enabled", "disabled")
#: ``--select-key``'s keys: `tv_rl_tuner.training.selection.SELECTION_KEYS` (not imported here
#: for the same reason)
SELECT_KEYS = ("wins", "bounded_worst")
#: ``--select-actor``'s choices: `tv_rl_tuner.training.selection.SELECTION_ACTORS` (likewise)
SELECT_ACTORS = ("online", "target", "both")
#: ``--select-shield``'s default: behind the shield where the preset deploys behind it, chosen by
#: the seed study on validation conditions (docs/results.md, "Adopted: candidates scored behind
#: the shield")
SELECT_SHIELD = "auto"
#: ``--population``: called after every episode of a member (the population's progress bar; set
#: in the member's process, `_report_to`), None otherwise
_member_episode: Callable[[], None] | None = None


def _config(args: argparse.Namespace) -> DDPGConfig:
    from tv_rl_tuner.training.online import default_config, default_gamma, default_huber_delta

    overrides = {k: v for k, v in (("reward_scale", args.reward_scale),
                                   ("noise_sigma", args.noise_sigma),
                                   ("noise_sigma_decay", args.noise_decay),
                                   ("initial_action", args.initial_action),
                                   ("huber_delta", getattr(args, "huber_delta", None)))
                 if v is not None}
    overrides["critic_loss"] = critic_loss(args)
    if overrides["critic_loss"] == "huber":  # the seed study's δ unless --huber-delta
        overrides.setdefault("huber_delta",
                             default_huber_delta(args.objective, args.controller_params))
    overrides["gamma"] = default_gamma(args.objective, args.controller_params) \
        if args.gamma is None else args.gamma
    if overrides.get("initial_action") == RANDOM_INIT:
        overrides["initial_action"] = None  # torch's default initialisation
    overrides["action_low"], overrides["action_high"] = action_range(args)
    overrides["obs_scale"] = observation_scale(observation(args))
    return default_config(args.objective, **overrides)


RANDOM_INIT = "random"


def critic_loss(args: argparse.Namespace) -> str:
    """``--critic-loss``, else the seed studies' for the run's objective and preset
    (`tv_rl_tuner.training.online.default_critic_loss`)."""
    from tv_rl_tuner.training.online import default_critic_loss

    if args.critic_loss is not None:
        return args.critic_loss
    return default_critic_loss(args.objective, args.controller_params)


def observation(args: argparse.Namespace) -> str:
    """``--observation``, or the seed study's choice for the run's objective and preset
    (`tv_rl_tuner.training.online.default_observation`); with ``--offline`` a variant of the
    pose layout (``no_pose`` for ``driver``), which `_offline` replaces by ``driver`` for a
    dataset of the driver layout. An ``--init`` actor's own variant replaces the default in
    `_online`."""
    from tv_rl_tuner.training.online import default_observation

    if args.observation:
        return args.observation
    name = default_observation(args.objective, args.controller_params)
    if getattr(args, "offline", None) is not None and observation_layout(name) != "pose":
        return "no_pose"
    return name


def select_every(args: argparse.Namespace) -> int:
    """The run's checkpoint-selection schedule step: ``--select-every`` or its default for the
    objective and preset (0: no selection)."""
    from tv_rl_tuner.training.selection import default_select_every

    if args.select_every is not None:
        return args.select_every
    return default_select_every(args.objective, args.controller_params)


def mu_range(args: argparse.Namespace) -> tuple[float, float]:
    """The training range of μ: ``--mu-range``, else the seed study's default for the objective
    and preset (`tv_rl_tuner.training.online.default_mu_range`)."""
    from tv_rl_tuner.training.online import default_mu_range

    if args.mu_range is not None:
        return tuple(args.mu_range)
    return default_mu_range(args.objective, args.controller_params)


def action_range(args: argparse.Namespace) -> tuple[float, float]:
    """The W_df range the actor's tanh output maps onto: ``--action-range``, else the seed
    study's default for the objective and preset (`tv_rl_tuner.training.online
    .default_action_range`: the paper's [40, 1000] unless a study chose otherwise); with
    ``--offline`` the paper's (a recorded dataset's weights span the controller's bounds)."""
    from tv_rl_tuner.training.online import default_action_range

    if getattr(args, "action_range", None) is not None:
        return tuple(args.action_range)
    if getattr(args, "offline", None) is not None:
        return default_action_range("paper", args.controller_params)
    return default_action_range(args.objective, args.controller_params)


def check_action_range(args: argparse.Namespace, cp: ControllerParams) -> str | None:
    """Why ``--action-range`` cannot be used as given (None: it can): it must lie inside the
    preset's W_df bounds with LO < HI, hold the initial action strictly inside, and start a
    fresh online training (an ``--init`` or ``--offline`` agent keeps its own range)."""
    if args.action_range is None:
        return None
    lo, hi = args.action_range
    if args.init is not None or args.offline is not None:
        return "--action-range applies to a fresh online training only (an --init or " \
               "--offline agent keeps its checkpoint's range)"
    if not cp.w_df_min <= lo < hi <= cp.w_df_max:
        return (f"--action-range {lo:g},{hi:g} must satisfy {cp.w_df_min:g} <= LO < HI <= "
                f"{cp.w_df_max:g} (the controller preset's W_df bounds)")
    w0 = _config(args).initial_action  # None: torch's default initialisation
    if w0 is not None and not lo < w0 < hi:
        return (f"--action-range {lo:g},{hi:g} must hold the actor's initial W_df {w0:g} "
                "strictly inside (see --initial-action)")
    return None


def initial_action(text: str) -> float | str:
    """``--initial-action``: a W_df value or ``random`` (torch's default initialisation)."""
    if text.strip().lower() == RANDOM_INIT:
        return RANDOM_INIT
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a W_df value (e.g. 100) or '{RANDOM_INIT}', got {text!r}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--episodes", type=nonnegative_int, default=650,
                        help="training episodes (650)")
    parser.add_argument("--seed", type=nonnegative_int, default=0,
                        help="agent and condition seed")
    parser.add_argument("--out", type=output_dir, required=True, help="output directory")
    parser.add_argument("--threads", type=positive_int, default=1,
                        help="torch intra-op threads (1: fastest for these networks; the "
                             "returns are reproducible for the same seed and thread count)")
    parser.add_argument("--offline", type=input_file, default=None, metavar="DATA.npz",
                        help="pure off-policy training from a transition dataset")
    parser.add_argument("--updates", type=nonnegative_int, default=10_000,
                        help="gradient steps with --offline (10000)")
    parser.add_argument("--init", type=input_file, default=None, metavar="CKPT",
                        help="start from this full checkpoint (checkpoint.pt)")
    parser.add_argument("--duration", type=finite_float, default=None,
                        help="episode length in s (default 15 s = 30 agent steps; for tests)")
    parser.add_argument("--reward-scale", type=positive_float, default=None,
                        help="learner-internal reward scale (default "
                             "online.DEFAULT_REWARD_SCALE = 1e-5; returns are always reported "
                             "in paper units)")
    parser.add_argument("--reward-weights", type=error_weights_arg, default=None,
                        metavar="WX,WY,WMZ",
                        help="error weights of the reward (default 10,5,5 = the paper's; "
                             "beyond the paper: docs/beyond_paper.md)")
    parser.add_argument("--objective", choices=OBJECTIVES, default=DEFAULT_OBJECTIVE,
                        help="what the agent is rewarded for: relative (improvement over the "
                        "manual tuning, docs/design.md) or paper (the paper's reward) "
                        "(default: %(default)s)")
    parser.add_argument("--objective-terms", type=objective_terms_arg, default=None,
                        metavar="BETA,EY,MARGIN",
                        help="the relative objective's β-hinge weight, e_y weight and β margin "
                        "(default 100,10,0; docs/design.md)")
    parser.add_argument("--action-cost", type=nonnegative_float, default=None, metavar="LAMBDA",
                        help="the learner's action regularisation: each period's reward loses "
                        "LAMBDA * mean ln(W/W_manual)^2 (default 0.1, with --controller-params "
                        "paper 1, chosen by seed studies; with --objective paper: 0 and nothing "
                        "else allowed)")
    parser.add_argument("--beta-hinge", choices=BETA_HINGES, default=None,
                        help="the threshold of the learner reward's sideslip hinge: the manual "
                        "run's max |beta| over the whole episode (episode, the objective's own) "
                        "or up to the end of each period (so_far: a rise above manual's "
                        "sideslip is charged when it happens) (default so_far with "
                        "--controller-params paper, chosen by the seed study; else episode; "
                        "beyond the paper; not with --objective paper)")
    parser.add_argument("--beta-step", type=nonnegative_float, default=None, metavar="C",
                        help="a fixed cost C added to the learner's reward in every period whose "
                        "max |beta| is above the sideslip hinge's threshold, so that a small "
                        "excess costs at least C (default 1 with --controller-params paper, "
                        "chosen by the seed study; else 0: none; beyond the paper; with "
                        "--objective paper: 0 and nothing else allowed)")
    parser.add_argument("--ex-hinge", type=nonnegative_float, default=0.0, metavar="LAMBDA",
                        help="the learner's hinge on max |e_x| above the manual run's: each "
                        "period loses LAMBDA * max(0, max|e_x| - M_x) / M_x (default 0: none; "
                        "100 and 300 did worse in the seed study, docs/results.md; beyond the "
                        "paper; with --objective paper: 0 and nothing else allowed)")
    parser.add_argument("--initial-action", type=initial_action, default=None, metavar="W",
                        help="start the actor at this W_df, or 'random' for torch's default "
                        "initialisation (default: 100, the manual tuning, chosen by the seed "
                        "study; with --objective paper: random, the paper's)")
    parser.add_argument("--observation", choices=tuple(OBSERVATIONS), default=None,
                        help="what the networks see: paper (all nine entries), no_pose (ψ, X, "
                        "Y masked: a policy independent of the odometry frame; beyond the "
                        "paper, docs/design.md) or driver (the driver's δ, mean T_ff and its "
                        "rate in the pose's place; beyond the paper; offline from 'tv bag dataset "
                        "--observation-layout driver') "
                        "(default: driver with the envelope and paper presets and an objective "
                        "beyond the paper's, chosen by the seed studies; else paper)")
    parser.add_argument("--action-range", type=range_arg, default=None, metavar="LO,HI",
                        help="the W_df range the actor's tanh output maps onto, inside the "
                        "preset's W_df bounds (default 40,160 with --controller-params paper "
                        "and an objective beyond the paper's, chosen by the seed study; else "
                        "40,1000, the paper's; beyond the paper: docs/results.md)")
    parser.add_argument("--noise-sigma", type=nonnegative_float, default=None, metavar="W",
                        help="initial OU exploration σ in W_df units (default 30, the paper's)")
    parser.add_argument("--noise-decay", type=nonnegative_float, default=None, metavar="RATE",
                        help="σ decay per agent step (default 1e-4, chosen by the seed study; "
                        "with --objective paper: 1e-3, the paper's)")
    parser.add_argument("--critic-loss", choices=("mse", "huber"), default=None,
                        help="the critic's loss on the TD error: mse (0.5 e², the paper's) or "
                        "huber (δ: --huber-delta, in the learner's reward units; beyond the paper, "
                        "docs/results.md) (default huber with the envelope and paper presets "
                        "and an objective beyond the paper's, chosen by the seed studies; else "
                        "mse; with --init the checkpoint's unless given)")
    parser.add_argument("--huber-delta", type=positive_float, default=None, metavar="D",
                        help="the Huber loss's δ in the learner's reward units: quadratic for "
                        "TD errors up to D, linear beyond (default 3 with --controller-params "
                        "paper and an objective beyond the paper's, chosen by the seed study; "
                        "else 1; with the Huber loss only; beyond the paper)")
    parser.add_argument("--gamma", type=probability, default=None, metavar="G",
                        help="the critic's discount per agent period, in [0, 1] (default 0.7 "
                        "with --controller-params envelope and an objective beyond the paper's, "
                        "chosen by the seed study; else 0.99, the paper's; with --init the "
                        "checkpoint's unless given)")
    parser.add_argument("--mu-range", type=range_arg, default=None, metavar="LO,HI",
                        help="training distribution of the road friction μ (default 0.4,0.7 with "
                        "--controller-params envelope and an objective beyond the paper's, "
                        "chosen by the seed study; else 0.4,0.6, the paper's)")
    parser.add_argument("--low-mu-fraction", type=probability, default=0.0, metavar="P",
                        help="share of the training episodes whose mu is redrawn from the low "
                        "end of --mu-range (within 0.05; beyond the paper; default 0, the "
                        "paper's uniform mu)")
    parser.add_argument("--v0-range", type=range_arg, default=None, metavar="LO,HI",
                        help="training distribution of the initial speed in km/h (default "
                        "80,130, the paper's)")
    parser.add_argument("--select-every", type=nonnegative_int, default=None, metavar="N",
                        help="checkpoint selection: score the greedy actor every N episodes "
                        "from --select-from (and at the last) against the manual W_df on 20 "
                        "held-out conditions of the training distribution and keep the best as "
                        "policy.pt (checkpoint.pt stays the final agent); 0: off, the final "
                        "actor (default: 50 with the envelope and paper presets, 100 "
                        "otherwise, chosen by the seed studies, ~12 s per 650 episodes behind "
                        "the shield; "
                        "with --objective paper: 0, the paper's; beyond the paper, "
                        "docs/design.md)")
    parser.add_argument("--select-from", type=positive_int, default=None, metavar="EPISODE",
                        help="first candidate episode of --select-every (default 250)")
    parser.add_argument("--select-key", choices=SELECT_KEYS, default="wins",
                        help="how the candidates are ranked: wins (most wins, then the lowest "
                        "mean max|e_x| ratio; default) or bounded_worst (those whose worst "
                        "ratio is <= 1 first, then the same; beyond the paper, "
                        "docs/study/selection_bounded_worst_rule.txt)")
    parser.add_argument("--select-actor", choices=SELECT_ACTORS, default=None,
                        help="which actor of each candidate episode is scored: online (the "
                        "actor itself), target (DDPG's target actor, a Polyak average of the "
                        "online one over ~33 episodes) or both (twice the scorings); "
                        "config.json records which was chosen (default both with "
                        "--controller-params paper, chosen by the seed study, "
                        "docs/study/select_actor_paper_rule.txt; else online; beyond the "
                        "paper)")
    parser.add_argument("--select-conditions", type=positive_int, default=None, metavar="N",
                        help="number of selection conditions; the first 20 of a larger N are "
                        "20's (default 40 with --controller-params paper, chosen by the seed "
                        "study, docs/study/select_conditions_paper_rule.txt; else 20; beyond "
                        "the paper)")
    parser.add_argument("--select-low-mu", type=nonnegative_int, default=0, metavar="N",
                        help="score the candidates on N more conditions from the low-mu end of "
                        "the training distribution (mu within 0.05 of its low end; default 0)")
    parser.add_argument("--select-mu-range", type=range_arg, default=None, metavar="LO,HI",
                        help="draw the 20 selection conditions' mu from this range (default "
                        "0.4,0.7 with --controller-params paper and the paper's training range, "
                        "chosen by the seed study, docs/study/selection_range_paper_rule.txt; "
                        "else --mu-range)")
    parser.add_argument("--no-reference-prefetch", dest="reference_prefetch",
                        action="store_false",
                        help="compute each episode's manual reference run (relative objective) "
                        "at its reset instead of during the episode before, in a worker thread "
                        "(the same numbers; for timing)")
    parser.add_argument("--keep-candidates", action="store_true",
                        help="also write every scored candidate's actor as "
                        "candidates/policy-epNNNN.pt (selection studies without retraining)")
    parser.add_argument("--select-shield", choices=SELECT_SHIELD_MODES, default=SELECT_SHIELD,
                        help="score the candidates behind the sideslip shield: auto = where the "
                        "preset deploys its policy behind it (envelope), enabled, disabled: the "
                        f"actor alone (default {SELECT_SHIELD}, chosen by the seed study; ~7 s "
                        "more per training; docs/results.md)")
    add_controller_params(parser, "the agent is trained with")
    parser.add_argument("--guard", action="store_true",
                        help="also write the policy's domain guard, policy.guard.json beside it "
                        "(as 'tv guard' does: 200 greedy runs on the training distribution, "
                        "4-7 s; tv launch --weights policy then runs the policy behind it; "
                        "beyond the paper)")
    parser.add_argument("--population", type=positive_int, default=None, metavar="K",
                        help="train K learners that differ only in their seed (member j: seed "
                        "SEED*K+j, in OUT/member-j/) and keep the one whose chosen candidate "
                        "scores best on the selection conditions; OUT gets its files and "
                        "population.json (default 2 with --controller-params paper where a "
                        "checkpoint selection scores candidates, chosen by the seed study, "
                        "docs/study/population_paper_rule.txt; else 1; beyond the paper)")
    parser.add_argument("--population-workers", type=positive_int, default=None, metavar="N",
                        help="train at most N members at once, each in its own process "
                        "(default: K or this process's CPUs if fewer; 1: one after the other "
                        "in this process, tv sweep's default; the same numbers either way)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def main(args: argparse.Namespace) -> int:
    from tv_rl_tuner.rl.checkpoint import CheckpointError
    from tv_rl_tuner.rl.ddpg import configure_torch

    if args.threads < 1 or args.episodes < 0 or args.updates < 0:
        print("tv train: --threads must be >= 1, --episodes and --updates >= 0", file=sys.stderr)
        return 2
    if args.reward_weights is not None and args.objective != "paper":
        print("tv train: --reward-weights applies to --objective paper only", file=sys.stderr)
        return 2
    learner_terms = {"--action-cost": args.action_cost,
                     "--beta-hinge": getattr(args, "beta_hinge", None) not in (None, "episode"),
                     "--beta-step": getattr(args, "beta_step", None),
                     "--ex-hinge": getattr(args, "ex_hinge", None)}
    for flag, given in learner_terms.items():
        if given and args.objective == "paper":
            print(f"tv train: {flag} applies to the objectives beyond the paper's",
                  file=sys.stderr)
            return 2
    if args.offline is not None and (args.select_every or args.select_from is not None
                                     or args.keep_candidates):
        print("tv train: --select-every/--select-from/--keep-candidates apply to online "
              "training only", file=sys.stderr)
        return 2
    if args.offline is not None and (args.select_key != "wins" or args.select_low_mu
                                     or args.select_actor is not None
                                     or args.select_conditions is not None
                                     or args.low_mu_fraction
                                     or args.select_mu_range is not None):
        print("tv train: --select-key/--select-actor/--select-conditions/--select-low-mu/"
              "--select-mu-range/--low-mu-fraction apply to online training only",
              file=sys.stderr)
        return 2
    if args.objective_terms is not None and args.objective != "relative":
        print("tv train: --objective-terms applies to --objective relative only", file=sys.stderr)
        return 2
    if args.offline is not None and args.reward_weights is not None:
        print("tv train: --reward-weights does not apply to --offline (the rewards come from the "
              "dataset: use 'tv bag dataset --reward-weights')", file=sys.stderr)
        return 2
    if getattr(args, "huber_delta", None) is not None and args.init is None:
        loss = critic_loss(args)
        if loss != "huber":
            print(f"tv train: --huber-delta applies to the Huber critic loss (this run's is "
                  f"{loss}: add --critic-loss huber)", file=sys.stderr)
            return 2
    cp = controller_params(args.controller_params)
    why = check_action_range(args, cp)
    if why is not None:
        print(f"tv train: {why}", file=sys.stderr)
        return 2
    args.observation_given = args.observation is not None
    args.observation = observation(args)  # as config.json records it
    configure_torch(args.threads)
    population = getattr(args, "population", None)
    if population is not None and population > 1 and args.offline is not None:
        print("tv train: --population applies to online training only", file=sys.stderr)
        return 2
    if args.offline is None and (population is None or population > 1):
        from tv_rl_tuner.training.population import default_population
        from tv_rl_tuner.training.selection import STUDY_SELECT_FROM, candidates

        scored = bool(candidates(args.episodes, select_every(args),
                                 args.select_from or STUDY_SELECT_FROM))
        if population is None:  # the preset's, where a selection scores candidates to choose by
            population = default_population(args.objective, args.controller_params) \
                if scored else 1
        elif not scored:
            print("tv train: --population needs the checkpoint selection to choose a member by "
                  "(--select-every > 0, off by default with --objective paper, and --episodes "
                  ">= --select-from)", file=sys.stderr)
            return 2
    population = population or 1
    try:
        if args.offline is not None:
            return _offline(args)
        if population > 1:
            return _population(args, cp, population)
        return _online(args, cp)
    except CheckpointError as exc:
        print(f"tv train: {exc}", file=sys.stderr)
        return 2


def _online(args: argparse.Namespace, cp: ControllerParams) -> int:
    from tqdm import tqdm

    from tv_controller.sideslip_shield import shield_on
    from tv_rl_tuner.training.artefacts import write_outputs
    from tv_rl_tuner.training.offline import load_agent
    from tv_rl_tuner.training.online import (
        check_observation_match,
        default_action_cost,
        default_beta_hinge,
        default_beta_step,
        make_env,
        train,
    )
    from tv_rl_tuner.training.selection import (
        STUDY_SELECT_FROM,
        default_select_actor,
        default_select_conditions,
        default_select_mu_range,
        make_selector,
    )

    agent = None
    if args.init is not None:
        agent = _with_gamma(_reseeded(load_agent(args.init), args.seed), args.gamma,
                            args.critic_loss, getattr(args, "huber_delta", None))
        if not getattr(args, "observation_given", True):  # resume in the actor's own variant
            args.observation = observation_name(agent.config.obs_scale) or "paper"
    env_kwargs = {} if args.duration is None else {"duration": args.duration}
    env_kwargs["controller_params"] = cp
    env_kwargs["prefetch_reference"] = args.reference_prefetch
    env_kwargs["observation_layout"] = observation_layout(args.observation)
    env_kwargs["objective"] = args.objective
    env_kwargs["action_cost"] = default_action_cost(args.objective, args.controller_params) \
        if args.action_cost is None else args.action_cost
    env_kwargs["beta_hinge"] = default_beta_hinge(args.objective, args.controller_params) \
        if getattr(args, "beta_hinge", None) is None else args.beta_hinge
    env_kwargs["beta_step"] = default_beta_step(args.objective, args.controller_params) \
        if getattr(args, "beta_step", None) is None else args.beta_step
    env_kwargs["ex_hinge"] = getattr(args, "ex_hinge", 0.0)
    if args.objective_terms is not None:
        from tv_rl_tuner.env.objective import make_objective

        env_kwargs["objective"] = make_objective(args.objective, terms=args.objective_terms)
    if args.reward_weights is not None:
        env_kwargs["reward_weights"] = args.reward_weights
    args.mu_range = mu_range(args)  # as config.json records it
    env_kwargs["mu_range"] = args.mu_range
    if args.low_mu_fraction:
        env_kwargs["low_mu_fraction"] = args.low_mu_fraction
    if args.v0_range is not None:
        env_kwargs["v0_kmh_range"] = args.v0_range
    if agent is not None:
        try:
            check_observation_match(agent.config.obs_scale, env_kwargs["observation_layout"])
        except ValueError as exc:
            print(f"tv train: --init {args.init}: {exc} (--observation {args.observation})",
                  file=sys.stderr)
            return 2
    env = make_env(env_kwargs)
    every = select_every(args)
    if args.select_mu_range is None:
        args.select_mu_range = default_select_mu_range(args.controller_params, args.mu_range)
    selector = make_selector(env, every, args.select_from or STUDY_SELECT_FROM,
                             shield_on(args.select_shield, args.controller_params),
                             args.keep_candidates, args.select_key, args.select_low_mu,
                             args.select_mu_range,
                             default_select_actor(args.objective, args.controller_params)
                             if args.select_actor is None else args.select_actor,
                             default_select_conditions(args.objective, args.controller_params)
                             if args.select_conditions is None else args.select_conditions)
    if selector is None and (args.keep_candidates or args.select_actor not in (None, "online")
                             or args.select_conditions is not None):
        print("tv train: --keep-candidates/--select-actor/--select-conditions need the "
              "checkpoint selection (--select-every > 0; off by default with --objective "
              "paper)", file=sys.stderr)
        return 2
    bar = tqdm(total=args.episodes, desc="DDPG", unit="ep", disable=args.quiet,
               file=sys.stderr, dynamic_ncols=True, delay=0.5)  # nothing if it fails at once

    def progress(record, result) -> None:
        t = result.timing
        sps = result.agent_steps / t.total_s if t.total_s > 0 else 0.0
        bar.set_postfix_str(f"ep {record.episode} return {record.ret:.4g} "
                            f"σ {record.sigma:.2f} {sps:.0f} steps/s", refresh=False)
        bar.update(1)
        if _member_episode is not None:
            _member_episode()

    try:
        result = train(_config(args), args.episodes, args.seed, agent=agent, env=env,
                       on_episode=progress, selector=selector)
    finally:
        bar.close()
    init = str(args.init) if args.init is not None else None
    paths = write_outputs(args.out, result, threads=args.threads, init=init,
                          controller_params=args.controller_params,
                          select_mu_range=list(args.select_mu_range) if selector else None,
                          command="tv train " + " ".join(sys.argv[2:]) if sys.argv else "")
    t = result.timing
    n = len(result.records)
    print(f"{n} episodes, {result.agent_steps} agent steps in {t.total_s:.1f} s "
          f"(simulation {t.sim_s:.1f} s, act {t.act_s:.1f} s, learning {t.learn_s:.1f} s, "
          f"selection {t.select_s:.1f} s); final return {result.returns[-1]:.4g} → {args.out}"
          if n else f"no episode completed → {args.out}", file=sys.stderr)
    best = selector.best if selector is not None else None
    if best is not None:
        episodes = sorted({sc.episode for sc in selector.scores})
        which = "" if selector.actors == "online" else f" ({best.actor} actor)"
        print(f"  checkpoint selection: episode {best.episode}{which} of "
              f"{', '.join(str(e) for e in episodes)} ({best.wins}/{best.n} "
              f"wins against manual, mean max |e_x| ratio {best.mean_ex_ratio:.3f}) → policy.pt",
              file=sys.stderr)
    if args.guard and n and not result.interrupted:
        paths["guard"] = _write_guard(args, cp, paths["policy"])
    for name, path in paths.items():
        print(f"  {name}: {path}", file=sys.stderr)
    _paper_preset_note(args)
    if result.interrupted:
        print(f"tv train: interrupted after {n} of {args.episodes} episodes; saved the "
              f"checkpoint and returns so far in {args.out}", file=sys.stderr)
        return 130
    return 0


def _population(args: argparse.Namespace, cp: ControllerParams, size: int) -> int:
    """``--population K``: train the members (`tv_rl_tuner.training.population`), each a plain
    run into OUT/member-j/, then copy the best one's files into OUT and write population.json."""
    import multiprocessing
    import os
    import shutil
    import threading
    import time
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    from tv_rl_tuner.training.artefacts import write_json
    from tv_rl_tuner.training.population import (
        POPULATION_FILE,
        member_dir,
        member_seeds,
        population_record,
    )
    from tv_rl_tuner.training.selection import Score

    seeds = member_seeds(args.seed, size)
    members = [argparse.Namespace(**{**vars(args), "seed": s, "out": member_dir(args.out, j),
                                     "population": 1, "quiet": True})
               for j, s in enumerate(seeds)]
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    workers = min(size, args.population_workers or cpus or 1)
    print(f"population of {size}: seeds {', '.join(map(str, seeds))}, {workers} at a time "
          f"→ {args.out}/member-*", file=sys.stderr)
    bar = tqdm(total=size * args.episodes, desc=f"DDPG ×{size}", unit="ep", disable=args.quiet,
               file=sys.stderr, dynamic_ncols=True, delay=0.5)
    t0 = time.perf_counter()
    codes: list[int] = []
    try:
        if workers == 1:
            codes = [_report_to(lambda: bar.update(1), _online, m, cp) for m in members]
        else:
            ctx = multiprocessing.get_context("spawn")
            episodes = ctx.Queue()
            reader = threading.Thread(target=_count_episodes, args=(episodes, bar), daemon=True)
            reader.start()
            try:
                with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_member_reports,
                                         initargs=(episodes,)) as pool:
                    codes = list(pool.map(_member, members, [cp] * size))
            finally:
                episodes.put(None)
                reader.join(timeout=5.0)
    except KeyboardInterrupt:
        codes = [130]
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    failed = [(j, c) for j, c in enumerate(codes) if c != 0]
    if 130 in codes:
        print(f"tv train: interrupted; the members' checkpoints so far are in "
              f"{args.out}/member-*", file=sys.stderr)
        return 130
    if failed:
        j, c = failed[0]
        print(f"tv train: member {j} (seed {seeds[j]}) exited with status {c}; its files are "
              f"in {members[j].out}", file=sys.stderr)
        return c
    record = population_record(args.seed, seeds, [m.out for m in members], args.select_key,
                               workers=workers, wall_s=wall)
    best = record["chosen"]
    out = args.out
    for f in sorted(members[best].out.iterdir()):
        if f.is_file():
            tmp = out / f".{f.name}.tmp"
            shutil.copy2(f, tmp)
            os.replace(tmp, out / f.name)
    write_json(out / POPULATION_FILE, record)
    with open(out / "config.json") as fh:
        config = json.load(fh)
    write_json(out / "config.json", {**config, "population": record})
    scores = [m["score"] for m in record["members"]]
    others = "; ".join(f"member {j}: {sc['wins']}/{sc['n']}, {sc['mean_ex_ratio']:.3f}"
                       for j, sc in enumerate(scores) if j != best)
    sc = Score.from_dict(scores[best])
    print(f"population of {size} in {wall:.1f} s: member {best} (seed {seeds[best]}) kept, "
          f"{sc.wins}/{sc.n} selection wins, mean max |e_x| ratio {sc.mean_ex_ratio:.3f} "
          f"({others}) → {out / 'policy.pt'}", file=sys.stderr)
    _paper_preset_note(args)
    return 0


def _paper_preset_note(args: argparse.Namespace) -> None:
    """What the seed study says of the paper preset beyond the paper's objective."""
    if args.objective != "paper" and args.controller_params == "paper" and not args.quiet:
        print("note: with the paper preset this objective trains policies that vary over "
              "seeds (seed study, session 23: a population of two wins median 76 of the four "
              "validation sets' 80 conditions, the worst seed 31; docs/results.md); the "
              "recommended set-up is tv train's default (--controller-params envelope)",
              file=sys.stderr)


def _member(args: argparse.Namespace, cp: ControllerParams) -> int:
    """One member of ``--population``, in a worker process of its own."""
    from tv_rl_tuner.rl.ddpg import configure_torch

    configure_torch(args.threads)
    return _online(args, cp)


def _report_to(report: Callable[[], None], fn: Callable[..., int], *args: object) -> int:
    """``fn(*args)`` with `_member_episode` = ``report`` for its duration."""
    global _member_episode
    _member_episode = report
    try:
        return fn(*args)
    finally:
        _member_episode = None


def _member_reports(episodes: Any) -> None:
    """A member process's initializer: every episode puts a 1 on the population's queue."""
    global _member_episode
    _member_episode = lambda: episodes.put(1)  # noqa: E731


def _count_episodes(episodes: Any, bar: Any) -> None:
    """The population's progress: one step per member episode, until a None arrives."""
    while (item := episodes.get()) is not None:
        bar.update(item)


def _write_guard(args: argparse.Namespace, cp: ControllerParams, policy: Path) -> Path:
    """``--guard``: the domain guard of the policy just written, on its training distribution."""
    from tv_bringup.arguments import load_policy
    from tv_bringup.commands.guard import write_guard
    from tv_rl_tuner.domain_guard import CALIBRATION_RUNS, DEFAULT_MARGIN, guard_path

    out = guard_path(policy)
    write_guard(out, load_policy(policy, cp), cp, args.controller_params, DEFAULT_MARGIN,
                CALIBRATION_RUNS, args.mu_range, args.v0_range)
    return out


def _reseeded(agent, seed: int):
    """A fresh agent seeded by ``seed`` (noise, replay) with the networks, optimisers and
    progress (σ continues) of the warm-start ``agent``."""
    from tv_rl_tuner.rl.ddpg import DDPGAgent

    fresh = DDPGAgent(dataclasses.replace(agent.config, seed=seed))
    fresh.load_state_dict(agent.state_dict())
    return fresh


def _with_gamma(agent, gamma: float | None, critic_loss: str | None = None,
                huber_delta: float | None = None):
    """``agent`` learning with discount ``gamma``, critic loss ``critic_loss`` and Huber δ
    ``huber_delta`` from now on (``--gamma``, ``--critic-loss``, ``--huber-delta`` with
    ``--init``; the checkpoint's own when None)."""
    changes = {k: v for k, v in (("gamma", gamma), ("critic_loss", critic_loss),
                                 ("huber_delta", huber_delta)) if v is not None}
    if changes:
        agent.config = dataclasses.replace(agent.config, **changes)
    return agent


def _offline(args: argparse.Namespace) -> int:
    from tv_rl_tuner.rl.checkpoint import save_actor, save_checkpoint
    from tv_rl_tuner.training.artefacts import git_revision, write_json
    from tv_rl_tuner.training.offline import load_agent, load_dataset, train_offline

    agent = _with_gamma(load_agent(args.init), args.gamma, args.critic_loss,
                        getattr(args, "huber_delta", None)) \
        if args.init is not None else None
    try:
        with reading(args.offline, "--offline"):
            data = load_dataset(args.offline)
    except ValueError as exc:  # numpy's "contains pickled data": not an .npz at all
        raise CliError(f"--offline {args.offline}: not a transition dataset (the .npz of "
                       f"'tv bag dataset'): {exc}") from exc
    layout = str(data["observation_layout"])
    if agent is None and layout == "driver" and not getattr(args, "observation_given", True):
        args.observation = "driver"  # the default for a dataset of the driver layout
    actor = layout_of(agent.config.obs_scale) if agent is not None else \
        observation_layout(args.observation)
    if actor != layout:
        what = f"--init {args.init}" if agent is not None else \
            f"--observation {args.observation}"
        print(f"tv train: {what} reads the {actor} observation layout, the dataset "
              f"{args.offline} holds the {layout} layout (tv bag dataset --observation-layout)",
              file=sys.stderr)
        return 2
    res = train_offline(data, args.updates, _config(args), args.seed, agent=agent)
    meta = {
        "git_revision": git_revision(), "seed": args.seed, "mode": "offline",
        "dataset": str(args.offline), "observation_layout": layout,
        "transitions": res.transitions, "updates": res.updates,
        "init": str(args.init) if args.init is not None else None,
        "td_loss_before": res.td_loss_before, "td_loss_after": res.td_loss_after,
        "threads": args.threads, "wall_s": res.wall_s, "interrupted": res.interrupted,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    save_checkpoint(args.out / "checkpoint.pt", res.agent, meta)
    save_actor(args.out / "policy.pt", res.agent, meta)
    write_json(args.out / "config.json",
               {"ddpg": dataclasses.asdict(res.agent.config), **meta})
    print(f"offline: {res.transitions} transitions, {res.updates} updates in {res.wall_s:.1f} s; "
          f"critic TD loss {res.td_loss_before:.6g} → {res.td_loss_after:.6g} → {args.out}")
    if res.interrupted:
        print("tv train: interrupted; saved the agent so far", file=sys.stderr)
        return 130
    return 0
