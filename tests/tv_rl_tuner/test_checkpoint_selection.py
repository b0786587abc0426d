"""Checkpoint selection of ``tv train`` (`tv_rl_tuner.training.selection`)."""

import json
import threading

import numpy as np
import pytest
import torch

from tv_bringup.cli import main as tv_main
from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import load_controller_params
from tv_rl_tuner.env.environment import TorqueVectoringEnv
from tv_rl_tuner.evaluation.evaluate import EvalCondition, validation_conditions
from tv_rl_tuner.rl.checkpoint import load_actor, load_checkpoint
from tv_rl_tuner.rl.ddpg import DDPGAgent
from tv_rl_tuner.training.artefacts import write_outputs
from tv_rl_tuner.training.online import default_config, train
from tv_rl_tuner.training.selection import (
    SELECTION_ACTORS,
    SELECTION_KEYS,
    STUDY_SELECT_MU_RANGE,
    CheckpointSelector,
    Score,
    candidates,
    default_select_actor,
    default_select_conditions,
    default_select_every,
    default_select_mu_range,
    low_mu_selection_conditions,
    make_selector,
    selection_conditions,
    selection_key,
)

#: three selection conditions (the low-μ edge, where low weights lose on β) to keep tests short
CONDS = [EvalCondition(0.41, 120.0), EvalCondition(0.5, 100.0), EvalCondition(0.58, 85.0)]


def test_candidate_schedule():
    assert candidates(650, 100, 250) == [250, 350, 450, 550, 650]
    assert candidates(600, 100, 250) == [250, 350, 450, 550, 600]  # and the last
    assert candidates(650, 0, 250) == []
    assert candidates(200, 100, 250) == []  # the run never reaches the first candidate
    with pytest.raises(ValueError):
        candidates(650, -1, 250)
    with pytest.raises(ValueError):
        candidates(650, 100, 0)
    assert default_select_every("paper") == 0 and default_select_every("relative") == 100
    assert default_select_every("relative", "envelope") == 50
    assert default_select_every("paper", "envelope") == 0
    assert default_select_every("relative", "paper") == 50
    assert default_select_every("relative", "paper_16k") == 100


def test_selection_conditions_are_held_out_from_validation_and_training_range():
    sel = selection_conditions()
    assert len(sel) == 20
    assert not {c.key for c in sel} & {c.key for c in validation_conditions()}
    assert all(0.4 <= c.mu <= 0.6 and 80 <= c.v0_kmh <= 130 for c in sel)
    wide = selection_conditions((0.3, 0.8), (60.0, 140.0))
    assert any(c.mu < 0.4 or c.mu > 0.6 for c in wide)


def constant_agent(w: float) -> DDPGAgent:
    """An agent whose greedy actor outputs the constant W_df ``w`` (zero output weights)."""
    agent = DDPGAgent(default_config("relative", initial_action=w))
    with torch.no_grad():
        agent.actor.net[-1].weight.zero_()
    return agent


def greedy_w(agent: DDPGAgent) -> np.ndarray:
    return agent.act(np.zeros(9), explore=False)


def test_score_equals_an_independent_count():
    loop = ClosedLoop()
    sel = CheckpointSelector(ClosedLoop(), CONDS, every=1, start=1)
    agent = constant_agent(45.0)
    score = sel.offer(7, agent)
    w = greedy_w(agent)
    wins, ratios = 0, []
    for c in CONDS:
        _, m = loop.run(c.mu, kmh_to_mps(c.v0_kmh), "paper", w_df=w)
        _, ref = loop.run(c.mu, kmh_to_mps(c.v0_kmh), "paper")
        wins += (m.max_abs_ex <= ref.max_abs_ex and m.max_abs_beta_deg <= ref.max_abs_beta_deg
                 and m.rms_ey <= ref.rms_ey and not m.terminated)
        ratios.append(m.max_abs_ex / ref.max_abs_ex)
    assert score.episode == 7 and score.n == 3
    assert score.wins == wins
    assert score.mean_ex_ratio == pytest.approx(np.mean(ratios), rel=1e-12)
    assert score.mean_ex_ratio < 0.95  # W_df 45 lowers max |e_x| (docs/results.md)


def test_offer_keeps_the_best_and_leaves_the_agent_alone():
    sel = CheckpointSelector(ClosedLoop(), CONDS, every=1, start=1)
    low, manual_like = constant_agent(45.0), constant_agent(100.0)
    before = {k: v.clone() for k, v in low.actor.state_dict().items()}
    s_low = sel.offer(1, low)
    s_manual = sel.offer(2, manual_like)
    assert all(torch.equal(before[k], v) for k, v in low.actor.state_dict().items())
    assert low.actor.training  # not switched to eval mode
    best = max((s_low, s_manual), key=lambda s: s.key)
    assert sel.best == best
    chosen = low if best is s_low else manual_like
    assert all(torch.equal(chosen.actor.state_dict()[k], v)
               for k, v in sel.best_actor_state.items())
    # a later, equal score wins the tie (the later episode)
    sel.offer(3, chosen)
    assert sel.best.episode == 3
    assert [s.episode for s in sel.scores] == [1, 2, 3]


def test_background_scoring_is_offer_on_the_actor_of_that_moment():
    sync = CheckpointSelector(ClosedLoop(), CONDS, every=1, start=1, keep_all=True)
    background = CheckpointSelector(ClosedLoop(), CONDS, every=1, start=1, keep_all=True)
    agent = constant_agent(45.0)
    expected = [sync.offer(1, agent)]
    background.offer_in_background(1, agent)
    with torch.no_grad():  # the training goes on: the scoring must not see this
        agent.actor.net[-1].bias.add_(0.3)
    expected.append(sync.offer(2, agent))
    background.offer_in_background(2, agent)
    background.wait()
    assert expected[0].mean_ex_ratio != expected[1].mean_ex_ratio
    assert background.scores == expected
    assert background.best == sync.best
    for episode in (1, 2):
        assert all(torch.equal(a, b) for a, b in zip(
            background.candidate_states[(episode, "online")].values(),
            sync.candidate_states[(episode, "online")].values(), strict=True))
    assert not [t for t in threading.enumerate() if t.name.startswith("tv-selection")]


def test_an_interrupted_wait_drops_the_queued_candidates_and_keeps_the_running_one():
    sel = CheckpointSelector(ClosedLoop(), CONDS[:1], every=1, start=1)
    started, release = threading.Event(), threading.Event()
    score = sel.score

    def slow_score(*args, **kwargs):
        started.set()
        assert release.wait(30)
        return score(*args, **kwargs)

    sel.score = slow_score
    agent = constant_agent(45.0)
    for episode in (1, 2, 3):
        sel.offer_in_background(episode, agent)
    assert started.wait(30)  # the worker is scoring episode 1; 2 and 3 are queued
    threading.Timer(0.2, release.set).start()
    sel.wait(drop_queued=True)
    assert [s.episode for s in sel.scores] == [1]
    assert sel.best_actor_state is not None


def test_training_is_the_same_with_selection_and_policy_is_the_chosen_actor(tmp_path):
    cfg = default_config("relative", batch_size=8, learning_starts=4, buffer_size=1000)
    env_kwargs = {"duration": 1.5}
    plain = train(cfg, 4, seed=2, env_kwargs=env_kwargs)
    env = TorqueVectoringEnv(**env_kwargs)
    sel = make_selector(env, every=2, start=1)
    sel.conditions = CONDS[:2]
    picked = train(cfg, 4, seed=2, env=env, selector=sel)
    assert picked.returns == plain.returns
    assert torch.equal(torch.cat([p.flatten() for p in picked.agent.actor.parameters()]),
                       torch.cat([p.flatten() for p in plain.agent.actor.parameters()]))
    assert [s.episode for s in sel.scores] == [1, 3, 4]
    assert picked.timing.select_s > 0
    paths = write_outputs(tmp_path, picked, plot=False)
    policy = load_actor(paths["policy"]).actor.state_dict()
    assert all(torch.equal(policy[k], v) for k, v in sel.best_actor_state.items())
    final = load_checkpoint(paths["checkpoint"]).agent.actor.state_dict()
    assert all(torch.equal(final[k], v) for k, v in picked.agent.actor.state_dict().items())
    meta = json.loads(paths["config"].read_text())["selection"]
    assert meta["chosen_episode"] == sel.best.episode
    assert [c["episode"] for c in meta["candidates"]] == [1, 3, 4]


def test_tv_train_selection_defaults_and_errors(tmp_path, capsys):
    base = ["train", "--episodes", "2", "--seed", "1", "--quiet", "--duration", "1.5"]
    assert tv_main([*base, "--out", str(tmp_path / "p"), "--objective", "paper"]) == 0
    assert json.loads((tmp_path / "p" / "config.json").read_text())["selection"] is None
    # the default schedule starts at episode 250: a 2-episode run has no candidate
    assert tv_main([*base, "--out", str(tmp_path / "r")]) == 0
    meta = json.loads((tmp_path / "r" / "config.json").read_text())["selection"]
    assert meta["every"] == 50 and meta["start"] == 250 and meta["chosen_episode"] is None
    assert meta["shielded"]  # envelope, --select-shield auto: behind the shield, as deployed
    assert meta["actors"] == "online"  # envelope: the online actor (the study was on paper)
    for preset, mode, shielded in (("paper", "auto", False), ("envelope", "disabled", False),
                                   ("paper", "enabled", True)):
        out = tmp_path / f"{preset}-{mode}"
        assert tv_main([*base, "--out", str(out), "--controller-params", preset,
                        "--select-shield", mode]) == 0
        meta = json.loads((out / "config.json").read_text())["selection"]
        assert meta["shielded"] is shielded
        assert meta["actors"] == ("both" if preset == "paper" else "online")
        assert len(meta["conditions"]) == (40 if preset == "paper" else 20)
    capsys.readouterr()
    data = tmp_path / "d.npz"
    data.write_bytes(b"")
    assert tv_main(["train", "--offline", str(data), "--select-every", "5",
                    "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "--select-every/--select-from/--keep-candidates apply to online training only" in err
    assert len(err.strip().splitlines()) == 1
    for flags in (("--select-key", "bounded_worst"), ("--select-low-mu", "5"),
                  ("--select-actor", "both"), ("--select-conditions", "40"),
                  ("--low-mu-fraction", "0.25"), ("--select-mu-range", "0.4,0.7")):
        assert tv_main(["train", "--offline", str(data), *flags,
                        "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err
        assert "apply to online training only" in err and len(err.strip().splitlines()) == 1


def test_select_shield_modes_are_the_controller_nodes():
    from tv_bringup.commands.train import SELECT_ACTORS, SELECT_KEYS, SELECT_SHIELD_MODES
    from tv_controller.sideslip_shield import SHIELD_MODES

    assert SELECT_SHIELD_MODES == SHIELD_MODES
    assert SELECT_KEYS == SELECTION_KEYS
    assert SELECT_ACTORS == SELECTION_ACTORS
    assert default_select_actor("relative", "paper") == "both"
    assert default_select_actor("paper", "paper") == "online"  # the paper's: no selection at all
    assert default_select_actor("relative", "envelope") == "online"
    assert default_select_actor("relative", "paper_16k") == "online"
    assert default_select_conditions("relative", "paper") == 40
    assert default_select_conditions("paper", "paper") == 20
    assert default_select_conditions("relative", "envelope") == 20


def test_target_actor_candidates_score_the_agent_s_target_actor():
    """``actors="both"``: each candidate episode scores the online and the target actor; the
    target's score is that of an independent selector on a copy of ``agent.actor_target``, and
    the kept state is the better one's."""
    agent = constant_agent(45.0)
    with torch.no_grad():  # a target actor that differs from the online one: manual's W_df
        agent.actor_target.net[-1].weight.zero_()
        agent.actor_target.net[-1].bias.copy_(constant_agent(100.0).actor.net[-1].bias)
    sel = CheckpointSelector(ClosedLoop(), CONDS, every=1, start=1, keep_all=True, actors="both")
    assert sel.sources == ("online", "target")
    for source in sel.sources:
        sel.offer(5, agent, source)
    online, target = sel.scores
    assert (online.actor, target.actor) == ("online", "target")
    alone = CheckpointSelector(ClosedLoop(), CONDS, every=1, start=1)
    expected = alone.score(constant_agent(100.0).actor, (agent.config.obs_scale,
                           agent.config.obs_offset), (agent.config.action_low,
                                                       agent.config.action_high), 5)
    assert (target.wins, target.mean_ex_ratio) == (expected.wins, expected.mean_ex_ratio)
    assert target.mean_ex_ratio == pytest.approx(1.0)  # manual's W_df: manual's max |e_x|
    assert online.mean_ex_ratio < 0.95
    best = max(sel.scores, key=lambda s: s.key)
    kept = agent.actor if best.actor == "online" else agent.actor_target
    assert all(torch.equal(kept.state_dict()[k], v) for k, v in sel.best_actor_state.items())
    assert set(sel.candidate_states) == {(5, "online"), (5, "target")}
    assert sel.describe()["chosen_actor"] == best.actor and sel.describe()["actors"] == "both"
    # an exact tie of one episode's two actors goes to the online one
    tie = [Score(5, 3, 0.9, 3, 1.0, "target"), Score(5, 3, 0.9, 3, 1.0, "online")]
    assert max(tie, key=lambda s: s.key).actor == "online"
    with pytest.raises(ValueError, match="actors"):
        CheckpointSelector(ClosedLoop(), CONDS, every=1, start=1, actors="average")
    with pytest.raises(ValueError, match="source"):
        sel.offer(6, agent, "average")


def test_tv_train_select_actor_both_scores_two_actors_per_candidate(tmp_path, capsys):
    out = tmp_path / "both"
    assert tv_main(["train", "--episodes", "3", "--seed", "2", "--quiet", "--duration", "1.5",
                    "--select-every", "1", "--select-from", "2", "--select-actor", "both",
                    "--keep-candidates", "--out", str(out)]) == 0
    meta = json.loads((out / "config.json").read_text())["selection"]
    assert meta["actors"] == "both"
    assert [(c["episode"], c["actor"]) for c in meta["candidates"]] == [
        (2, "online"), (2, "target"), (3, "online"), (3, "target")]
    assert sorted(f.name for f in (out / "candidates").glob("*.pt")) == [
        "policy-ep0002.pt", "policy-ep0003.pt", "policy-target-ep0002.pt",
        "policy-target-ep0003.pt"]
    scores = [Score(c["episode"], c["wins"], c["mean_ex_ratio"], c["n"], c["worst_ex_ratio"],
                    c["actor"]) for c in meta["candidates"]]
    best = max(scores, key=lambda s: s.key)
    assert (meta["chosen_episode"], meta["chosen_actor"]) == (best.episode, best.actor)
    name = (f"policy-ep{best.episode:04d}.pt" if best.actor == "online"
            else f"policy-target-ep{best.episode:04d}.pt")
    chosen = load_actor(out / "candidates" / name).actor.state_dict()
    policy = load_actor(out / "policy.pt").actor.state_dict()
    assert all(torch.equal(policy[k], v) for k, v in chosen.items())
    # the training itself is the online-only run's (selection only reads the agent)
    plain = tmp_path / "online"
    assert tv_main(["train", "--episodes", "3", "--seed", "2", "--quiet", "--duration", "1.5",
                    "--select-every", "1", "--select-from", "2", "--out", str(plain)]) == 0
    finals = [load_checkpoint(d / "checkpoint.pt").agent.actor.state_dict() for d in (out, plain)]
    assert all(torch.equal(finals[0][k], v) for k, v in finals[1].items())
    returns = [[row.split(",")[1] for row in (d / "returns.csv").read_text().splitlines()]
               for d in (out, plain)]
    assert returns[0] == returns[1] and len(returns[0]) == 4
    capsys.readouterr()
    assert tv_main(["train", "--episodes", "2", "--quiet", "--objective", "paper",
                    "--select-actor", "target", "--out", str(tmp_path / "p")]) == 2
    err = capsys.readouterr().err
    assert "--select-conditions need the checkpoint selection" in err
    assert len(err.strip().splitlines()) == 1
    assert tv_main(["train", "--episodes", "2", "--quiet", "--objective", "paper",
                    "--select-conditions", "40", "--out", str(tmp_path / "p")]) == 2
    assert "need the checkpoint selection" in capsys.readouterr().err
    assert not (tmp_path / "p").exists()


def test_bounded_worst_key_puts_a_large_loss_behind_fewer_wins():
    big_loss = Score(450, wins=19, mean_ex_ratio=0.80, n=20, worst_ex_ratio=3.4)
    no_loss = Score(350, wins=17, mean_ex_ratio=0.90, n=20, worst_ex_ratio=0.95)
    also_none = Score(650, wins=17, mean_ex_ratio=0.85, n=20, worst_ex_ratio=0.99)
    scores = [big_loss, no_loss, also_none]
    assert max(scores, key=lambda s: selection_key(s, "wins")) is big_loss
    assert max(scores, key=lambda s: selection_key(s, "bounded_worst")) is also_none
    # with no candidate within the bound, bounded_worst is today's key
    over = [Score(1, 5, 1.1, 20, 1.5), Score(2, 6, 1.2, 20, 2.0)]
    assert max(over, key=lambda s: selection_key(s, "bounded_worst")).episode == 2
    assert selection_key(Score(1, 1, 0.9, 1, 1.0), "bounded_worst")[0]  # the bound is <= 1
    for key, chosen in (("wins", big_loss), ("bounded_worst", also_none)):
        sel = CheckpointSelector(None, CONDS, 1, 1, key=key)
        sel.scores = list(scores)
        assert sel.best is chosen
    with pytest.raises(ValueError):
        selection_key(big_loss, "best")
    with pytest.raises(ValueError):
        CheckpointSelector(None, CONDS, 1, 1, key="best")


def test_low_mu_selection_conditions_are_the_low_end_and_new_draws():
    low = low_mu_selection_conditions((0.4, 0.6), (80.0, 130.0), 20)
    assert len(low) == 20 and all(0.40 <= c.mu <= 0.45 and 80 <= c.v0_kmh <= 130 for c in low)
    from tv_rl_tuner.training.returns import evaluation_conditions

    low_mu_validation = {(round(mu, 6), round(v, 6))
                         for mu, v in evaluation_conditions(20, 777, (0.40, 0.45), (80.0, 130.0))}
    assert not {c.key[:2] for c in low} & low_mu_validation
    assert not {c.key for c in low} & {c.key for c in selection_conditions()}
    narrow = low_mu_selection_conditions((0.4, 0.42), (80.0, 130.0), 5)
    assert all(c.mu <= 0.42 for c in narrow)  # the band stays inside the range


def test_selector_key_and_low_mu_conditions_from_tv_train(tmp_path):
    """``tv train --select-key bounded_worst --select-conditions 4 --select-low-mu 3``: 7 scored
    conditions, the key recorded, and the chosen candidate the best under that key of the
    recorded scores."""
    out = tmp_path / "b"
    assert tv_main(["train", "--episodes", "3", "--seed", "2", "--quiet", "--duration", "1.5",
                    "--select-every", "1", "--select-from", "1", "--select-key",
                    "bounded_worst", "--select-conditions", "4", "--select-low-mu", "3",
                    "--out", str(out)]) == 0
    meta = json.loads((out / "config.json").read_text())["selection"]
    assert meta["key"] == "bounded_worst" and len(meta["conditions"]) == 7
    scores = [Score(c["episode"], c["wins"], c["mean_ex_ratio"], c["n"], c["worst_ex_ratio"])
              for c in meta["candidates"]]
    assert all(s.n == 7 for s in scores)
    best = max(scores, key=lambda s: selection_key(s, "bounded_worst"))
    assert meta["chosen_episode"] == best.episode


def test_selection_mu_range_default_is_the_study_s_only_where_it_was_measured():
    assert default_select_mu_range("paper", (0.4, 0.6)) == STUDY_SELECT_MU_RANGE["paper"]
    for preset, training in (("paper", (0.4, 0.7)), ("paper", (0.3, 0.5)),
                             ("envelope", (0.4, 0.6)), (None, (0.4, 0.6))):
        assert default_select_mu_range(preset, training) == training
    env = TorqueVectoringEnv(controller_params=load_controller_params("paper"),
                             prefetch_reference=False)
    assert make_selector(env, 50).conditions == selection_conditions(env.mu_range,
                                                                     env.v0_kmh_range)
    high = make_selector(env, 50, mu_range=(0.6, 0.7)).conditions
    assert len(high) == 20 and all(0.6 <= c.mu <= 0.7 and 80 <= c.v0_kmh <= 130 for c in high)
    with pytest.raises(ValueError, match="mu_range"):
        make_selector(env, 50, mu_range=(0.7, 0.4))
    more = make_selector(env, 50, n=40).conditions  # the default 20 first, then 20 new draws
    assert len(more) == 40 and more[:20] == make_selector(env, 50).conditions
    assert len({c.key for c in more}) == 40
    assert not {c.key for c in more} & {c.key for c in validation_conditions()}
    with pytest.raises(ValueError, match="n must be"):
        make_selector(env, 50, n=0)


def test_tv_train_paper_preset_selects_on_the_study_s_mu_range(tmp_path):
    """``tv train --controller-params paper``: the selection conditions come from μ U[0.4, 0.7]
    (recorded), some above the training range's 0.6; ``--select-mu-range 0.4,0.6`` puts them
    back in the training range."""
    base = ["train", "--controller-params", "paper", "--episodes", "2", "--seed", "3",
            "--quiet", "--duration", "1.0", "--select-every", "1", "--select-from", "2"]
    for flags, lo, hi in (((), 0.4, 0.7), (("--select-mu-range", "0.4,0.6"), 0.4, 0.6)):
        out = tmp_path / f"r{hi}"
        assert tv_main([*base, *flags, "--out", str(out)]) == 0
        config = json.loads((out / "config.json").read_text())
        assert config["select_mu_range"] == [lo, hi] and config["env"]["mu_range"] == [0.4, 0.6]
        mus = [c["mu"] for c in config["selection"]["conditions"]]
        assert all(lo <= m <= hi for m in mus) and (max(mus) > 0.6) is (hi > 0.6)


def test_selector_behind_the_shield_scores_the_shielded_runs():
    cp = load_controller_params("envelope")
    env = TorqueVectoringEnv(controller_params=cp, prefetch_reference=False)
    assert make_selector(env, 100).loop.sideslip_shield is None
    sel = make_selector(env, 100, shielded=True)
    assert sel.describe()["shielded"]
    sel.conditions = CONDS
    agent = constant_agent(45.0)
    score = sel.offer(1, agent)
    w = greedy_w(agent)
    plain, shielded = ClosedLoop(controller_params=cp), ClosedLoop(controller_params=cp)
    shielded.set_sideslip_shield()
    wins, ratios, vetoed = 0, [], 0
    for c in CONDS:
        _, m = shielded.run(c.mu, kmh_to_mps(c.v0_kmh), "paper", w_df=w)
        vetoed += shielded.shield_periods
        _, ref = plain.run(c.mu, kmh_to_mps(c.v0_kmh), "paper")
        wins += (m.max_abs_ex <= ref.max_abs_ex and m.max_abs_beta_deg <= ref.max_abs_beta_deg
                 and m.rms_ey <= ref.rms_ey and not m.terminated)
        ratios.append(m.max_abs_ex / ref.max_abs_ex)
    assert vetoed > 0  # the shield did act on these runs
    assert score.wins == wins
    assert score.mean_ex_ratio == pytest.approx(np.mean(ratios), rel=1e-12)


def test_keep_candidates_writes_every_scored_actor(tmp_path, capsys):
    out = tmp_path / "k"
    assert tv_main(["train", "--episodes", "3", "--seed", "2", "--quiet", "--duration", "1.5",
                    "--select-every", "1", "--select-from", "1", "--keep-candidates",
                    "--out", str(out)]) == 0
    meta = json.loads((out / "config.json").read_text())["selection"]
    files = sorted((out / "candidates").glob("policy-ep*.pt"))
    assert [f.name for f in files] == ["policy-ep0001.pt", "policy-ep0002.pt", "policy-ep0003.pt"]
    chosen = load_actor(out / "candidates" / f"policy-ep{meta['chosen_episode']:04d}.pt")
    policy = load_actor(out / "policy.pt")
    assert all(torch.equal(a, b) for a, b in zip(chosen.actor.state_dict().values(),
                                                  policy.actor.state_dict().values(), strict=True))
    final = load_actor(out / "candidates" / "policy-ep0003.pt")  # the last = the final actor
    ckpt = load_checkpoint(out / "checkpoint.pt")
    assert all(torch.equal(a, b) for a, b in zip(final.actor.state_dict().values(),
                                                  ckpt.agent.actor.state_dict().values(),
                                                  strict=True))
    capsys.readouterr()
    assert tv_main(["train", "--episodes", "1", "--objective", "paper", "--keep-candidates",
                    "--out", str(tmp_path / "p")]) == 2
    assert "--keep-candidates/--select-actor/--select-conditions need the checkpoint " \
        "selection" in capsys.readouterr().err
