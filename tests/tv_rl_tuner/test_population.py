"""``tv train --population K``: member seeds, the choice by the selection scores, and the run's
files: the kept member is a plain run of its seed, tensor for tensor, in processes or in turn."""

import json
import math
import shutil
import sys
from pathlib import Path

import pytest
import torch

from tv_bringup.cli import main as tv_main
from tv_rl_tuner.rl.checkpoint import load_actor
from tv_rl_tuner.training.population import (
    POPULATION_FILE,
    choose_member,
    chosen_score,
    default_population,
    member_seeds,
)
from tv_rl_tuner.training.selection import Score

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
import population_study  # noqa: E402  (a script module: importable once scripts/ is on the path)

#: a tiny training with a checkpoint selection (two candidates, four conditions)
TINY = ["--episodes", "3", "--quiet", "--duration", "1.5", "--select-every", "1",
        "--select-from", "2", "--select-conditions", "4"]


def test_member_seeds_extend_the_plain_seeds():
    assert member_seeds(0, 1) == [0] and member_seeds(7, 1) == [7]
    assert member_seeds(0, 2) == [0, 1] and member_seeds(3, 2) == [6, 7]
    assert member_seeds(2, 3) == [6, 7, 8]
    # the runs of seeds 0…S-1 together use every member seed once
    assert sorted(s for r in range(5) for s in member_seeds(r, 2)) == list(range(10))
    with pytest.raises(ValueError):
        member_seeds(0, 0)
    with pytest.raises(ValueError):
        member_seeds(-1, 2)


def test_choose_member_by_wins_then_ratio_then_index():
    s = [Score(650, 30, 0.90, 40), Score(250, 32, 0.99, 40, actor="target"),
         Score(400, 32, 0.95, 40)]
    assert choose_member(s) == 2  # most wins, then the lower mean ratio
    # the episode and the actor of the candidates do not break a tie: the lower index does
    tie = [Score(250, 32, 0.95, 40), Score(650, 32, 0.95, 40, actor="target")]
    assert choose_member(tie) == 0 and choose_member(tie[::-1]) == 0
    # bounded_worst: a member within the worst-ratio bound first
    bw = [Score(300, 35, 0.9, 40, worst_ex_ratio=9.0), Score(300, 20, 0.9, 40, worst_ex_ratio=1.0)]
    assert choose_member(bw, "wins") == 0 and choose_member(bw, "bounded_worst") == 1
    with pytest.raises(ValueError, match="different numbers"):
        choose_member([Score(1, 3, 0.9, 20), Score(1, 3, 0.9, 40)])
    with pytest.raises(ValueError, match="at least one"):
        choose_member([])
    with pytest.raises(ValueError, match="selection key"):
        choose_member(s, "median")


def test_chosen_score_reads_the_chosen_candidate():
    config = {"selection": {"chosen_episode": 300, "chosen_actor": "target", "candidates": [
        {"episode": 300, "actor": "online", "wins": 5, "n": 20, "mean_ex_ratio": 0.9,
         "worst_ex_ratio": 1.1},
        {"episode": 300, "actor": "target", "wins": 7, "n": 20, "mean_ex_ratio": 0.8,
         "worst_ex_ratio": 1.0}]}}
    assert chosen_score(config) == Score(300, 7, 0.8, 20, 1.0, "target")
    score = Score(450, 9, 0.85, 40, 1.2, "target")
    assert Score.from_dict(score.as_dict()) == score  # the round trip of config.json's rows
    old = Score.from_dict({"episode": 250, "wins": 3, "n": 20, "mean_ex_ratio": 0.9})
    assert old.actor == "online" and math.isnan(old.worst_ex_ratio)  # rows of older runs
    with pytest.raises(ValueError, match="no checkpoint selection"):
        chosen_score({"selection": None})
    config["selection"]["chosen_episode"] = 350
    with pytest.raises(ValueError, match="not among"):
        chosen_score(config)


def test_default_population_per_preset():
    assert default_population("paper") == 1 and default_population("paper", "paper") == 1
    assert default_population("relative", "paper") == 2  # the session-23 study's
    assert default_population("relative", "envelope") == 1
    assert default_population("relative", "a/preset.yaml") == 1


def test_tv_train_paper_preset_trains_two_members_where_it_selects(tmp_path, capsys):
    out, plain = tmp_path / "default", tmp_path / "no-selection"
    assert tv_main(["train", *TINY, "--controller-params", "paper", "--seed", "0",
                    "--population-workers", "1", "--out", str(out)]) == 0
    record = json.loads((out / POPULATION_FILE).read_text())
    assert record["size"] == 2 and record["seeds"] == [0, 1]
    # without a checkpoint selection there is nothing to choose by: one learner, as asked
    assert tv_main(["train", "--episodes", "2", "--quiet", "--duration", "1.5",
                    "--controller-params", "paper", "--select-every", "0",
                    "--out", str(plain)]) == 0
    assert not (plain / POPULATION_FILE).exists() and not (plain / "member-0").exists()
    assert "population" not in json.loads((plain / "config.json").read_text())
    capsys.readouterr()
    assert tv_main(["train", "--episodes", "2", "--quiet", "--controller-params", "paper",
                    "--select-every", "0", "--population", "2",
                    "--out", str(tmp_path / "refused")]) == 2
    assert "needs the checkpoint selection" in capsys.readouterr().err


def _state(path):
    return load_actor(path).actor.state_dict()


def _equal(a, b):
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_tv_train_population_keeps_the_best_member_a_plain_run(tmp_path, capsys):
    par, seq = tmp_path / "par", tmp_path / "seq"
    assert tv_main(["train", *TINY, "--seed", "1", "--population", "2",
                    "--population-workers", "2", "--out", str(par)]) == 0
    assert tv_main(["train", *TINY, "--seed", "1", "--population", "2",
                    "--population-workers", "1", "--out", str(seq)]) == 0
    record = json.loads((par / POPULATION_FILE).read_text())
    assert record["seeds"] == [2, 3] and record["size"] == 2 and record["workers"] == 2
    # the choice, recomputed from the members' own config.json
    keys = []
    for j in range(2):
        sel = json.loads((par / f"member-{j}" / "config.json").read_text())["selection"]
        c = next(c for c in sel["candidates"] if c["episode"] == sel["chosen_episode"]
                 and c["actor"] == sel["chosen_actor"])
        keys.append((c["wins"], -c["mean_ex_ratio"], -j))
        assert math.isclose(record["members"][j]["score"]["mean_ex_ratio"], c["mean_ex_ratio"])
    best = max(range(2), key=lambda j: keys[j])
    assert record["chosen"] == best and record["chosen_seed"] == 2 + best
    # OUT holds the kept member's files; its config.json records the population
    assert _equal(_state(par / "policy.pt"), _state(par / f"member-{best}" / "policy.pt"))
    config = json.loads((par / "config.json").read_text())
    assert config["seed"] == 2 + best and config["population"]["chosen"] == best
    assert (par / "returns.csv").read_text() == \
        (par / f"member-{best}" / "returns.csv").read_text()
    # each member is the plain run of its seed, whether trained in processes or in turn
    for j in range(2):
        plain = tmp_path / f"plain-{j}"
        assert tv_main(["train", *TINY, "--seed", str(2 + j), "--out", str(plain)]) == 0
        for d in (par, seq):
            assert _equal(_state(d / f"member-{j}" / "policy.pt"), _state(plain / "policy.pt"))
    assert _equal(_state(seq / "policy.pt"), _state(par / "policy.pt"))
    # scripts/population_study.py makes the same choice from a sweep of the plain seeds
    sweep = tmp_path / "sweep"
    for j in range(2):
        shutil.copytree(tmp_path / f"plain-{j}", sweep / f"seed-{2 + j}")
    assert population_study.main([str(sweep), "--size", "2", "--out", str(tmp_path / "pop")]) == 0
    assembled = json.loads((tmp_path / "pop" / "seed-1" / POPULATION_FILE).read_text())
    assert assembled["chosen"] == best and assembled["seeds"] == [2, 3]
    assert _equal(_state(tmp_path / "pop" / "seed-1" / "policy.pt"), _state(par / "policy.pt"))
    assert not (tmp_path / "pop" / "seed-0").exists()  # seeds 0 and 1 are not in the sweep
    err = capsys.readouterr().err
    assert f"member {best} (seed {2 + best}) kept" in err


def test_tv_train_population_refusals(tmp_path, capsys):
    out = tmp_path / "p"
    assert tv_main(["train", "--episodes", "2", "--quiet", "--objective", "paper",
                    "--population", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs the checkpoint selection" in err[0]
    assert not (out / "member-0").exists()
    data = tmp_path / "missing.npz"
    data.write_bytes(b"")
    assert tv_main(["train", "--offline", str(data), "--population", "2",
                    "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == "tv train: --population applies to online training only"
    assert not (tmp_path / "o" / "member-0").exists()
