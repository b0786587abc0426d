"""tv train: determinism, output files and checkpoints, offline training, Ctrl-C; tv bench train."""

import argparse
import csv
import dataclasses
import json

import numpy as np
import pytest
import torch

from tv_bringup.cli import main as tv_main
from tv_bringup.commands import train as train_cli
from tv_bringup.commands.bench import load_benchmark
from tv_rl_tuner.env.environment import TorqueVectoringEnv
from tv_rl_tuner.env.spaces import OBS_SCALE, W_MAX, W_MIN, observation_scale
from tv_rl_tuner.evaluation.evaluate import validation_conditions
from tv_rl_tuner.rl.checkpoint import CheckpointError, load_actor, load_checkpoint, read_extra
from tv_rl_tuner.training import online as train_mod
from tv_rl_tuner.training.artefacts import write_outputs
from tv_rl_tuner.training.offline import DATASET_KEYS, train_offline
from tv_rl_tuner.training.online import CSV_COLUMNS, default_config, train
from tv_rl_tuner.training.returns import evaluate_returns
from tv_rl_tuner.tuners import PolicyTuner

SHORT = {"duration": 1.5}  # 3 agent steps per episode


def small_config(**kw):
    """Paper networks, but learning starts after 4 transitions with batches of 8."""
    return default_config(batch_size=8, learning_starts=4, buffer_size=1000, **kw)


def actor_params(agent):
    return torch.cat([p.detach().flatten() for p in agent.actor.parameters()])


# --- determinism -----------------------------------------------------------------------------


def test_same_seed_same_returns_different_seed_different():
    a = train(small_config(), 8, seed=3, env_kwargs=SHORT)
    b = train(small_config(), 8, seed=3, env_kwargs=SHORT)
    c = train(small_config(), 8, seed=4, env_kwargs=SHORT)
    assert a.agent.updates > 10  # learning happened
    assert a.returns == b.returns
    assert [r.mu for r in a.records] == [r.mu for r in b.records]
    assert torch.equal(actor_params(a.agent), actor_params(b.agent))
    assert a.returns != c.returns
    assert [r.mu for r in a.records] != [r.mu for r in c.records]
    # the conditions come from the training distribution
    assert all(0.4 <= r.mu <= 0.6 and 80 <= r.v0_kmh <= 130 for r in a.records)
    assert all(r.steps == 3 and not r.terminated for r in a.records)


def test_sigma_decays_per_agent_step():
    for cfg in (small_config(), small_config(noise_sigma_decay=1e-3)):
        res = train(cfg, 4, seed=0, env_kwargs=SHORT)
        steps = np.cumsum([r.steps for r in res.records])
        np.testing.assert_allclose([r.sigma for r in res.records],
                                   30.0 * (1 - cfg.noise_sigma_decay) ** steps)


# --- tv train output -------------------------------------------------------------------------


def run_tv_train(out, *extra):
    return tv_main(["train", "--episodes", "3", "--seed", "5", "--out", str(out), "--quiet",
                    "--duration", "1.5", *extra])


def test_tv_train_writes_loadable_outputs(tmp_path):
    out = tmp_path / "run"
    assert run_tv_train(out) == 0
    for name in ("checkpoint.pt", "policy.pt", "returns.csv", "reward_curve.png", "config.json"):
        assert (out / name).is_file(), name
    assert not list(out.glob("*.tmp*"))
    # CSV: one row per episode, documented columns
    with open(out / "returns.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0].keys()) == CSV_COLUMNS
    assert [int(r["episode"]) for r in rows] == [1, 2, 3]
    assert all(int(r["steps"]) == 3 for r in rows)
    # full checkpoint: agent + extra
    ck = load_checkpoint(out / "checkpoint.pt")
    for key in ("git_revision", "seed", "episodes", "threads", "scaling", "timing"):
        assert key in ck.extra, key
    assert ck.extra["seed"] == 5 and ck.extra["episodes"] == 3 and ck.extra["threads"] == 1
    assert ck.agent.config.seed == 5
    assert ck.agent.agent_steps == 9
    returns = [float(r["return"]) for r in rows]
    assert ck.extra["final_return"] == pytest.approx(returns[-1])
    # evaluation (PolicyTuner) and tuner node (load_actor) paths, from both files
    obs = np.array([50.0, -2000.0, 300.0, 27.0, 0.1, 0.05, 0.1, 100.0, 2.0])
    w_ck = PolicyTuner.from_checkpoint(out / "checkpoint.pt")(obs)
    w_pol = PolicyTuner.from_checkpoint(out / "policy.pt")(obs)
    np.testing.assert_array_equal(w_ck, w_pol)
    np.testing.assert_allclose(load_actor(out / "policy.pt")(obs), w_pol, rtol=1e-12)
    assert np.all((w_pol >= W_MIN) & (w_pol <= W_MAX))
    assert (out / "policy.pt").stat().st_size < 300_000
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["ddpg"]["reward_scale"] == default_config().reward_scale
    # a corrupted or truncated checkpoint gives a clear CheckpointError
    bad = tmp_path / "bad.pt"
    bad.write_bytes((out / "policy.pt").read_bytes()[:1000])
    with pytest.raises(CheckpointError):
        PolicyTuner.from_checkpoint(bad)
    with pytest.raises(CheckpointError):
        load_actor(bad)
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError):
        load_checkpoint(bad)


def test_tv_train_training_range_is_drawn_from_and_recorded(tmp_path):
    """--mu-range/--v0-range: every episode's (μ, v0) lies in the given ranges (outside the
    paper's), and config.json records them; the validation conditions follow the range."""
    out = tmp_path / "wide"
    assert run_tv_train(out, "--episodes", "8", "--mu-range", "0.7,0.8",
                        "--v0-range", "60,70") == 0
    with open(out / "returns.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 8
    assert all(0.7 <= float(r["mu"]) <= 0.8 and 60 <= float(r["v0_kmh"]) <= 70 for r in rows)
    env = json.loads((out / "config.json").read_text())["env"]
    assert env["mu_range"] == [0.7, 0.8] and env["v0_kmh_range"] == [60.0, 70.0]
    wide = validation_conditions((0.7, 0.8), (60.0, 70.0))
    assert len(wide) == 20 and all(0.7 <= c.mu <= 0.8 and 60 <= c.v0_kmh <= 70 for c in wide)
    paper = validation_conditions()
    assert all(0.4 <= c.mu <= 0.6 and 80 <= c.v0_kmh <= 130 for c in paper)


def test_tv_train_action_range_bounds_the_applied_and_the_greedy_weights(tmp_path):
    """--action-range 60,140 with a huge exploration σ (2000): every applied (noisy) W_df is
    clipped to the range, so each episode's mean lies in it (with the paper's [40, 1000] the
    clipped noise would hit 40 and 1000); the greedy policy maps onto it, as the deployed tuner
    loads it, and config.json records it."""
    from tv_rl_tuner.tuners import DeployedPolicyTuner

    out = tmp_path / "narrow"
    assert run_tv_train(out, "--action-range", "60,140", "--noise-sigma", "2000",
                        "--select-every", "0") == 0
    with open(out / "returns.csv", newline="") as fh:
        means = np.array([[float(r[k]) for k in ("w_fl", "w_fr", "w_rl", "w_rr")]
                          for r in csv.DictReader(fh)])
    assert np.all((means >= 60.0) & (means <= 140.0)) and np.ptp(means) > 10.0
    cfg = json.loads((out / "config.json").read_text())["ddpg"]
    assert (cfg["action_low"], cfg["action_high"]) == (60.0, 140.0)
    # the checkpoint's own record of its scalings: this actor's, not the paper's defaults
    scaling = read_extra(out / "policy.pt")["scaling"]
    assert (scaling["action_low"], scaling["action_high"]) == (60.0, 140.0)
    assert scaling["obs_scale"] == cfg["obs_scale"] != list(OBS_SCALE)  # driver observation
    slots = (5, 7, 8)  # psi, X, Y's place
    assert [scaling["obs_names"][i] for i in slots] == ["delta", "T_ff", "dT_ff"]
    assert [scaling["obs_units"][i] for i in slots] == ["rad", "N*m", "N*m/s"]
    obs = np.array([[50.0, -2000.0, 300.0, 27.0, 0.1, 0.05, 0.1, 100.0, 2.0]] * 3)
    obs[1, :3] *= -40.0
    obs[2, 3:6] *= 5.0
    w = DeployedPolicyTuner.from_checkpoint(out / "policy.pt").batch(obs)
    assert np.all((w >= 60.0) & (w <= 140.0))
    np.testing.assert_allclose(w, PolicyTuner.from_checkpoint(out / "policy.pt").batch(obs),
                               rtol=0, atol=1e-3)


def test_tv_train_init_warm_start(tmp_path):
    assert run_tv_train(tmp_path / "a") == 0
    assert run_tv_train(tmp_path / "b", "--init", str(tmp_path / "a" / "checkpoint.pt")) == 0
    ck = load_checkpoint(tmp_path / "b" / "checkpoint.pt")
    assert ck.agent.agent_steps == 18  # continued from the first run's 9 steps
    # the discount: the checkpoint's own (the envelope default 0.7) unless --gamma is given
    first = load_checkpoint(tmp_path / "a" / "checkpoint.pt").agent.config
    assert ck.agent.config.gamma == first.gamma == 0.7
    assert run_tv_train(tmp_path / "g", "--init", str(tmp_path / "a" / "checkpoint.pt"),
                        "--gamma", "0.5") == 0
    assert load_checkpoint(tmp_path / "g" / "checkpoint.pt").agent.config.gamma == 0.5
    # the critic loss likewise: the checkpoint's (envelope's huber) unless --critic-loss is given
    assert ck.agent.config.critic_loss == first.critic_loss == "huber"
    assert run_tv_train(tmp_path / "h", "--init", str(tmp_path / "a" / "checkpoint.pt"),
                        "--critic-loss", "mse") == 0
    assert load_checkpoint(tmp_path / "h" / "checkpoint.pt").agent.config.critic_loss == "mse"
    assert run_tv_train(tmp_path / "c", "--init", str(tmp_path / "missing.pt")) == 2


# --- offline ---------------------------------------------------------------------------------


def random_weights_dataset(episodes=8, duration=3.0, seed=0):
    """Transitions of the env driven by uniformly random W_df (the bag dataset format)."""
    env = TorqueVectoringEnv(duration=duration)
    rng = np.random.default_rng(seed)
    rows = {k: [] for k in DATASET_KEYS}
    for i in range(episodes):
        obs, _ = env.reset(seed=seed if i == 0 else None)
        done = False
        while not done:
            w = rng.uniform(W_MIN, W_MAX, 4)
            nxt, r, term, trunc, _ = env.step(w)
            for k, v in zip(DATASET_KEYS, (obs, w, r, nxt, term, trunc), strict=True):
                rows[k].append(v)
            obs, done = nxt, term or trunc
    return {k: np.asarray(v) for k, v in rows.items()}


def test_offline_training_reduces_td_loss(tmp_path):
    data = random_weights_dataset()
    assert data["obs"].shape == (48, 9) and data["truncated"].sum() == 8
    res = train_offline(data, 300, small_config(), seed=0)
    assert res.transitions == 48 and res.updates == 300
    assert res.td_loss_after < 0.5 * res.td_loss_before
    # the CLI: dataset file → checkpoint, TD loss printed, warm start from a checkpoint
    path = tmp_path / "data.npz"
    np.savez(path, **data)
    out = tmp_path / "off"
    assert tv_main(["train", "--offline", str(path), "--updates", "50", "--out", str(out)]) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["td_loss_after"] < cfg["td_loss_before"]
    assert cfg["transitions"] == 48 and cfg["updates"] == 50
    ck = load_checkpoint(out / "checkpoint.pt")
    assert ck.agent.updates == 50
    out2 = tmp_path / "off2"
    assert tv_main(["train", "--offline", str(path), "--updates", "10", "--out", str(out2),
                    "--init", str(out / "checkpoint.pt")]) == 0
    assert load_checkpoint(out2 / "checkpoint.pt").agent.updates == 60
    # a dataset without the required arrays is refused
    np.savez(tmp_path / "bad.npz", obs=data["obs"])
    assert tv_main(["train", "--offline", str(tmp_path / "bad.npz"), "--out", str(out2)]) == 2


# --- Ctrl-C ----------------------------------------------------------------------------------


def interrupt_after(n):
    def on_episode(record, result):
        if record.episode >= n:
            raise KeyboardInterrupt

    return on_episode


def test_interrupt_keeps_completed_episodes_and_files_load(tmp_path):
    res = train(small_config(), 10, seed=1, env_kwargs=SHORT, on_episode=interrupt_after(4))
    assert res.interrupted and len(res.records) == 4
    paths = write_outputs(tmp_path, res)
    with open(paths["returns"], newline="") as fh:
        assert len(list(csv.DictReader(fh))) == 4
    ck = load_checkpoint(paths["checkpoint"])
    assert ck.extra["interrupted"] is True and ck.extra["episodes"] == 4
    assert ck.extra["episodes_requested"] == 10
    PolicyTuner.from_checkpoint(paths["policy"])


def test_tv_train_ctrl_c_saves_and_exits_130(tmp_path, monkeypatch, capsys):
    original = train_mod.train

    def interrupted_train(*args, on_episode=None, **kw):
        def cb(record, result):
            on_episode(record, result)
            interrupt_after(2)(record, result)

        return original(*args, on_episode=cb, **kw)

    monkeypatch.setattr(train_mod, "train", interrupted_train)
    out = tmp_path / "run"
    args = argparse.ArgumentParser()
    train_cli.add_arguments(args)
    ns = args.parse_args(["--episodes", "5", "--out", str(out), "--duration", "1.5", "--quiet"])
    assert train_cli.main(ns) == 130
    assert "interrupted after 2 of 5 episodes" in capsys.readouterr().err
    assert load_checkpoint(out / "checkpoint.pt").extra["episodes"] == 2
    load_actor(out / "policy.pt")


# --- evaluation and bench --------------------------------------------------------------------


def test_evaluate_returns_fixed_conditions():
    conds = [(0.5, 100.0), (0.45, 90.0)]
    env = TorqueVectoringEnv(duration=4.0)
    a = evaluate_returns(lambda _o: np.full(4, 100.0), conds, env)
    b = evaluate_returns(lambda _o: np.full(4, 100.0), conds, env)
    assert a == b and len(a) == 2 and a[0] != a[1]


def test_bench_train_json_smoke(tmp_path, capsys):
    skip = load_benchmark("train").sb3_version() is None
    argv = ["bench", "train", "--episodes", "3", "--eval-episodes", "2", "--json",
            str(tmp_path / "b.json")] + (["--skip-sb3"] if skip else [])
    assert tv_main(argv) == 0
    data = json.loads((tmp_path / "b.json").read_text())
    assert json.loads(capsys.readouterr().out) == data
    ours = data["ours"]
    for key in ("wall_s", "sim_s", "learn_s", "eval_mean", "eval_returns", "agent_steps"):
        assert key in ours, key
    assert ours["episodes"] == 3 and len(ours["eval_returns"]) == 2
    assert "wall_le_120s" in data["targets_met"]
    if not skip:
        assert data["sb3"]["episodes"] == 3 and len(data["sb3"]["eval_returns"]) == 2
        assert data["sb3"]["agent_steps"] == ours["agent_steps"] == 90
        assert "speedup_vs_sb3" in data


@pytest.mark.parametrize(("flags", "cost"), [
    ((), 0.1),  # envelope, the default preset: the first seed study's
    (("--controller-params", "paper"), 1.0),  # its own study (session 18)
    (("--controller-params", "paper", "--action-cost", "0.3"), 0.3),
    (("--controller-params", "paper", "--objective", "paper"), 0.0),  # the paper's reward
])
def test_tv_train_action_cost_follows_the_preset_and_is_recorded(tmp_path, flags, cost):
    """The learner's action cost: 0.1 by default, 1 with the ``paper`` preset, 0 with the
    paper's objective, as given otherwise; the run's config.json and the policy's own record
    (the environment it trained in) both say which."""
    out = tmp_path / "run"
    assert run_tv_train(out, *flags) == 0
    assert json.loads((out / "config.json").read_text())["env"]["action_cost"] == cost
    assert read_extra(out / "policy.pt")["env"]["action_cost"] == cost


def test_tv_train_beta_hinge_and_step_are_recorded_and_refused_with_the_paper_objective(
        tmp_path, capsys):
    """``--beta-hinge`` and ``--beta-step`` reach the environment (other returns on the same
    seed), config.json and the policy record them, the defaults follow the preset (so_far and 1
    with ``paper``, episode and 0 with ``envelope`` and the paper's objective); ``--objective
    paper`` refuses either in one line."""
    returns = {}
    for hinge in ("episode", "so_far"):
        out = tmp_path / hinge
        assert run_tv_train(out, "--controller-params", "paper", "--beta-hinge", hinge,
                             "--duration", "8") == 0
        assert json.loads((out / "config.json").read_text())["env"]["beta_hinge"] == hinge
        assert read_extra(out / "policy.pt")["env"]["beta_hinge"] == hinge
        with open(out / "returns.csv", newline="") as fh:
            returns[hinge] = [float(r["return"]) for r in csv.DictReader(fh)]
    for flags, hinge, step in ((("--controller-params", "paper"), "so_far", 1.0),  # studies
                               ((), "episode", 0.0),  # envelope, not studied
                               (("--controller-params", "paper", "--objective", "paper"),
                                "episode", 0.0)):  # the paper's reward has no hinge
        default = tmp_path / f"default-{hinge}-{step}"
        assert run_tv_train(default, *flags) == 0
        env = json.loads((default / "config.json").read_text())["env"]
        assert (env["beta_hinge"], env["beta_step"]) == (hinge, step)
    assert returns["so_far"] != returns["episode"]
    stepped = tmp_path / "step"
    assert run_tv_train(stepped, "--controller-params", "paper", "--beta-step", "0",
                        "--duration", "8") == 0
    assert json.loads((stepped / "config.json").read_text())["env"]["beta_step"] == 0.0
    assert json.loads((tmp_path / "so_far" / "config.json").read_text())["env"]["beta_step"] == 1
    with open(stepped / "returns.csv", newline="") as fh:
        assert [float(r["return"]) for r in csv.DictReader(fh)] != returns["so_far"]
    hinged = tmp_path / "ex"
    assert run_tv_train(hinged, "--controller-params", "paper", "--ex-hinge", "100") == 0
    assert json.loads((hinged / "config.json").read_text())["env"]["ex_hinge"] == 100.0
    assert json.loads((stepped / "config.json").read_text())["env"]["ex_hinge"] == 0.0
    for flag, value in (("--beta-hinge", "so_far"), ("--beta-step", "1"), ("--ex-hinge", "1")):
        capsys.readouterr()
        assert run_tv_train(tmp_path / "p", "--objective", "paper", flag, value) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [f"tv train: {flag} applies to the objectives beyond the paper's"]


def test_learner_defaults_follow_the_objective():
    """The default objective trains with the seed study's settings, ``paper`` with the paper's
    (DDPGConfig's own defaults); ``tv train`` flags override either, ``random`` = torch init."""
    paper, relative = default_config("paper"), default_config()
    plain = train_mod.DDPGConfig()
    assert paper.initial_action is None and paper.initial_action == plain.initial_action
    assert paper.noise_sigma_decay == plain.noise_sigma_decay == 1e-3
    assert relative.initial_action == 100.0 and relative.noise_sigma_decay == 1e-4
    parser = argparse.ArgumentParser()
    train_cli.add_arguments(parser)

    def config(*flags):
        return train_cli._config(parser.parse_args(["--out", "x", *flags]))

    cfg = config("--initial-action", "random", "--noise-decay", "0.002")
    assert cfg.initial_action is None and cfg.noise_sigma_decay == 0.002
    assert config("--initial-action", "250").initial_action == 250
    # the observation follows the seed studies: driver with the presets (no_pose offline), the
    # paper's nine entries with the paper's objective
    # and the discount: 0.7 with envelope (the default preset), the paper's 0.99 otherwise
    driver = dataclasses.replace(relative, obs_scale=observation_scale("driver"))
    # and the critic loss: Huber with both presets (the session-15 and session-16 seed studies)
    assert config() == dataclasses.replace(driver, gamma=0.7, critic_loss="huber")
    # and the action range: [40, 160] with the paper preset (the session-17 seed study)
    # and the Huber δ: 3 with the paper preset (the session-20 seed study)
    assert config("--controller-params", "paper") == dataclasses.replace(
        driver, critic_loss="huber", huber_delta=3.0, action_low=40.0, action_high=160.0)
    assert config("--controller-params", "paper", "--huber-delta", "1").huber_delta == 1.0
    assert config("--controller-params", "paper", "--critic-loss", "mse").huber_delta == 1.0
    assert config("--offline", __file__) == dataclasses.replace(
        relative, obs_scale=observation_scale("no_pose"), gamma=0.7, critic_loss="huber")
    assert config("--objective", "paper") == paper
    assert config("--observation", "paper", "--controller-params", "paper") == \
        dataclasses.replace(relative, critic_loss="huber", huber_delta=3.0, action_low=40.0,
                            action_high=160.0)
    assert config("--objective", "paper", "--controller-params", "paper") == paper
    assert config("--offline", __file__, "--controller-params", "paper").action_high == 1000.0
    with pytest.raises(SystemExit):
        config("--initial-action", "lots")
    # the action range: the paper's [40, 1000] unless given (it maps the tanh, nothing else)
    assert (paper.action_low, paper.action_high) == (relative.action_low, relative.action_high) \
        == (40.0, 1000.0)
    assert config("--controller-params", "paper", "--action-range", "40,300") == \
        dataclasses.replace(driver, critic_loss="huber", huber_delta=3.0, action_low=40.0,
                            action_high=300.0)
    assert config("--action-range", "40,160").action_high == 160.0
    # the discount: the paper's 0.99 for the paper's objective and presets not studied
    assert paper.gamma == relative.gamma == plain.gamma == 0.99
    assert config("--objective", "paper").gamma == 0.99
    assert config("--controller-params", "my_params.yaml").gamma == 0.99
    assert config("--gamma", "0.9").gamma == 0.9
    assert config("--gamma", "0.99").gamma == 0.99
    for bad in ("1.5", "-0.1", "nan"):
        with pytest.raises(SystemExit):
            config("--gamma", bad)


def test_default_observation_follows_the_seed_study_per_preset():
    """driver for the envelope and paper presets with an objective beyond the paper's; the
    paper's nine entries for a YAML preset and the paper's objective."""
    from tv_rl_tuner.training.online import default_observation

    assert default_observation("relative", "envelope") == "driver"
    assert default_observation("relative", "paper") == "driver"
    assert default_observation("relative", "my_params.yaml") == "paper"
    assert default_observation("paper", "envelope") == "paper"


def test_default_mu_range_follows_the_seed_study_per_preset():
    """μ ~ U[0.4, 0.7] for the envelope preset with an objective beyond the paper's; the paper's
    U[0.4, 0.6] for the paper preset, a YAML preset and the paper's objective."""
    from tv_rl_tuner.training.online import default_mu_range

    assert default_mu_range("relative", "envelope") == (0.4, 0.7)
    assert default_mu_range("relative", "paper") == (0.4, 0.6)
    assert default_mu_range("relative", "my_params.yaml") == (0.4, 0.6)
    assert default_mu_range("paper", "envelope") == (0.4, 0.6)


@pytest.mark.parametrize(("extra", "expected"), [
    ((), [0.4, 0.7]),
    (("--controller-params", "paper"), [0.4, 0.6]),
    (("--objective", "paper"), [0.4, 0.6]),
    (("--mu-range", "0.45,0.5"), [0.45, 0.5]),
])
def test_tv_train_trains_on_its_default_mu_range(tmp_path, extra, expected):
    """The μ range tv train resolves is the one its environment draws from and config.json
    records: every episode's μ lies inside it."""
    out = tmp_path / "run"
    assert run_tv_train(out, "--episodes", "6", "--select-every", "0", *extra) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["env"]["mu_range"] == expected
    with open(out / "returns.csv", newline="") as fh:
        mus = [float(r["mu"]) for r in csv.DictReader(fh)]
    assert len(mus) == 6 and all(expected[0] <= m <= expected[1] for m in mus)


def test_policy_meta_script_describes_a_run(tmp_path):
    """scripts/policy_meta.py (run by scripts/reproduce.sh) on a real tv train folder: the
    returns it writes are those of the policy and the manual W_df under the paper objective."""
    import subprocess
    import sys
    from pathlib import Path

    from tv_rl_tuner.training.returns import evaluation_conditions
    from tv_rl_tuner.tuners import MANUAL_W_DF

    out = tmp_path / "run"
    assert run_tv_train(out, "--objective", "paper") == 0
    meta_path = tmp_path / "meta.json"
    script = Path(__file__).resolve().parents[2] / "scripts" / "policy_meta.py"
    subprocess.run([sys.executable, str(script), str(out), str(meta_path)], check=True,
                   capture_output=True)
    meta = json.loads(meta_path.read_text())
    env = train_mod.make_env({"objective": "paper"})
    manual = evaluate_returns(lambda _o: np.asarray(MANUAL_W_DF), evaluation_conditions(), env)
    assert meta["manual_eval_mean_return"] == pytest.approx(float(np.mean(manual)), rel=1e-12)
    policy = PolicyTuner.from_checkpoint(out / "policy.pt")
    ev = evaluate_returns(policy, evaluation_conditions(), env)
    np.testing.assert_allclose(meta["eval_returns"], ev, rtol=1e-9)
    assert meta["seed"] == 5 and meta["command"].startswith("tv train")
    assert meta["eval_objective"] == "paper"


def test_bench_report_prints_and_writes_the_same_json(tmp_path, capsys):
    from tv_bringup.commands.bench import report

    result = {"wall_s": 1.5, "nested": {"ok": True}, "list": [1, 2]}
    path = tmp_path / "deeper" / "bench.json"
    report(result, path)
    assert json.loads(capsys.readouterr().out) == result == json.loads(path.read_text())
    assert sorted(p.name for p in path.parent.iterdir()) == ["bench.json"]  # no temp file left
    report({"wall_s": 2.0}, None)  # printed only
    assert json.loads(capsys.readouterr().out) == {"wall_s": 2.0}


def test_tv_train_no_reference_prefetch_gives_the_same_run(tmp_path):
    """`--no-reference-prefetch` moves the reference runs back into the training thread: the
    same returns and the same actor."""
    runs = {}
    for name, extra in (("prefetch", ()), ("none", ("--no-reference-prefetch",))):
        out = tmp_path / name
        assert run_tv_train(out, "--episodes", "4", "--select-every", "0", *extra) == 0
        with open(out / "returns.csv", newline="") as fh:
            returns = [float(r["return"]) for r in csv.DictReader(fh)]
        runs[name] = (returns, load_actor(out / "policy.pt"))
    assert runs["prefetch"][0] == runs["none"][0]
    a, b = (r[1].actor.state_dict() for r in runs.values())
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_tv_train_critic_loss_huber_is_recorded_and_changes_the_learning(tmp_path):
    """``--critic-loss huber``: config.json and the checkpoint record it. While every TD error
    is below δ (1 learner unit; these short episodes' rewards are ~1e-2) it is the squared loss:
    the same run. With rewards scaled by 1e4 the errors pass δ and the critic learns otherwise
    (other TD losses) than with the squared loss, unless ``--huber-delta`` puts δ above them."""
    losses = {}
    for name, extra in (("mse", ("--critic-loss", "mse")), ("huber", ("--critic-loss", "huber")),
                        ("mse_big", ("--critic-loss", "mse", "--reward-scale", "1e4")),
                        ("huber_big", ("--critic-loss", "huber", "--reward-scale", "1e4")),
                        ("huber_big_wide", ("--critic-loss", "huber", "--reward-scale", "1e4",
                                            "--huber-delta", "1e9"))):
        out = tmp_path / name
        assert run_tv_train(out, "--episodes", "40", "--duration", "1", "--select-every", "0",
                            *extra) == 0
        with open(out / "returns.csv", newline="") as fh:
            losses[name] = [float(r["critic_loss"]) for r in csv.DictReader(fh)]
        loss = "huber" if "huber" in name else "mse"
        assert json.loads((out / "config.json").read_text())["ddpg"]["critic_loss"] == loss
        assert load_checkpoint(out / "checkpoint.pt").agent.config.critic_loss == loss
    learnt = [i for i, v in enumerate(losses["mse"]) if v == v]  # NaN before learning starts
    assert learnt
    np.testing.assert_allclose([losses["huber"][i] for i in learnt],
                               [losses["mse"][i] for i in learnt], rtol=1e-6)
    assert all(losses["huber_big"][i] < losses["mse_big"][i] for i in learnt)
    # --huber-delta: recorded; with δ above every TD error the Huber loss is the squared one
    config = json.loads((tmp_path / "huber_big_wide" / "config.json").read_text())["ddpg"]
    assert config["huber_delta"] == 1e9
    np.testing.assert_allclose([losses["huber_big_wide"][i] for i in learnt],
                               [losses["mse_big"][i] for i in learnt], rtol=1e-6)


def test_critic_loss_default_follows_the_seed_study(tmp_path):
    """Huber with the paper and envelope presets and an objective beyond the paper's (the
    session-15 and session-16 seed studies); the squared loss with the paper's objective (the
    paper, bit for bit) and presets not studied; ``tv train`` records what it used."""
    from tv_rl_tuner.training.online import default_critic_loss

    assert default_critic_loss("relative", "paper") == "huber"
    assert default_critic_loss("paper", "paper") == "mse"
    assert default_critic_loss("relative", "envelope") == "huber"
    assert default_critic_loss("paper", "envelope") == "mse"
    assert default_critic_loss("relative", "paper_16k") == "mse"
    from tv_rl_tuner.training.online import default_huber_delta

    # the Huber δ: 3 with the paper preset (session 20), 1 otherwise and with the paper's
    # objective (which uses the squared loss anyway)
    assert default_huber_delta("relative", "paper") == 3.0
    assert default_huber_delta("relative", "envelope") == 1.0
    assert default_huber_delta("paper", "paper") == 1.0
    for name, extra, loss in (("p", ("--controller-params", "paper"), "huber"),
                              ("pp", ("--controller-params", "paper", "--objective", "paper"),
                               "mse"),
                              ("forced", ("--controller-params", "paper", "--critic-loss", "mse"),
                               "mse")):
        out = tmp_path / name
        assert run_tv_train(out, "--episodes", "1", "--select-every", "0", *extra) == 0
        ddpg = json.loads((out / "config.json").read_text())["ddpg"]
        assert ddpg["critic_loss"] == loss
        assert ddpg["huber_delta"] == (3.0 if name == "p" else 1.0)
