"""The ``driver`` observation (beyond the paper): the driver's inputs δ, T̄_ff, dT̄_ff/dt in the
entries of ψ, X, Y — built by the loops, read by the tuners that were trained on it, refused where
it is not built (the tuner node, standard inputs, offline datasets)."""

import math

import numpy as np
import pytest

from tv_controller.closed_loop import BatchClosedLoop, ClosedLoop
from tv_controller.observation import (
    DRIVER_SLOTS,
    driver_features,
    layout_names,
    with_layout,
)
from tv_sim.manoeuvres import make_manoeuvre

MU, V0 = 0.5, 27.0


def _expected_driver(t: float, dt: float) -> tuple[float, float, float]:
    """δ, mean T_ff and its backward rate of the paper manoeuvre at time t, from the manoeuvre
    itself (not the loop's sampled sequences)."""
    m = make_manoeuvre("paper")
    delta, tff = m(t)
    _, prev = m(t - dt)
    rate = 0.0 if t == 0 else (float(np.mean(tff)) - float(np.mean(prev))) / dt
    return float(delta), float(np.mean(tff)), rate


def test_driver_features_by_hand():
    # the paper's torque ramp 0 → 150 N m over 2–3 s: 150 N m/s; δ = 1° sin(2π 0.2 (t − 1))
    delta, t, rate = driver_features(0.01, [75.0] * 4, [73.5] * 4, 0.01)
    assert (delta, t) == (0.01, 75.0)
    assert rate == pytest.approx(150.0, rel=1e-12)
    assert driver_features(0.0, [1.0, 2.0, 3.0, 6.0], None, 0.01) == (0.0, 3.0, 0.0)
    assert layout_names("driver")[5] == "delta" and layout_names("pose")[5] == "psi"
    with pytest.raises(ValueError, match="unknown observation layout"):
        layout_names("nosuch")
    with pytest.raises(ValueError, match="needs the driver's inputs"):
        with_layout(np.zeros(9), "driver")


def test_the_loops_table_equals_the_step_by_step_features():
    """The loops read the episode's `driver_table`; the nodes compute `driver_features` step by
    step: the same numbers, bit for bit (the lockstep graph's equality rests on it)."""
    from tv_controller.observation import driver_table

    cl = ClosedLoop()
    cl.reset(0.45, 30.0, "paper")
    table = driver_table(cl.delta_seq, cl.tff_seq, cl.dt_control)
    for k in range(cl.n_steps + 1):
        prev = None if k == 0 else cl.tff_seq[k - 1]
        assert tuple(table[k]) == driver_features(cl.delta_seq[k], cl.tff_seq[k], prev,
                                                  cl.dt_control)


def test_loop_observation_in_the_driver_layout():
    """Same run, same trace; the observation differs from the pose layout's in entries 5, 7, 8
    only, and those equal the paper manoeuvre's inputs at the observation's time."""
    pose, drv = ClosedLoop(), ClosedLoop()
    drv.set_observation_layout("driver")
    obs_p = [pose.reset(MU, V0, "paper")]
    obs_d = [drv.reset(MU, V0, "paper")]
    while not pose.done:
        obs_p.append(pose.run_agent_period([60.0, 300.0, 150.0, 100.0]).observation)
        obs_d.append(drv.run_agent_period([60.0, 300.0, 150.0, 100.0]).observation)
    np.testing.assert_array_equal(pose.trace().error, drv.trace().error)
    keep = [i for i in range(9) if i not in DRIVER_SLOTS]
    dt = pose.dt_control
    for j, (p, d) in enumerate(zip(obs_p, obs_d, strict=True)):
        np.testing.assert_array_equal(p[keep], d[keep])
        t = min(j * pose.steps_per_agent, pose.n_steps) * dt
        np.testing.assert_allclose(d[list(DRIVER_SLOTS)], _expected_driver(t, dt),
                                   rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(d, with_layout(p, "driver", d[list(DRIVER_SLOTS)]))
    ramp = obs_d[5]  # t = 2.5 s, in the 0 → 150 N m ramp
    assert ramp[7] == pytest.approx(75.0) and ramp[8] == pytest.approx(150.0)
    assert ramp[5] == pytest.approx(math.radians(math.sin(2 * math.pi * 0.2 * 1.5)))


def test_batch_loop_equals_single_loops_in_the_driver_layout():
    mus, v0s = np.array([0.4, 0.6]), np.array([25.0, 33.0])
    batch = BatchClosedLoop()
    batch.set_observation_layout("driver")
    ob = batch.reset(mus, v0s, "paper")
    singles = []
    for mu, v0 in zip(mus, v0s, strict=True):
        cl = ClosedLoop()
        cl.set_observation_layout("driver")
        singles.append((cl, cl.reset(mu, v0, "paper")))
    for _ in range(6):
        np.testing.assert_array_equal(ob, np.stack([o for _, o in singles]))
        ob = batch.run_agent_period([80.0] * 4).observation
        singles = [(cl, cl.run_agent_period([80.0] * 4).observation) for cl, _ in singles]


class _Recorder:
    """A tuner-like schedule that records what it is shown."""

    def __init__(self, layout: str) -> None:
        self.observation_layout = layout
        self.seen: list[np.ndarray] = []

    def __call__(self, _j: int, obs: np.ndarray) -> np.ndarray:
        self.seen.append(obs.copy())
        return np.full(4, 100.0)


def test_run_feeds_a_schedule_its_layout_and_restores_the_loops():
    loop = ClosedLoop()
    rec = _Recorder("driver")
    loop.run(MU, V0, "paper", w_df=rec)
    assert loop.observation_layout == "pose"
    t = 5 * loop.steps_per_agent * loop.dt_control
    np.testing.assert_allclose(rec.seen[5][list(DRIVER_SLOTS)],
                               _expected_driver(t, loop.dt_control), atol=1e-9)
    plain = _Recorder("pose")
    loop.run(MU, V0, "paper", w_df=plain)
    state = loop.trace().state[5 * loop.steps_per_agent]  # vx, vy, ψ, r, X, Y, …
    np.testing.assert_array_equal(plain.seen[5][[5, 7, 8]], state[[2, 4, 5]])


def _driver_policy(tmp_path):
    from tv_rl_tuner.env.spaces import observation_scale
    from tv_rl_tuner.rl.checkpoint import save_actor
    from tv_rl_tuner.rl.ddpg import DDPGAgent, DDPGConfig

    agent = DDPGAgent(DDPGConfig(obs_scale=observation_scale("driver"), seed=3))
    return save_actor(tmp_path / "driver.pt", agent), agent


def test_tuners_read_the_driver_layout_and_evaluate_feeds_it(tmp_path):
    """A driver policy's tuners say so; `run_tuner` (what tv eval, the selection and the
    validation scripts run) gives it the driver layout: its W_df equal the actor's on the
    driver-layout observations of a step-by-step run."""
    from tv_rl_tuner.evaluation.evaluate import EvalCondition, run_tuner
    from tv_rl_tuner.tuners import DeployedPolicyTuner, PolicyTuner, schedule

    path, _ = _driver_policy(tmp_path)
    tuner = PolicyTuner.from_checkpoint(path)
    assert tuner.observation_layout == "driver"
    assert DeployedPolicyTuner.from_checkpoint(path).observation_layout == "driver"
    assert not DeployedPolicyTuner.from_checkpoint(path).reads_pose
    assert schedule(tuner).observation_layout == "driver"
    loop = ClosedLoop()
    trace, _ = run_tuner(loop, tuner, EvalCondition(MU, 100.0))
    step = ClosedLoop()
    step.set_observation_layout("driver")
    obs = step.reset(MU, 100.0 / 3.6, "paper")
    while not step.done:
        obs = step.run_agent_period(tuner(obs)).observation
    np.testing.assert_array_equal(trace.error, step.trace().error)
    wrong = ClosedLoop()  # the same actor on ψ, X, Y: other weights
    obs = wrong.reset(MU, 100.0 / 3.6, "paper")
    while not wrong.done:
        obs = wrong.run_agent_period(tuner(obs)).observation
    assert not np.array_equal(trace.error, wrong.trace().error)


def test_training_checks_the_actor_against_the_environment():
    from tv_rl_tuner.env.spaces import observation_scale
    from tv_rl_tuner.rl.ddpg import DDPGConfig
    from tv_rl_tuner.training.online import check_observation_match, train

    check_observation_match(observation_scale("driver"), "driver")
    check_observation_match(observation_scale("no_pose"), "pose")
    with pytest.raises(ValueError, match="driver layout"):
        check_observation_match(observation_scale("paper"), "driver")
    with pytest.raises(ValueError, match="pose layout"):
        train(DDPGConfig(obs_scale=observation_scale("driver")), 1, 0,
              env_kwargs={"duration": 1.0, "objective": "paper"})
    res = train(DDPGConfig(obs_scale=observation_scale("driver"), learning_starts=1), 2, 0,
                env_kwargs={"duration": 1.0, "objective": "paper",
                            "observation_layout": "driver"})
    assert len(res.records) == 2 and res.env_settings["observation_layout"] == "driver"


def test_standard_input_observer_builds_the_driver_layout():
    """On standard inputs the tuner's observer (`StandardObserver`, in `StandardInputLoop` and
    the tuner node) gives the driver entries of the manoeuvre, and the other entries of the
    pose layout's run."""
    from tv_controller.standard_loop import StandardInputLoop

    loop = StandardInputLoop()
    rec, plain = _Recorder("driver"), _Recorder("pose")
    loop.run(MU, V0, "paper", w_df=rec, duration=4.0)
    loop.run(MU, V0, "paper", w_df=plain, duration=4.0)
    keep = [i for i in range(9) if i not in DRIVER_SLOTS]
    for j in range(len(rec.seen)):
        t = j * loop.steps_per_agent * loop.dt_control
        np.testing.assert_allclose(rec.seen[j][list(DRIVER_SLOTS)],
                                   _expected_driver(t, loop.dt_control), atol=1e-9)
        np.testing.assert_array_equal(rec.seen[j][keep], plain.seen[j][keep])
    assert rec.seen[5][8] == pytest.approx(150.0)  # in the ramp at 2.5 s


def test_tv_train_matches_the_actor_to_the_data_it_learns_from(tmp_path):
    """Offline: the dataset's layout (`tv bag dataset --observation-layout`) must be the actor's
    (--observation or --init); online: an --init actor of the other layout is refused, and
    without --observation a resumed run keeps its actor's variant."""
    import json
    import subprocess
    import sys

    from tv_rl_tuner.env.spaces import observation_scale
    from tv_rl_tuner.rl.checkpoint import save_checkpoint
    from tv_rl_tuner.rl.ddpg import DDPGAgent, DDPGConfig

    rng = np.random.default_rng(0)
    n = 80
    rows = {"obs": rng.normal(size=(n, 9)), "action": rng.uniform(40, 1000, (n, 4)),
            "reward": rng.normal(size=n), "next_obs": rng.normal(size=(n, 9)),
            "terminated": np.zeros(n, bool), "truncated": np.zeros(n, bool)}
    pose, drv = tmp_path / "pose.npz", tmp_path / "driver.npz"
    np.savez(pose, **rows)  # an older dataset: no layout, the pose's
    np.savez(drv, **rows, observation_layout=np.array("driver"))
    tv = [sys.executable, "-m", "tv_bringup.cli", "train"]

    def run(*args):
        return subprocess.run([*tv, *args], capture_output=True, text=True, timeout=300)

    res = run("--offline", str(pose), "--observation", "driver", "--out", str(tmp_path / "a"))
    assert res.returncode == 2 and "holds the pose layout" in res.stderr, res.stderr
    driver_ckpt = save_checkpoint(tmp_path / "d.pt", DDPGAgent(DDPGConfig(
        obs_scale=observation_scale("driver"))))
    res = run("--offline", str(pose), "--init", str(driver_ckpt), "--out", str(tmp_path / "b"))
    assert res.returncode == 2 and "reads the driver observation layout" in res.stderr
    res = run("--offline", str(drv), "--updates", "5", "--out", str(tmp_path / "c"))
    assert res.returncode == 0, res.stderr  # the default follows the dataset: driver
    cfg = json.loads((tmp_path / "c" / "config.json").read_text())
    assert cfg["observation_layout"] == "driver"
    assert tuple(cfg["ddpg"]["obs_scale"]) == observation_scale("driver")
    res = run("--offline", str(pose), "--updates", "5", "--out", str(tmp_path / "e"))
    assert res.returncode == 0, res.stderr  # ... and for a pose dataset: no_pose
    ckpt = save_checkpoint(tmp_path / "c.pt", DDPGAgent(DDPGConfig(
        obs_scale=observation_scale("no_pose"))))
    res = run("--init", str(ckpt), "--observation", "driver", "--episodes", "1",
              "--out", str(tmp_path / "f"))
    assert res.returncode == 2 and "environment gives the driver layout" in res.stderr, \
        res.stderr
    out = tmp_path / "resumed"
    res = run("--init", str(ckpt), "--episodes", "1", "--duration", "1", "--select-every", "0",
              "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert json.loads((out / "config.json").read_text())["env"]["observation_layout"] == "pose"


def test_sweep_evaluates_a_driver_run_in_its_layout(tmp_path):
    """`tv sweep`'s eval returns of a run come from an environment in the run's own layout."""
    import subprocess
    import sys

    from tv_controller.params import load_controller_params
    from tv_rl_tuner.training.offline import load_agent
    from tv_rl_tuner.training.online import make_env
    from tv_rl_tuner.training.returns import evaluate_returns, evaluation_conditions, greedy
    from tv_rl_tuner.training.sweep import evaluate_run

    run = tmp_path / "run"
    res = subprocess.run([sys.executable, "-m", "tv_bringup.cli", "train", "--episodes", "2",
                          "--select-every", "0", "--quiet", "--out", str(run)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    got = evaluate_run(run)["eval_returns"]
    agent = load_agent(run / "checkpoint.pt")
    conds = evaluation_conditions()

    def returns(layout):
        return evaluate_returns(greedy(agent), conds, make_env({
            "controller_params": load_controller_params("envelope"),
            "observation_layout": layout}))

    assert got == returns("driver")
    assert got != returns("pose")
