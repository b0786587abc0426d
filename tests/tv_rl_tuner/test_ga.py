"""GA baseline (SPEC §5): cost, improvement on a small budget, determinism, CLI output."""

import argparse
import json

import numpy as np
import pytest

from tv_bringup.commands import ga as ga_cli
from tv_rl_tuner.baselines.ga import (
    TERMINATION_PENALTY,
    Condition,
    EpisodeCost,
    GAConfig,
    draw_conditions,
    run_ga,
)
from tv_rl_tuner.env.environment import TorqueVectoringEnv

SMALL = dict(
    generations=4, population=6, parents_mating=4, keep_elitism=1, conditions=1, parallel=False
)


def test_conditions_seeded_and_in_training_ranges():
    a, b, c = draw_conditions(8, 0), draw_conditions(8, 0), draw_conditions(8, 1)
    assert a == b and a != c
    assert all(0.4 <= x.mu <= 0.6 and 80 <= x.v0_kmh <= 130 and x.scenario == "paper" for x in a)


def test_episode_cost_equals_env_period_costs():
    w = np.array([250.0, 700.0, 90.0, 400.0])
    cond = Condition(0.47, 104.0)
    env = TorqueVectoringEnv(objective="paper")
    env.reset(options={"mu": cond.mu, "v0_kmh": cond.v0_kmh})
    total, done = 0.0, False
    while not done:
        _, _, term, trunc, info = env.step(w)
        total += info["cost"]
        done = term or trunc
    assert not term
    cost = EpisodeCost([cond], objective="paper").costs(w[None, :])
    assert cost.shape == (1, 1)
    assert cost[0, 0] == pytest.approx(total, rel=1e-12)


def test_termination_is_penalised_and_shapes():
    conds = [Condition(0.6, 90.0), Condition(0.3, 150.0)]  # the second one terminates
    ec = EpisodeCost(conds, termination_penalty=TERMINATION_PENALTY, objective="paper")
    c = ec.costs(np.array([[100.0] * 4, [900.0] * 4, [50.0] * 4]))
    assert c.shape == (3, 2)
    assert np.all(c[:, 0] < 1e8) and np.all(c[:, 1] > TERMINATION_PENALTY)
    np.testing.assert_allclose(ec.mean_cost(np.array([[100.0] * 4])), c[:1].mean(axis=1))


def test_ga_improves_on_initial_population_and_is_deterministic():
    cfg = GAConfig(seed=3, objective="paper", **SMALL)
    r1 = run_ga(cfg)
    r2 = run_ga(cfg)
    cost = EpisodeCost(r1.conditions, objective="paper")
    initial = cost.mean_cost(np.array(r1.initial_population))
    assert len(r1.initial_population) == 6
    assert r1.initial_best_cost == pytest.approx(initial.min(), rel=1e-12)
    assert r1.best_cost < initial.min()  # strictly better than the best initial solution
    assert r1.best_cost == pytest.approx(cost.mean_cost(np.array([r1.best_w_df]))[0], rel=1e-12)
    assert len(r1.history) == cfg.generations + 1
    assert all(b <= a for a, b in zip(r1.history, r1.history[1:], strict=False))  # elitism
    assert all(40.0 <= w <= 1000.0 for w in r1.best_w_df)
    assert r1.best_w_df == r2.best_w_df and r1.history == r2.history
    r3 = run_ga(GAConfig(seed=4, objective="paper", **SMALL))
    assert r3.best_w_df != r1.best_w_df


def test_relative_ga_starts_from_the_manual_weights_and_never_ends_worse():
    """With the relative objective the manual W_df is in the initial population (the paper's GA
    is left as it was), so the result is never worse than manual on the GA's own conditions."""
    r = run_ga(GAConfig(seed=3, objective="relative", **SMALL))
    assert r.initial_population[0] == [100.0, 100.0, 100.0, 100.0]
    assert r.best_cost <= r.manual_cost
    assert r.initial_best_cost <= r.manual_cost
    paper = run_ga(GAConfig(seed=3, objective="paper", **SMALL))
    assert [100.0] * 4 not in paper.initial_population


def test_ga_config_rejects_bad_settings():
    with pytest.raises(ValueError):
        GAConfig(population=4, parents_mating=5)
    with pytest.raises(ValueError):
        GAConfig(generations=0)


def test_ga_cli_writes_result_json(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    ga_cli.add_arguments(parser)
    out = tmp_path / "ga.json"
    args = parser.parse_args(
        [
            "--seed",
            "1",
            "--out",
            str(out),
            "--generations",
            "2",
            "--population",
            "4",
            "--conditions",
            "1",
            "--quiet",
            "--serial",
        ]
    )
    assert ga_cli.main(args) == 0
    data = json.loads(out.read_text())
    for key in (
        "best_w_df",
        "best_cost",
        "manual_cost",
        "library",
        "settings",
        "conditions",
        "history_best_cost",
        "seed",
        "wall_time_s",
    ):
        assert key in data
    assert data["library"]["name"] == "pygad" and data["library"]["version"]
    assert data["settings"]["population"] == 4 and data["settings"]["generations"] == 2
    assert len(data["history_best_cost"]) == 3 and data["seed"] == 1
    assert len(data["best_w_df"]) == 4 and len(data["conditions"]) == 1
    assert "best W_df" in capsys.readouterr().out
