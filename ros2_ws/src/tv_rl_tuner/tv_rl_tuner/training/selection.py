"""Checkpoint selection inside ``tv train`` (beyond the paper): the greedy actor of a few
episodes of the run is scored against the manual W_df on conditions held out from training, and
the best of them becomes the run's ``policy.pt``.

A DDPG run does not end at its best policy: over 650 episodes its greedy actor wins a varying
share of conditions from one snapshot to the next (docs/results.md, "Checkpoint selection").
`CheckpointSelector` scores the actor at the *candidate* episodes (`candidates`: from ``start``
every ``every`` episodes, and the last) on the **selection conditions** — 20 draws from the
training distribution (μ from another range with ``tv train --select-mu-range``; the paper
preset's default since session 19, `STUDY_SELECT_MU_RANGE`) with their own seed
(`SELECTION_SEED`), disjoint from the validation
conditions that choose learner settings and shipped policies and from the test table — and
keeps the best by the rule used throughout: the most wins without a trade (max |e_x|, max |β|
and RMS e_y each ≤ manual, no termination: `evaluate.beats_manual`), then the lowest mean max
|e_x| ratio to manual, then the later episode. The candidates are the online actor of those
episodes (the default), the target actor (``actors="target"``: DDPG's Polyak average of the
online actor, τ = 1e-3 per update at 30 updates per episode, a time constant of ~33 episodes)
or both (``"both"``; `SELECTION_ACTORS`, ``tv train --select-actor``; beyond the paper). The
actor runs on the training loop's vehicle and controller, alone (no guard; no shield unless
``shielded``: then behind the sideslip shield, as it is deployed with the envelope preset —
`tv train --select-shield`).

Cost: 20 greedy episodes per candidate plus 20 manual ones once — ~0.6 s per candidate alone
(2.9 s for the five of ``tv bench train``, the paper preset), ~1.3 s behind the shield: ~12 s for
the nine candidates of the envelope preset's default; nothing is evaluated before ``start``.
`train` scores each candidate in a worker thread (`CheckpointSelector.offer_in_background`)
while the training goes on, so a run waits only for the last one (``tv train``'s envelope
default: 45–46 s in all instead of 55–57 s, docs/design.md). Scoring both actors doubles the
scorings (the paper preset's default since session 22: 43.1 s of training against 42.5 s,
docs/results.md). An interrupted run keeps the best candidate scored so far (the final actor
if there is none).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tv_controller.closed_loop import ClosedLoop
from tv_rl_tuner.env.environment import MU_RANGE, V0_KMH_RANGE, low_mu_band
from tv_rl_tuner.evaluation.evaluate import EvalCondition, run_tuner, versus_manual
from tv_rl_tuner.training.returns import evaluation_conditions
from tv_rl_tuner.tuners import ManualTuner, PolicyTuner

#: seed of the selection conditions (validation: 12 345 and 54 321; low-μ validation: 777)
SELECTION_SEED = 2468
#: number of selection conditions
SELECTION_N = 20
#: seed of the optional low-μ selection conditions (`low_mu_selection_conditions`)
LOW_MU_SELECTION_SEED = 2469
#: the candidate keys (`selection_key`): ``wins`` (today's) and ``bounded_worst``
SELECTION_KEYS = ("wins", "bounded_worst")
#: which actors of a candidate episode are scored (`CheckpointSelector.sources`)
SELECTION_ACTORS = ("online", "target", "both")
#: ``bounded_worst``'s bound on a candidate's worst max |e_x| ratio to manual: the target (≤ manual)
WORST_RATIO_BOUND = 1.0


def _same_flush_denormal(flush: bool) -> None:
    """Worker-thread initialiser: flush-to-zero as the learner set it (the MXCSR is per thread;
    a new thread inherits its creator's, this makes it explicit)."""
    if flush:
        import torch

        torch.set_flush_denormal(True)


def selection_conditions(mu_range: tuple[float, float] = MU_RANGE,
                         v0_kmh_range: tuple[float, float] = V0_KMH_RANGE,
                         n: int = SELECTION_N) -> list[EvalCondition]:
    """The ``n`` (`SELECTION_N`) selection conditions, drawn by `SELECTION_SEED` from the run's
    training distribution (paper manoeuvre)."""
    pairs = evaluation_conditions(n, SELECTION_SEED, tuple(mu_range), tuple(v0_kmh_range))
    return [EvalCondition(mu, v0) for mu, v0 in pairs]


def low_mu_selection_conditions(mu_range: tuple[float, float] = MU_RANGE,
                                v0_kmh_range: tuple[float, float] = V0_KMH_RANGE,
                                n: int = SELECTION_N) -> list[EvalCondition]:
    """``n`` further selection conditions from the low-μ end of the training distribution: μ ~
    U[μ_lo, μ_lo + `LOW_MU_BAND`] (`low_mu_band`), v0 over the run's range, seed
    `LOW_MU_SELECTION_SEED` (disjoint draws from the low-μ validation set's seed 777)."""
    pairs = evaluation_conditions(n, LOW_MU_SELECTION_SEED, low_mu_band(mu_range),
                                  tuple(v0_kmh_range))
    return [EvalCondition(mu, v0) for mu, v0 in pairs]


def candidates(episodes: int, every: int, start: int) -> list[int]:
    """The candidate episodes of a run of ``episodes`` episodes: ``start``, ``start + every``, …
    and the last episode (if it is ≥ ``start``); none if ``every`` is 0."""
    if every < 0 or start < 1:
        raise ValueError(f"selection: every must be >= 0 and start >= 1, got {every}, {start}")
    if every == 0 or episodes < start:
        return []
    return sorted({*range(start, episodes + 1, every), episodes})


@dataclass(frozen=True)
class Score:
    """A candidate's result on the selection conditions."""

    episode: int
    wins: int
    mean_ex_ratio: float
    n: int
    #: the largest max |e_x| ratio to manual over the conditions (nan: not recorded)
    worst_ex_ratio: float = float("nan")
    #: which actor of the episode: ``online`` or ``target`` (`SELECTION_ACTORS`)
    actor: str = "online"

    @property
    def key(self) -> tuple[int, float, int, bool]:
        """Larger is better: wins, then the lower mean ratio, then the later episode, then the
        online actor before the target actor of the same episode."""
        return (self.wins, -self.mean_ex_ratio, self.episode, self.actor == "online")

    def as_dict(self) -> dict[str, Any]:
        return {"episode": self.episode, "actor": self.actor, "wins": self.wins, "n": self.n,
                "mean_ex_ratio": self.mean_ex_ratio, "worst_ex_ratio": self.worst_ex_ratio}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Score:
        """The inverse of `as_dict` (config.json's ``selection.candidates`` rows; files written
        before the actor or the worst ratio were recorded give ``online`` and nan)."""
        return cls(episode=int(d["episode"]), wins=int(d["wins"]),
                   mean_ex_ratio=float(d["mean_ex_ratio"]), n=int(d["n"]),
                   worst_ex_ratio=float(d.get("worst_ex_ratio", float("nan"))),
                   actor=str(d.get("actor", "online")))


def check_key(key: str) -> None:
    """ValueError unless ``key`` is one of `SELECTION_KEYS`."""
    if key not in SELECTION_KEYS:
        raise ValueError(f"selection key must be one of {', '.join(SELECTION_KEYS)}, "
                         f"got {key!r}")


def check_actors(actors: str) -> None:
    """ValueError unless ``actors`` is one of `SELECTION_ACTORS`."""
    if actors not in SELECTION_ACTORS:
        raise ValueError(f"selection actors must be one of {', '.join(SELECTION_ACTORS)}, "
                         f"got {actors!r}")


def selection_key(score: Score, key: str = "wins") -> tuple[Any, ...]:
    """Larger is better. ``wins``: `Score.key`. ``bounded_worst``: the candidates whose worst
    max |e_x| ratio is within `WORST_RATIO_BOUND` first, then `Score.key`."""
    check_key(key)
    if key == "wins":
        return score.key
    return (bool(score.worst_ex_ratio <= WORST_RATIO_BOUND), *score.key)


@dataclass
class CheckpointSelector:
    """Scores a run's greedy actor at its candidate episodes and keeps the best one.

    loop: the closed loop to evaluate on (the training environment's vehicle, controller and
    simulator settings; reset by every run; with its sideslip shield on if the actor is to be
    scored behind it); conditions: the selection conditions; every, start: the candidate
    schedule (`candidates`); keep_all: also keep every candidate's actor (``candidate_states``,
    by (episode, actor): ``tv train --keep-candidates``, for selection studies without
    retraining); key: how candidates are ranked (`selection_key`); actors: which actors of a
    candidate episode are scored (`SELECTION_ACTORS`).
    """

    loop: ClosedLoop
    conditions: list[EvalCondition]
    every: int
    start: int
    keep_all: bool = False
    key: str = "wins"
    actors: str = "online"
    scores: list[Score] = field(default_factory=list)
    best_actor_state: dict[str, Any] | None = field(default=None, repr=False)
    candidate_states: dict[tuple[int, str], dict[str, Any]] = field(default_factory=dict,
                                                                     repr=False)
    _manual: list[Any] | None = field(default=None, repr=False)
    _worker: ThreadPoolExecutor | None = field(default=None, repr=False)
    _pending: list[Future[Score]] = field(default_factory=list, repr=False)

    def __post_init__(self) -> None:
        candidates(1, self.every, self.start)  # an invalid schedule fails before training
        check_key(self.key)  # and so does an unknown key
        check_actors(self.actors)

    @property
    def sources(self) -> tuple[str, ...]:
        """The actors scored at each candidate episode, in order: ``online`` and/or ``target``."""
        return ("online", "target") if self.actors == "both" else (self.actors,)

    @property
    def best(self) -> Score | None:
        return max(self.scores, key=self.rank) if self.scores else None

    def rank(self, score: Score) -> tuple[Any, ...]:
        """``score``'s sort key under this selector's ``key`` (larger is better)."""
        return selection_key(score, self.key)

    def wants(self, episode: int, episodes: int) -> bool:
        """Whether ``episode`` of a run of ``episodes`` is a candidate."""
        return episode in candidates(episodes, self.every, self.start)

    def score(self, actor: Any, obs_scaling: tuple[Any, Any],
              action_scaling: tuple[float, float], episode: int = 0,
              source: str = "online") -> Score:
        """The greedy ``actor`` against the manual W_df on the selection conditions."""
        if self._manual is None:
            manual = ManualTuner(self.loop.controller_params.w_df_manual)
            self._manual = [run_tuner(self.loop, manual, c)[1] for c in self.conditions]
        rows = versus_manual(self.loop, PolicyTuner(actor, obs_scaling, action_scaling),
                             self.conditions, self._manual)
        ratios = [r["ex_ratio"] for r in rows]
        return Score(episode, sum(r["win"] for r in rows), float(np.mean(ratios)), len(rows),
                     float(max(ratios)), source)

    def offer(self, episode: int, agent: Any, source: str = "online") -> Score:
        """Score the agent's greedy actor ``source`` (``online``: ``agent.actor``; ``target``:
        ``agent.actor_target``) at ``episode``; keep a copy of it if it is the best."""
        actor = _copy_of(agent, source)  # the agent's own actor is left as it is
        return self._score_and_keep(episode, actor, agent.config, source)

    def offer_in_background(self, episode: int, agent: Any,
                            source: str = "online") -> Future[Score]:
        """`offer`, scored in a worker thread while the caller trains on: the actor is copied
        now, the candidates are scored one at a time in the order offered, with the caller's
        flush-to-zero setting, so the scores and the kept actors are `offer`'s. The kernels
        release the GIL, so the scoring takes the second core. Call `wait` before reading
        `scores`, `best` or the kept actors."""
        actor = _copy_of(agent, source)
        if self._worker is None:
            self._worker = ThreadPoolExecutor(
                1, thread_name_prefix="tv-selection", initializer=_same_flush_denormal,
                initargs=(bool(agent.config.flush_denormal),))
        future = self._worker.submit(self._score_and_keep, episode, actor, agent.config, source)
        self._pending.append(future)
        return future

    def wait(self, drop_queued: bool = False) -> None:
        """Finish the background scorings (a scoring's error is raised here) and stop the
        worker thread. ``drop_queued`` (a run interrupted with Ctrl-C): the candidates not yet
        started are dropped, the one being scored is finished; so is everything after a Ctrl-C
        while waiting."""
        pending, self._pending = self._pending, []
        worker, self._worker = self._worker, None
        if drop_queued:
            pending = [future for future in pending if not future.cancel()]
        try:
            for future in pending:
                future.result()
        except BaseException:
            if worker is not None:
                worker.shutdown(wait=False, cancel_futures=True)
            raise
        if worker is not None:
            worker.shutdown(wait=True)

    def _score_and_keep(self, episode: int, actor: Any, c: Any, source: str = "online") -> Score:
        """Score ``actor`` (a private copy) with ``c``'s scalings; keep it if it is the best."""
        s = self.score(actor, (c.obs_scale, c.obs_offset), (c.action_low, c.action_high),
                       episode, source)
        best = self.best
        self.scores.append(s)
        if best is None or self.rank(s) > self.rank(best):
            self.best_actor_state = actor.state_dict()  # of the private copy
        if self.keep_all:
            self.candidate_states[(episode, source)] = actor.state_dict()
        return s

    def describe(self) -> dict[str, Any]:
        """What config.json records of the selection."""
        best = self.best
        return {"every": self.every, "start": self.start, "conditions_seed": SELECTION_SEED,
                "key": self.key, "actors": self.actors, "low_mu_seed": LOW_MU_SELECTION_SEED,
                "shielded": self.loop.sideslip_shield is not None,
                "conditions": [{"mu": c.mu, "v0_kmh": c.v0_kmh} for c in self.conditions],
                "candidates": [s.as_dict() for s in self.scores],
                "chosen_episode": best.episode if best is not None else None,
                "chosen_actor": best.actor if best is not None else None}


def _copy_of(agent: Any, source: str) -> Any:
    """A private copy of ``agent``'s online (``agent.actor``) or target actor."""
    if source not in ("online", "target"):
        raise ValueError(f"selection: source must be online or target, got {source!r}")
    return copy.deepcopy(agent.actor if source == "online" else agent.actor_target)


#: ``tv train``'s candidate schedule for the objectives beyond the paper's, chosen by the seed
#: study on validation conditions (docs/results.md, "Checkpoint selection"): episodes 250, 350,
#: 450, 550 and 650 of the 650 …
STUDY_SELECT_EVERY = 100
STUDY_SELECT_FROM = 250
#: … and per controller preset where a later study chose otherwise: every 50 (250, 300, …, 650)
#: for ``envelope`` (session 11, "Adopted: nine candidates instead of five") and ``paper``
#: (session 15, docs/study/selection_every50_paper_rule.txt: 30 seeds, median 42.5 against 39 of
#: the 80 validation wins); other presets were not studied and keep every 100
STUDY_SELECT_EVERY_PRESET: dict[str, int] = {"envelope": 50, "paper": 50}


#: The actors scored at each candidate episode per controller preset, where a study chose other
#: than the online actor (session 22, docs/study/select_actor_paper_rule.txt; docs/results.md,
#: "Adopted (session 22): the target actor as a candidate too"): with ``paper`` both actors over
#: 20 seeds 73.5 [47 … 80] of the four validation sets' 80 wins and a median worst max |e_x|
#: ratio of 1.160, against 73 [47 … 80] and 1.248 with the online actor alone (paired 5 more, 2
#: fewer, 13 the same) and 69 [44 … 80] with the target actor alone. Other presets: online.
STUDY_SELECT_ACTOR: dict[str, str] = {"paper": "both"}


def default_select_actor(objective: str, preset: str | None = None) -> str:
    """``tv train --select-actor``'s default for ``objective`` and controller ``preset`` (a
    name): ``online`` for the ``paper`` objective (no selection) and presets not studied, else
    `STUDY_SELECT_ACTOR`'s."""
    return "online" if objective == "paper" else STUDY_SELECT_ACTOR.get(str(preset), "online")


#: The number of selection conditions per controller preset, where a study chose other than
#: `SELECTION_N` (session 22, docs/study/select_conditions_paper_rule.txt): with ``paper`` 40,
#: over 20 seeds 73.5 [47 … 80] of the four validation sets' 80 wins, as with 20, and a median
#: worst max |e_x| ratio of 1.126 against 1.160 (4 of the 20 runs chose another candidate: 2
#: gained, 2 lost). Other presets: `SELECTION_N`.
STUDY_SELECT_CONDITIONS: dict[str, int] = {"paper": 40}


def default_select_conditions(objective: str, preset: str | None = None) -> int:
    """``tv train --select-conditions``'s default for ``objective`` and controller ``preset``
    (a name): `SELECTION_N` for the ``paper`` objective and presets not studied, else
    `STUDY_SELECT_CONDITIONS`'s."""
    if objective == "paper":
        return SELECTION_N
    return STUDY_SELECT_CONDITIONS.get(str(preset), SELECTION_N)


def default_select_every(objective: str, preset: str | None = None) -> int:
    """``tv train --select-every``'s default for ``objective`` and controller ``preset`` (a
    name): 0 (off: the final actor, the paper's) for the ``paper`` objective, else
    `STUDY_SELECT_EVERY_PRESET`'s or `STUDY_SELECT_EVERY`."""
    if objective == "paper":
        return 0
    return STUDY_SELECT_EVERY_PRESET.get(str(preset), STUDY_SELECT_EVERY)


#: The μ range the selection conditions are drawn from, per controller preset, where a study chose
#: other than the training distribution (session 19, docs/study/selection_range_paper_rule.txt;
#: re-selection of 20 runs' kept candidates): with ``paper`` and its training range μ U[0.4, 0.6]
#: the 20 conditions come from μ U[0.4, 0.7], the test table's μ range: median 64.5 [21 … 80] of
#: the four validation sets' 80 wins and a median worst max |e_x| ratio of 1.011, against 64.5
#: [18 … 80] and 1.129 when drawn from the training range.
STUDY_SELECT_MU_RANGE: dict[str, tuple[float, float]] = {"paper": (0.4, 0.7)}


def default_select_mu_range(preset: str | None,
                            training_mu_range: tuple[float, float]) -> tuple[float, float]:
    """``tv train --select-mu-range``'s default: `STUDY_SELECT_MU_RANGE`'s for ``preset`` when
    the run trains on the paper's μ range (what the study measured), else the training range."""
    study = STUDY_SELECT_MU_RANGE.get(str(preset))
    training = (float(training_mu_range[0]), float(training_mu_range[1]))
    return study if study is not None and training == tuple(MU_RANGE) else training


def make_selector(env: Any, every: int, start: int = STUDY_SELECT_FROM,
                  shielded: bool = False, keep_all: bool = False, key: str = "wins",
                  low_mu: int = 0,
                  mu_range: tuple[float, float] | None = None,
                  actors: str = "online", n: int = SELECTION_N) -> CheckpointSelector | None:
    """The selector of a run on training environment ``env`` (its vehicle, controller,
    simulator settings and training distribution), scoring behind the sideslip shield if
    ``shielded``, keeping every candidate if ``keep_all``, ranking by ``key``
    (`selection_key`) on ``n`` (`SELECTION_N`) selection conditions — μ from ``mu_range`` (None:
    the training range), v0 from the training range — and ``low_mu`` more from the training
    range's low-μ end (`low_mu_selection_conditions`), scoring ``actors`` (`SELECTION_ACTORS`)
    of each candidate episode; None if ``every`` is 0."""
    check_key(key)
    check_actors(actors)
    if n < 1:
        raise ValueError(f"selection: n must be >= 1, got {n}")
    if low_mu < 0:
        raise ValueError(f"selection: low_mu must be >= 0, got {low_mu}")
    if mu_range is not None and not 0.0 < mu_range[0] < mu_range[1]:
        raise ValueError(f"selection: mu_range must be 0 < LO < HI, got {mu_range}")
    if every == 0:
        candidates(1, every, start)  # checks the schedule
        return None
    loop = ClosedLoop(env.loop.vehicle_params, env.controller_params, env.sim_config)
    loop.set_sideslip_shield(shielded)
    conditions = selection_conditions(env.mu_range if mu_range is None else tuple(mu_range),
                                      env.v0_kmh_range, n)
    if low_mu:
        conditions += low_mu_selection_conditions(env.mu_range, env.v0_kmh_range, low_mu)
    return CheckpointSelector(loop, conditions, every, start, keep_all, key, actors)
