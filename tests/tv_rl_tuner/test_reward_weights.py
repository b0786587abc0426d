"""Configurable error weights of the reward / GA cost (beyond the paper, docs/beyond_paper.md).

The weighted reward equals the formula computed independently, the default is bit-identical to
the paper's (10, 5, 5), invalid weights are rejected with clear errors, and ``tv train``,
``tv ga`` and ``tv bag dataset`` use and record the weights.
"""

import argparse
import json
import math

import numpy as np
import pytest

from tv_bag.collector import RunCollector
from tv_bringup.cli import main as tv_main
from tv_bringup.commands import ga as ga_cli
from tv_controller.params import RECOMMENDED_PRESET, load_controller_params
from tv_rl_tuner.baselines.ga import Condition, EpisodeCost, GAConfig
from tv_rl_tuner.env.environment import BatchTorqueVectoringEnv, TorqueVectoringEnv
from tv_rl_tuner.env.reward import (
    ERROR_WEIGHTS,
    batch_reward_terms,
    check_error_weights,
    parse_error_weights,
    period_cost,
    reward,
    reward_terms,
)
from tv_rl_tuner.rl.checkpoint import load_checkpoint, read_extra
from tv_rl_tuner.training.dataset import transitions

CTRL = (10.0, 0.0, 5.0)
BAD_WEIGHTS = [(1.0, 2.0), (1.0, 2.0, 3.0, 4.0), (1.0, -1.0, 0.0), (math.nan, 1.0, 1.0),
               (math.inf, 1.0, 1.0), (0.0, 0.0, 0.0), "abc", None]
BAD_TEXT = ["1,2", "1,2,3,4", "a,b,c", "1,,2", "", "1,-1,0", "nan,1,1", "inf,1,1", "0,0,0"]


def formula(msq, mabs, terminated, w):
    """The reward written out by hand: −0.01 (w_x ē_x² + w_y ē_y² + w_Mz ē_Mz²) + 6 M + N."""
    m = 0 if terminated else 1
    n = 1 if (mabs[0] < 200.0 and mabs[1] < 200.0) else 0
    return -0.01 * (w[0] * msq[0] + w[1] * msq[1] + w[2] * msq[2]) + 6 * m + n


# --- pure functions ----------------------------------------------------------------------------


def test_weighted_reward_equals_independent_formula():
    rng = np.random.default_rng(0)
    for _ in range(50):
        msq = rng.uniform(0, 3e6, size=3)
        mabs = rng.uniform(0, 400, size=3)
        term = bool(rng.integers(2))
        w = tuple(rng.uniform(0, 20, size=3))
        assert reward(msq, mabs, term, w) == pytest.approx(formula(msq, mabs, term, w),
                                                           rel=1e-12, abs=1e-9)
        t = reward_terms(msq, mabs, term, weights=w)
        assert t.cost == pytest.approx(0.01 * float(np.dot(w, msq)), rel=1e-12)
        assert t.reward == pytest.approx(-t.cost + 6 * t.M + t.N, rel=1e-12)
    # (10, 0, 5): e_y does not count at all
    assert period_cost([4.0, 1e9, 2.0], CTRL) == pytest.approx(0.01 * (40.0 + 10.0))
    # vectorised forms use the same weights
    msq = rng.uniform(0, 1e6, size=(5, 3))
    mabs = rng.uniform(0, 400, size=(5, 3))
    term = np.array([False, True, False, False, True])
    active = np.array([True, True, False, True, True])
    np.testing.assert_allclose(period_cost(msq, CTRL), 0.01 * (10 * msq[:, 0] + 5 * msq[:, 2]),
                               rtol=1e-12)
    b = batch_reward_terms(msq, mabs, term, active, weights=CTRL)
    for i in range(5):
        expect = formula(msq[i], mabs[i], term[i], CTRL) if active[i] else 0.0
        assert b["reward"][i] == pytest.approx(expect, rel=1e-12, abs=1e-9)


def test_default_is_the_paper_bit_for_bit():
    assert ERROR_WEIGHTS == (10.0, 5.0, 5.0)
    rng = np.random.default_rng(1)
    msq = rng.uniform(0, 3e6, size=(20, 3))
    mabs = rng.uniform(0, 400, size=(20, 3))
    for i in range(20):
        paper = formula(msq[i], mabs[i], i % 3 == 0, (10, 5, 5))
        r_default = reward(msq[i], mabs[i], i % 3 == 0)
        assert r_default == reward(msq[i], mabs[i], i % 3 == 0, (10, 5, 5))  # exact
        assert r_default == reward(msq[i], mabs[i], i % 3 == 0, [10.0, 5.0, 5.0])
        assert r_default == pytest.approx(paper, rel=1e-12)
    np.testing.assert_array_equal(period_cost(msq), period_cost(msq, (10, 5, 5)))
    assert parse_error_weights(" 10, 5 ,5") == ERROR_WEIGHTS
    assert GAConfig().cost_weights == ERROR_WEIGHTS
    assert TorqueVectoringEnv().reward_weights == ERROR_WEIGHTS


def test_env_rewards_use_the_weights():
    kw = {"duration": 3.0, "objective": "paper"}  # the steering starts at 1 s
    paper, ctrl = TorqueVectoringEnv(**kw), TorqueVectoringEnv(reward_weights=CTRL, **kw)
    explicit = TorqueVectoringEnv(reward_weights=(10, 5, 5), **kw)
    batch = BatchTorqueVectoringEnv(2, reward_weights=CTRL, **kw)
    opts = {"mu": 0.45, "v0_kmh": 110.0}
    for env in (paper, ctrl, explicit):
        env.reset(options=opts)
    batch.reset(options=opts)
    w = np.array([250.0, 700.0, 90.0, 400.0])
    sum_p = sum_c = 0.0
    for _ in range(6):
        _, r_p, *_, info_p = paper.step(w)
        _, r_c, *_, info_c = ctrl.step(w)
        _, r_e, *_ = explicit.step(w)
        _, r_b, *_ = batch.step(np.tile(w, (2, 1)))
        assert r_e == r_p
        np.testing.assert_array_equal(info_p["mean_sq_error"], info_c["mean_sq_error"])
        assert r_c == pytest.approx(
            formula(info_c["mean_sq_error"], info_c["max_abs_error"], False, CTRL), rel=1e-12)
        assert r_p == pytest.approx(
            formula(info_p["mean_sq_error"], info_p["max_abs_error"], False, (10, 5, 5)),
            rel=1e-12)
        assert r_c >= r_p
        np.testing.assert_allclose(r_b, [r_c, r_c], rtol=1e-9)
        sum_p, sum_c = sum_p + r_p, sum_c + r_c
    assert sum_c > sum_p + 1e4  # dropping e_y removes most of the cost


def test_invalid_weights_are_rejected():
    for bad in BAD_WEIGHTS:
        with pytest.raises(ValueError, match="error weights"):
            check_error_weights(bad)
        with pytest.raises(ValueError):
            reward([1.0, 1.0, 1.0], [0.0, 0.0, 0.0], False, bad)
        with pytest.raises(ValueError):
            TorqueVectoringEnv(reward_weights=bad)
        with pytest.raises(ValueError):
            GAConfig(cost_weights=bad)
        with pytest.raises(ValueError):
            EpisodeCost([Condition(0.5, 100.0)], weights=bad)
    for text in BAD_TEXT:
        with pytest.raises(ValueError):
            parse_error_weights(text)


def test_cli_rejects_invalid_weights(tmp_path, capsys):
    assert tv_main(["train", "--out", str(tmp_path / "t"), "--reward-weights", "1,2"]) == 2
    assert "--reward-weights" in capsys.readouterr().err
    assert tv_main(["ga", "--out", str(tmp_path / "g.json"), "--objective", "paper",
                    "--cost-weights", "0,0,0"]) == 2
    assert "not all be zero" in capsys.readouterr().err
    from mcap.writer import Writer

    bag = tmp_path / "x.mcap"
    with open(bag, "wb") as fh:  # a valid, empty recording: only the weights are wrong
        w = Writer(fh)
        w.start()
        w.finish()
    assert tv_main(["bag", "dataset", str(bag), "--out", str(tmp_path / "d.npz"),
                    "--reward-weights", "1,-1,0"]) == 2
    assert ">= 0" in capsys.readouterr().err
    # offline training takes its rewards from the dataset: the option is refused
    np.savez(tmp_path / "d.npz", obs=np.zeros((1, 9)))
    assert tv_main(["train", "--offline", str(tmp_path / "d.npz"), "--out", str(tmp_path / "o"),
                    "--objective", "paper", "--reward-weights", "10,0,5"]) == 2
    assert "tv bag dataset --reward-weights" in capsys.readouterr().err
    # the weights are those of the paper's reward: refused with another objective
    assert tv_main(["train", "--out", str(tmp_path / "r"), "--reward-weights", "10,0,5"]) == 2
    assert "--objective paper" in capsys.readouterr().err


# --- tv train / tv ga / tv bag dataset record the weights ------------------------------------


def test_tv_train_records_reward_weights(tmp_path):
    runs = {}
    for name, extra in (("paper", []), ("ctrl", ["--reward-weights", "10,0,5"])):
        out = tmp_path / name
        assert tv_main(["train", "--episodes", "2", "--seed", "5", "--out", str(out), "--quiet",
                        "--duration", "1.5", "--objective", "paper", *extra]) == 0
        runs[name] = out
    for name, w in (("paper", [10.0, 5.0, 5.0]), ("ctrl", [10.0, 0.0, 5.0])):
        out = runs[name]
        ck = load_checkpoint(out / "checkpoint.pt")
        assert ck.extra["reward_weights"] == w
        assert ck.extra["env"]["reward_weights"] == w
        assert read_extra(out / "policy.pt")["reward_weights"] == w
        assert json.loads((out / "config.json").read_text())["reward_weights"] == w
    # same seed, same conditions and actions at first: the weights change the rewards only
    rp = (runs["paper"] / "returns.csv").read_text().splitlines()[1].split(",")
    rc = (runs["ctrl"] / "returns.csv").read_text().splitlines()[1].split(",")
    assert rp[6:8] == rc[6:8]  # mu, v0_kmh
    assert float(rc[1]) > float(rp[1])


def test_tv_ga_records_and_uses_cost_weights(tmp_path):
    parser = argparse.ArgumentParser()
    ga_cli.add_arguments(parser)
    out = tmp_path / "ga.json"
    args = parser.parse_args(["--seed", "1", "--out", str(out), "--generations", "2",
                              "--population", "4", "--conditions", "1", "--quiet", "--serial",
                              "--objective", "paper", "--cost-weights", "10,0,5"])
    assert ga_cli.main(args) == 0
    data = json.loads(out.read_text())
    assert data["cost_weights"] == [10.0, 0.0, 5.0]
    assert data["settings"]["cost_weights"] == [10.0, 0.0, 5.0]
    assert "0.01 (10 mean(e_x^2) + 0 mean(e_y^2) + 5 mean(e_Mz^2))" in data["cost"]
    conds = [Condition(**c) for c in data["conditions"]]
    assert data["settings"]["controller_params"] == RECOMMENDED_PRESET  # tv ga's default
    ec = EpisodeCost(conds, weights=CTRL, objective="paper",
                     controller_params=load_controller_params(RECOMMENDED_PRESET))
    assert data["best_cost"] == pytest.approx(ec.mean_cost([data["best_w_df"]])[0], rel=1e-12)
    assert data["manual_cost"] == pytest.approx(ec.mean_cost([[100.0] * 4])[0], rel=1e-12)
    # the default records the paper's weights and its cost text
    args = parser.parse_args(["--seed", "1", "--out", str(out), "--generations", "1",
                              "--population", "4", "--conditions", "1", "--quiet", "--serial",
                              "--objective", "paper"])
    assert ga_cli.main(args) == 0
    data = json.loads(out.read_text())
    assert data["cost_weights"] == [10.0, 5.0, 5.0]
    assert "0.01 (10 mean(e_x^2) + 5 mean(e_y^2) + 5 mean(e_Mz^2))" in data["cost"]


def synthetic_run(steps=12, seed=0):
    """A RunCollector filled by hand: `steps` control steps plus the final state."""
    rng = np.random.default_rng(seed)
    run = RunCollector(full=True)
    for k in range(steps + 1):
        x6 = (27.0, 0.1, 0.01 * k, 0.05, float(k), 0.1)
        run.states[k] = (0.01 * k, 0.01, False, x6, (100.0,) * 4, (500.0,) * 4, (800.0,) * 4,
                         0.02, 0.5)
        if k < steps:
            err = tuple(rng.uniform(-400, 400, size=3))
            run.forces[k] = (err, 0.0, 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (100.0,) * 4)
    return run


def test_bag_dataset_reward_weights():
    run = synthetic_run()
    d_paper = transitions(run, steps_per_agent=5)
    d_expl = transitions(run, steps_per_agent=5, reward_weights=(10, 5, 5))
    d_ctrl = transitions(run, steps_per_agent=5, reward_weights=CTRL)
    np.testing.assert_array_equal(d_paper["reward"], d_expl["reward"])
    assert d_ctrl["reward"].shape == (3,)
    for j, (k0, k1) in enumerate(((0, 5), (5, 10), (10, 12))):
        e = np.array([run.forces[k][0] for k in range(k0, k1)])
        msq, mabs = np.mean(e**2, axis=0), np.max(np.abs(e), axis=0)
        assert d_ctrl["reward"][j] == pytest.approx(formula(msq, mabs, False, CTRL), rel=1e-12)
        assert d_paper["reward"][j] == pytest.approx(formula(msq, mabs, False, (10, 5, 5)),
                                                     rel=1e-12)
    with pytest.raises(ValueError):
        transitions(run, steps_per_agent=5, reward_weights=(0, 0, 0))
