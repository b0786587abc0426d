"""A population of independent DDPG learners, one of which is kept (``tv train --population K``).

Beyond the paper. A run of K members trains K learners that differ only in their seed, each with
its own checkpoint selection on the same selection conditions (`selection.selection_conditions`:
fixed seeds, the same for every training seed), and keeps the member whose chosen candidate
scores best there. Nothing of the validation sets or the test table enters the choice.

* Member seeds (`member_seeds`): member j of run seed s trains with seed ``s·K + j``, so member j
  is the plain run ``tv train --seed s·K+j`` tensor for tensor, and K = 1 is today's run.
* The choice (`choose_member`): each member's chosen `Score` under the run's selection key
  (`selection.selection_key`: wins, then the lower mean max |e_x| ratio); ties go to the lower
  member index.

Why (docs/results.md, "Adopted (session 23): a population of two learners"): over seeds, the
score of a run's chosen candidate on the selection conditions predicts its wins on the
validation sets, while the spread over seeds is what made the median seed miss.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from tv_rl_tuner.training.selection import Score, check_key, selection_key

#: ``tv train``'s population size per controller preset for the objectives beyond the paper's
#: (`default_population`), from the session-23 seed study (docs/results.md, "Adopted (session
#: 23): a population of two learners"; rule docs/study/population_paper_rule.txt): with
#: ``paper`` 76 [31 … 80] of the four validation sets' 80 wins over 20 population seeds against
#: 73.5 [47 … 80] for one learner, median worst max |e_x| ratio 1.050 against 1.126. Presets not
#: listed train one learner.
STUDY_POPULATION: dict[str, int] = {"paper": 2}

#: the file of a population run that records its members and the choice
POPULATION_FILE = "population.json"


def member_seeds(seed: int, size: int) -> list[int]:
    """The training seeds of a population of ``size`` members of run seed ``seed``."""
    if size < 1 or seed < 0:
        raise ValueError(f"a population needs size >= 1 and seed >= 0, got {size} and {seed}")
    return [seed * size + j for j in range(size)]


def member_dir(out: str | os.PathLike[str], index: int) -> Path:
    """The output folder of member ``index`` of the run in ``out``."""
    return Path(out) / f"member-{index}"


def chosen_score(config: Mapping[str, Any]) -> Score:
    """The `Score` of the candidate a run chose, from its config.json (``selection``); ValueError
    if the run had no checkpoint selection."""
    sel = config.get("selection")
    if not sel or not sel.get("candidates") or sel.get("chosen_episode") is None:
        raise ValueError("the run has no checkpoint selection to compare members by")
    actor = sel.get("chosen_actor", "online")
    for c in sel["candidates"]:
        if c["episode"] == sel["chosen_episode"] and c.get("actor", "online") == actor:
            return Score.from_dict(c)
    raise ValueError(f"the chosen candidate (episode {sel['chosen_episode']}, {actor} actor) "
                     "is not among the scored ones")


def read_chosen_score(run_dir: str | os.PathLike[str]) -> Score:
    """`chosen_score` of the run in ``run_dir`` (its config.json)."""
    with open(Path(run_dir) / "config.json") as fh:
        return chosen_score(json.load(fh))


def choose_member(scores: Sequence[Score], key: str = "wins") -> int:
    """The index of the best member by ``key`` (`selection.selection_key`); ties: the lower
    index. All scores must come from the same number of selection conditions."""
    check_key(key)
    if not scores:
        raise ValueError("a population needs at least one member")
    if len({s.n for s in scores}) != 1:
        raise ValueError("the members were scored on different numbers of conditions: "
                         f"{[s.n for s in scores]}")
    return max(range(len(scores)), key=lambda j: (selection_key(scores[j], key)[:-2], -j))


def population_record(seed: int, seeds: Sequence[int],
                      dirs: Sequence[str | os.PathLike[str]], key: str = "wins",
                      **extra: Any) -> dict[str, Any]:
    """The choice among the finished members in ``dirs`` (trained with ``seeds``) of run seed
    ``seed`` (`read_chosen_score`, `choose_member` by ``key``), as population.json records it:
    size, seed, seeds, chosen (index), chosen_seed, ``extra``, and per member its index, seed,
    folder and chosen score."""
    scores = [read_chosen_score(d) for d in dirs]
    best = choose_member(scores, key)
    return {"size": len(seeds), "seed": seed, "seeds": list(seeds), "chosen": best,
            "chosen_seed": seeds[best], **extra,
            "members": [{"index": j, "seed": m, "dir": str(d), "score": sc.as_dict()}
                        for j, (m, d, sc) in enumerate(zip(seeds, dirs, scores, strict=True))]}


def default_population(objective: str, preset: str | None = None) -> int:
    """``tv train``'s population size for ``objective`` and controller ``preset``: 1 for the
    paper's objective, else `STUDY_POPULATION`'s (1 where not listed)."""
    return 1 if objective == "paper" else STUDY_POPULATION.get(str(preset), 1)
