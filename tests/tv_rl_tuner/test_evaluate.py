"""Evaluation (SPEC §7): tuners, `tv eval --grid tiny`, tables, JSON and figures."""

import argparse
import dataclasses
import json

import numpy as np
import pytest

from tv_bringup.commands import evaluate as eval_cli
from tv_common.units import kmh_to_mps
from tv_controller.closed_loop import ClosedLoop
from tv_controller.params import RECOMMENDED_PRESET, load_controller_params
from tv_rl_tuner.evaluation.evaluate import (
    ROW_KEYS,
    beats_manual,
    evaluate,
    format_tables,
    make_grid,
    run_tuner,
)
from tv_rl_tuner.evaluation.plots import moving_average, plot_reward_curve, save_figure
from tv_rl_tuner.rl.checkpoint import save_checkpoint
from tv_rl_tuner.rl.ddpg import DDPGAgent, DDPGConfig
from tv_rl_tuner.tuners import (
    ConstantTuner,
    GAResultError,
    ManualTuner,
    PolicyTuner,
    load_ga_result,
)

GA_W = [300.0, 900.0, 150.0, 600.0]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    agent = DDPGAgent(DDPGConfig(buffer_size=100, seed=0))  # randomly initialised actor
    return save_checkpoint(tmp_path_factory.mktemp("ckpt") / "ddpg.pt", agent, {"seed": 0})


@pytest.fixture()
def ga_json(tmp_path):
    path = tmp_path / "ga.json"
    path.write_text(json.dumps({"best_w_df": GA_W, "best_cost": 1.0}))
    return path


def _parse(argv):
    parser = argparse.ArgumentParser()
    eval_cli.add_arguments(parser)
    return parser.parse_args(argv)


def test_tv_eval_tiny_grid_writes_json_tables_and_pngs(tmp_path, checkpoint, ga_json, capsys):
    out, figs = tmp_path / "eval.json", tmp_path / "figs"
    args = _parse(
        [
            "--policy",
            str(checkpoint),
            "--ga",
            str(ga_json),
            "--json",
            str(out),
            "--plots",
            str(figs),
            "--grid",
            "tiny",
        ]
    )
    assert eval_cli.main(args) == 0
    rows = json.loads(out.read_text())["conditions"]
    # tiny grid: (0.4, 100) [μ table], (0.4, 80) [v0 table], OOD — × DDPG, GA, manual, no TV
    assert len(rows) == 12
    for row in rows:
        assert tuple(row) == ROW_KEYS
        assert isinstance(row["terminated"], bool)
        assert row["tuner"] in ("DDPG", "GA", "manual", "no_tv")
        assert row["objective_name"] == "relative"
        assert all(row[k] is not None for k in ROW_KEYS) or (
            row["terminated"] and row["objective"] is not None)
    # the relative objective of the manual run is its e_x term alone: Σ_j (max_j|e_x| / M_x)²,
    # at most one per period and exactly one in the period of the episode's peak (+ 50 for the
    # period in which it spins)
    for row in rows:
        if row["tuner"] == "manual":
            assert 1.0 <= row["objective"] - 50.0 * row["terminated"] <= 30.0
    conds = {(r["mu"], r["v0_kmh"], r["scenario"]) for r in rows}
    assert conds == {(0.4, 100.0, "paper"), (0.4, 80.0, "paper"), (0.3, 80.0, "ood")}
    pngs = sorted(figs.glob("*.png"))
    names = {p.name for p in pngs}
    for case in ("mu0.4_v100", "ood"):
        for kind in ("wdf", "torques", "forces", "ex", "P"):
            assert f"{case}_{kind}.png" in names
    assert all(p.stat().st_size > 1000 for p in pngs)
    text = capsys.readouterr().out
    for label in (
        "| DDPG |",
        "| GA |",
        "| manual |",
        "| DDPG/manual |",
        "| GA/manual |",
        "| μ | 0.4 |",
        "| v0 km/h | 80 |",
    ):
        assert label in text
    # the GA row is the GA result's constant W_df
    ga_row = next(r for r in rows if r["tuner"] == "GA" and r["v0_kmh"] == 80.0)
    # with tv eval's default controller preset, the recommended one
    cp = load_controller_params(RECOMMENDED_PRESET)
    _, ref = ClosedLoop(controller_params=cp).run(0.4, kmh_to_mps(80.0), "paper", w_df=GA_W)
    assert ga_row["max_abs_ex"] == ref.max_abs_ex and ga_row["mean_P"] == ref.mean_P


def test_tv_eval_without_policy_and_bad_inputs(tmp_path, ga_json, capsys):
    out = tmp_path / "eval.json"
    assert (
        eval_cli.main(
            _parse(["--no-policy", "--ga", str(ga_json), "--json", str(out), "--grid", "tiny"])
        )
        == 0
    )
    assert {r["tuner"] for r in json.loads(out.read_text())["conditions"]} == {
        "GA", "manual", "no_tv"}
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    from tv_bringup.cli import main as tv  # bad input: exit 2, one line (tests/cli has them all)

    assert tv(["eval", "--policy", str(bad), "--grid", "tiny"]) == 2
    assert "not a tv checkpoint" in capsys.readouterr().err
    assert tv(["eval", "--no-policy", "--ga", str(tmp_path / "nope.json")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_tables_ratios_match_rows(ga_json):
    ev = evaluate([load_ga_result(ga_json), ManualTuner()], make_grid("tiny"))
    text = format_tables(ev)
    g = ev.grid
    ga, man = ev.get(g.v0_conditions()[0], "GA"), ev.get(g.v0_conditions()[0], "manual")
    ratio = ga.metrics.max_abs_ex / man.metrics.max_abs_ex
    assert f"| GA/manual | {ratio:.2f} |" in text
    assert f"| manual | {man.metrics.max_abs_ex:.0f}" in text
    assert "DDPG" not in text
    assert "† terminated" in text and "yes" in text  # the OOD runs terminate


def test_policy_tuner_deterministic_bounded_and_applied_per_agent_step(checkpoint):
    tuner = PolicyTuner.from_checkpoint(checkpoint)
    obs = np.random.default_rng(0).normal(size=(5, 9)) * [500, 500, 500, 30, 1, 0.1, 0.1, 300, 5]
    w1, w2 = tuner.batch(obs), tuner.batch(obs)
    np.testing.assert_array_equal(w1, w2)
    assert w1.shape == (5, 4) and np.all((w1 >= 40) & (w1 <= 1000))
    np.testing.assert_allclose(tuner(obs[0]), w1[0], rtol=1e-6)  # float32 BLAS: batch-size rounding
    loop = ClosedLoop()
    cond = make_grid("tiny").base()
    trace, _ = run_tuner(loop, tuner, cond)
    obs0 = ClosedLoop().reset(cond.mu, kmh_to_mps(cond.v0_kmh), "paper")
    np.testing.assert_allclose(trace.w_df[0], tuner(obs0))
    per = loop.steps_per_agent
    assert np.all(trace.w_df[:per] == trace.w_df[0])  # held over the agent period
    assert not np.allclose(trace.w_df[per:], trace.w_df[0])  # and changes with the observation


def test_constant_and_manual_tuners():
    assert ManualTuner()(np.zeros(9)).tolist() == [100.0] * 4
    c = ConstantTuner(GA_W)
    assert c.constant and c.batch(np.zeros((3, 9))).shape == (3, 4)
    with pytest.raises(ValueError):
        ConstantTuner([1.0, 2.0])


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("{not json", "not valid JSON"),
        ('{"best_cost": 1}', "lacks the key 'best_w_df'"),
        ('{"best_w_df": [1, 2, 3]}', "4 finite numbers"),
        ('{"best_w_df": [100, 100, 100, 5000]}', "outside"),
    ],
)
def test_load_ga_result_errors(tmp_path, content, match):
    path = tmp_path / "ga.json"
    path.write_text(content)
    with pytest.raises(GAResultError, match=match):
        load_ga_result(path)


def test_reward_curve_png(tmp_path):
    csv = tmp_path / "returns.csv"
    ret = -1e6 + 1e4 * np.arange(40)
    csv.write_text(
        "episode,return,sigma\n" + "".join(f"{i + 1},{r},{30.0}\n" for i, r in enumerate(ret))
    )
    png = plot_reward_curve(csv, tmp_path / "curve.png", window=5)
    assert png.stat().st_size > 1000
    np.testing.assert_allclose(moving_average(np.array([1.0, 3.0, 5.0, 7.0]), 2), [1, 2, 4, 6])


def test_save_figure_replaces_atomically_and_a_failed_write_keeps_the_old_file(tmp_path):
    """`save_figure` (every figure's writer): a real PNG in a folder it makes, no temporary
    file left; a figure that fails to render leaves the previous PNG as it was, and no
    temporary file either."""
    import matplotlib.pyplot as plt

    png = tmp_path / "sub" / "fig.png"
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    assert save_figure(fig, png) == png
    before = png.read_bytes()
    assert before[:8] == b"\x89PNG\r\n\x1a\n"
    from matplotlib.artist import Artist

    class Broken(Artist):
        def draw(self, renderer):
            raise RuntimeError("cannot draw")

    bad = plt.figure()
    bad.add_artist(Broken())
    with pytest.raises(RuntimeError, match="cannot draw"):
        save_figure(bad, png)
    assert png.read_bytes() == before
    assert sorted(p.name for p in png.parent.iterdir()) == ["fig.png"]
    assert not plt.fignum_exists(bad.number)


def test_validation_conditions_are_training_draws_disjoint_from_the_test_grid():
    from tv_rl_tuner.env.environment import MU_RANGE, V0_KMH_RANGE
    from tv_rl_tuner.evaluation.evaluate import make_grid, validation_conditions
    from tv_rl_tuner.training.returns import evaluation_conditions

    conds = validation_conditions()
    assert len(conds) == 20 and len({(c.mu, c.v0_kmh) for c in conds}) == 20
    assert [(c.mu, c.v0_kmh) for c in conds[:10]] == evaluation_conditions(10, 12_345)
    assert all(MU_RANGE[0] <= c.mu <= MU_RANGE[1] and V0_KMH_RANGE[0] <= c.v0_kmh
               <= V0_KMH_RANGE[1] and c.scenario == "paper" for c in conds)
    test = {(c.mu, c.v0_kmh) for c in make_grid("paper").conditions()}
    assert not test & {(c.mu, c.v0_kmh) for c in conds}


def test_beats_manual_needs_all_three_and_no_spin():
    """The validation win rule: ≤ manual on max |e_x|, max |β| and RMS e_y, not terminated."""
    _, manual = ClosedLoop().run(0.5, 27.8, "paper")
    assert beats_manual(manual, manual)  # a tie is a win
    for field, worse in (("max_abs_ex", 1.0), ("max_abs_beta_deg", 1e-6), ("rms_ey", 1e-9)):
        m = dataclasses.replace(manual, **{field: getattr(manual, field) + worse})
        assert not beats_manual(m, manual), field
        assert beats_manual(manual, m), field
    assert not beats_manual(dataclasses.replace(manual, terminated=True), manual)


def test_shielded_rows_run_behind_the_sideslip_shield():
    """``evaluate(shielded=...)`` runs exactly those tuners behind the shield: the row equals a
    shielded ClosedLoop's run, the others are untouched; a name not evaluated is refused."""
    from tv_rl_tuner.tuners import ConstantTuner

    cp = load_controller_params("envelope")
    low = ConstantTuner([40.0] * 4, name="low")
    loop = ClosedLoop(controller_params=cp)
    ev = evaluate([low, ManualTuner()], make_grid("tiny"), loop=loop, shielded=["low"])
    plain = evaluate([low, ManualTuner()], make_grid("tiny"), loop=loop)
    ref = ClosedLoop(controller_params=cp)
    ref.set_sideslip_shield()
    for cond in ev.grid.conditions():
        _, m = ref.run(cond.mu, kmh_to_mps(cond.v0_kmh), cond.scenario, w_df=[40.0] * 4)
        assert ev.get(cond, "low").metrics.max_abs_beta_deg == m.max_abs_beta_deg
        assert ev.get(cond, "manual").metrics == plain.get(cond, "manual").metrics
    # the shield changed something somewhere on this grid (else the test shows nothing)
    assert any(ev.get(c, "low").metrics != plain.get(c, "low").metrics
               for c in ev.grid.conditions())
    with pytest.raises(ValueError, match="shielded tuners"):
        evaluate([ManualTuner()], make_grid("tiny"), shielded=["DDPG"])


@pytest.mark.parametrize(("flags", "shielded"), [
    ([], ["DDPG"]),                                   # envelope: on by default
    (["--no-sideslip-shield"], []),
    (["--controller-params", "paper", "--policy", "PAPER"], []),   # paper: off by default
    (["--controller-params", "paper", "--policy", "PAPER", "--sideslip-shield"], ["DDPG"]),
])
def test_tv_eval_sideslip_shield_default_follows_the_preset(tmp_path, flags, shielded):
    from tv_rl_tuner.shipped import shipped_policy

    out = tmp_path / "eval.json"
    flags = [str(shipped_policy("paper")) if f == "PAPER" else f for f in flags]
    args = _parse([*flags, "--no-ga", "--grid", "tiny", "--json", str(out)])
    assert eval_cli.main(args) == 0
    assert json.loads(out.read_text())["sideslip_shield"] == shielded


def test_shield_defaults_per_preset():
    from tv_controller.sideslip_shield import shield_by_default, shield_flag, shield_on

    assert shield_by_default("envelope") and shield_by_default("/x/envelope.yaml")
    assert not shield_by_default("paper") and not shield_by_default(None)
    assert shield_on("auto", "envelope") and not shield_on("auto", "paper")
    assert shield_on("enabled", "paper") and not shield_on("disabled", "envelope")
    with pytest.raises(ValueError, match="not one of"):
        shield_on("on", "envelope")
    # a command's flag: given wins; else on where a policy runs with envelope
    assert shield_flag(None, "envelope") and not shield_flag(None, "envelope", applies=False)
    assert shield_flag(True, "paper") and not shield_flag(False, "envelope")
    assert not shield_flag(None, "paper")


@pytest.mark.parametrize(("flags", "record"), [(["--domain-guard"], "deployed_paper.json"),
                                               ([], "deployed_paper_alone.json")])
def test_tv_eval_domain_guard_equals_what_the_graph_deploys(tmp_path, flags, record):
    """``tv eval --controller-params paper --domain-guard`` runs the shipped policy behind both
    halves of its guard in-process; on the 13 test conditions and the OOD case its max |e_x|,
    max |β| and RMS e_y equal those the lockstep node graph gave with ``tv launch``'s defaults
    (`scripts/deployed_check.py`, ``docs/study/deployed_paper.json``: behind the guard, as the
    policy has its file), and without the flag those of the policy alone (``--no-domain-guard``,
    ``deployed_paper_alone.json``). If the shipped policy changes, rerun deployed_check.py."""
    from pathlib import Path

    from tv_bringup.cli import main as tv

    out = tmp_path / "eval.json"
    assert tv(["eval", "--controller-params", "paper", "--no-ga", *flags,
               "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["domain_guard"] == (["DDPG"] if flags else [])
    rows = {(r["mu"], r["v0_kmh"], r["scenario"]): r for r in doc["conditions"]
            if r["tuner"] == "DDPG"}
    study = Path(__file__).resolve().parents[2] / "docs/study" / record
    graph = json.loads(study.read_text())["rows"]["test"]
    assert len(graph) == 14
    for g in graph:
        r = rows[(g["mu"], g["v0_kmh"], g["kind"])]
        for key in ("max_abs_ex", "max_abs_beta_deg", "rms_ey"):
            # tv eval runs the torch actor, the tuner node the numpy one: their weights agree
            # to ~1e-7 (test_numpy_actor.py), the metrics here to ~1e-6
            assert r[key] == pytest.approx(g[key], rel=1e-5), (g["case"], key)
        assert r["terminated"] == g["terminated"]
    # the guard acted on this table (μ 0.4 / 130 km/h): the two files differ there
    guarded = json.loads((study.parent / "deployed_paper.json").read_text())["rows"]["test"]
    alone = json.loads((study.parent / "deployed_paper_alone.json").read_text())["rows"]["test"]
    assert any(a["max_abs_ex"] != b["max_abs_ex"] for a, b in zip(guarded, alone, strict=True))
