"""tv sweep: seeds, grids, folders and summaries (pure); a tiny sweep on a local Ray runtime with
every key of summary.json; a failing run recorded while the others finish; resume; the same run
alone and inside a sweep gives identical returns; a real ``ray start --head`` cluster joined with
``--address`` and stopped alone. No Ray process outlives these tests (checked at the end).

One local Ray runtime (2 CPUs) serves every in-process sweep of this module; runs are 3 short
episodes (``--episodes 3``: 90 agent steps, 20 gradient steps).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from tv_bringup.cli import main as tv_main
from tv_bringup.commands.sweep import tv_train
from tv_rl_tuner.training.sweep import (
    CONFIG_KEYS,
    RESULT_FILE,
    RUN_KEYS,
    RunSpec,
    expand,
    finished_result,
    format_table,
    json_value,
    parse_grid_item,
    parse_seeds,
    read_progress,
    run_one,
    setting_dirname,
    summarize,
)

pytestmark = pytest.mark.graph  # starts a Ray runtime (processes): not in the fast suite

MARK = "TV_SWEEP_TEST_MARK"  # every process this module starts inherits it
TRAIN = ["--episodes", "3"]
GRID = ["--grid", "reward_scale=1e-5,1e-4"]


# ----------------------------------------------------------------------------- helpers
def marked_pids(value: str, name: str = MARK) -> list[int]:
    """Live processes (not this one) whose environment holds ``name=value``."""
    needle = f"{name}={value}".encode()
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            with open(f"/proc/{entry}/environ", "rb") as fh:
                env = fh.read().split(b"\0")
        except OSError:
            continue
        if needle in env:
            pids.append(int(entry))
    return pids


def wait_gone(value: str, timeout_s: float, name: str = MARK) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while (left := marked_pids(value, name)) and time.monotonic() < deadline:
        time.sleep(0.2)
    return left


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def sweep(*argv: str) -> tuple[int, str, str]:
    """``tv sweep ARGV`` in this process: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = tv_main(["sweep", *argv])
    return rc, out.getvalue(), err.getvalue()


def train_returns(run_dir: str | Path) -> list[str]:
    with open(Path(run_dir) / "returns.csv", newline="") as fh:
        return [row["return"] for row in csv.DictReader(fh)]  # repr() text: exact


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def ray_marker():
    """A unique marker in the environment of every process started from here on; at the end,
    no process holding it may be left (Ray runtimes, workers, the test cluster)."""
    value = uuid.uuid4().hex
    os.environ[MARK] = value
    yield value
    del os.environ[MARK]
    left = wait_gone(value, 20.0)
    for pid in left:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
    assert not left, f"processes outlived the tests: {left}"


@pytest.fixture(scope="module")
def local_ray(ray_marker):
    """One local Ray runtime (2 CPUs) for the module, started and stopped by tv sweep's own
    `ray_runtime`; tv sweep uses a runtime its process already runs."""
    from tv_rl_tuner.training.sweep_ray import ray_runtime

    with ray_runtime(None, 2) as cpus:
        yield cpus


@pytest.fixture(scope="module")
def tiny(local_ray, tmp_path_factory):
    """2 settings × 2 seeds × 3 episodes."""
    out = tmp_path_factory.mktemp("sweep") / "tiny"
    t0 = time.perf_counter()
    rc, stdout, stderr = sweep("--seeds", "0-1", *GRID, *TRAIN, "--out", str(out), "--quiet")
    return {"rc": rc, "out": out, "stdout": stdout, "stderr": stderr,
            "wall_s": time.perf_counter() - t0,
            "summary": json.loads((out / "summary.json").read_text())}


@pytest.fixture
def restore_torch_threads():
    import torch

    n = torch.get_num_threads()
    yield
    torch.set_num_threads(n)


# ----------------------------------------------------------------------------- pure
def test_parse_seeds():
    assert parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert parse_seeds("7") == [7]
    assert parse_seeds("0,3, 7") == [0, 3, 7]
    assert parse_seeds("0-2,5") == [0, 1, 2, 5]
    for bad, why in [("4-0", "downwards"), ("a", "not a seed"), ("-1", "not a seed"),
                     ("1,1", "twice"), ("0-2,2", "twice"), ("", "not a seed")]:
        with pytest.raises(ValueError, match=why):
            parse_seeds(bad)


def test_parse_grid_item_and_values():
    assert parse_grid_item("reward_scale=1e-5,1e-4") == ("reward_scale", ["1e-5", "1e-4"])
    assert parse_grid_item("--reward-weights=10,5,5;10,0,5") == (
        "reward_weights", ["10,5,5", "10,0,5"])
    assert parse_grid_item("action_range=40,130;") == ("action_range", ["40,130"])
    assert parse_grid_item("action_range=40,130;40,300;") == ("action_range", ["40,130", "40,300"])
    for bad, why in [("reward_scale", "KEY=V1"), ("=1", "KEY=V1"), ("x=1,,2", "empty"),
                     ("x=1;;", "empty"), ("x=;", "empty"),
                     ("x=1,1", "twice"), ("9x=1", "not an option")]:
        with pytest.raises(ValueError, match=why):
            parse_grid_item(bad)
    assert json_value("1e-4") == 1e-4 and json_value("650") == 650
    assert json_value("10,5,5") == [10, 5, 5] and json_value("paper") == "paper"


def test_expand_product_order_and_folders(tmp_path):
    specs = expand([("a", ["1", "2"]), ("b", ["x", "y/z"])], [3, 0], tmp_path,
                   fixed_args=["--episodes", "5"])
    assert len(specs) == 8
    assert [(s.setting, s.seed) for s in specs[:3]] == [
        ((("a", "1"), ("b", "x")), 3), ((("a", "1"), ("b", "x")), 0),
        ((("a", "1"), ("b", "y/z")), 3)]
    assert specs[0].argv() == ["--episodes", "5", "--a=1", "--b=x", "--seed", "3", "--out",
                               specs[0].dir, "--quiet"]
    assert specs[0].dir == str(tmp_path / "a=1+b=x" / "seed-3")
    assert specs[0].config == {"a": 1, "b": "x"} and specs[0].label == "a=1 b=x"
    assert len({s.dir for s in specs}) == 8  # one folder per run
    unsafe = setting_dirname((("init", "runs/x/c.pt"),))
    assert "/" not in unsafe and unsafe.startswith("init=runs_x_c.pt-")
    assert expand([], [0], tmp_path)[0].dir == str(tmp_path / "default" / "seed-0")


def test_summary_statistics_and_table(tmp_path):
    specs = expand([("k", ["1", "2"])], [0, 1, 2], tmp_path)
    results = {}
    for spec, ret in zip(specs, [-1.0, -2.0, -6.0, -5.0, None, None], strict=True):
        status = "ok" if ret is not None else "failed"
        results[spec.run_id] = {"config": spec.config, "seed": spec.seed, "status": status,
                                "error": None if ret is not None else "ValueError: x",
                                "eval_return": ret, "max_abs_ex": None, "dir": spec.dir}
    del results[specs[-1].run_id]  # not run (yet)
    s = summarize(specs, results, sweep={"seeds": [0, 1, 2]})
    assert [r["seed"] for r in s["runs"]] == [0, 1, 2, 0, 1]
    c1, c2 = s["configs"]
    assert c1["config"] == {"k": 1} and c1["n_ok"] == 3 and c1["n_failed"] == 0
    assert c1["eval_return_mean"] == -3.0 and c1["eval_return_median"] == -2.0
    assert c1["eval_return_std"] == pytest.approx(((4 + 1 + 9) / 2) ** 0.5)
    assert c2["n_ok"] == 1 and c2["n_failed"] == 1 and c2["eval_return_std"] is None
    table = format_table(s)
    assert "k=1" in table and "-3 ± 2.65" in table and "k=2" in table


def test_run_one_records_failure_and_keeps_going(tmp_path):
    spec = RunSpec((("k", "v"),), 0, str(tmp_path / "r"))

    def boom(argv, on_episode):
        on_episode(1, -5.0)
        raise RuntimeError("boom\nsecond line")

    res = run_one(spec, boom)
    assert res["status"] == "failed" and res["error"] == "RuntimeError: boom"
    assert res["eval_return"] is None and res["max_abs_ex"] is None
    assert json.loads((tmp_path / "r" / RESULT_FILE).read_text())["status"] == "failed"
    assert read_progress(spec.dir)["episode"] == 1
    assert finished_result(spec) is None  # a failed run is run again on resume

    def interrupted(argv, on_episode):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_one(spec, interrupted)
    assert not (tmp_path / "r" / RESULT_FILE).exists()


@pytest.mark.parametrize("argv, flag", [
    (["--grid", "reward_scale"], "--grid"),
    (["--grid", "bogus=1,2"], "--grid"),
    (["--grid", "seed=1,2"], "--grid"),
    (["--grid", "reward_scale=abc"], "--grid"),
    (["--grid", "reward_weights=1,2"], "--grid"),
    (["--seeds", "4-0"], "--seeds"),
    (["--seeds", "x"], "--seeds"),
    (["--cpus", "0"], "--cpus"),
    (["--address", "nowhere"], "--address"),
    (["--bogus", "1"], "--bogus"),
    (["--seed", "3"], "--seed"),
    (["--episodes", "many"], "--episodes"),
])
def test_bad_input_exits_2_naming_the_flag(tmp_path, argv, flag):
    rc, stdout, stderr = sweep(*argv, "--out", str(tmp_path / "o"))
    lines = stderr.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and flag in lines[0], stderr
    assert lines[0].startswith("tv sweep: ")
    assert not (tmp_path / "o").exists()


def test_out_must_not_be_a_file(tmp_path):
    f = tmp_path / "f.json"
    f.write_text("{}")
    rc, _, stderr = sweep("--out", str(f))
    assert rc == 2 and "--out" in stderr and len(stderr.strip().splitlines()) == 1


def test_address_without_a_cluster_exits_2(tmp_path):
    rc, _, stderr = sweep("--address", f"127.0.0.1:{free_port()}", "--out", str(tmp_path / "o"),
                          "--quiet")
    assert rc == 2 and "--address" in stderr.strip().splitlines()[-1]


# ----------------------------------------------------------------------------- on Ray
def test_tiny_sweep_writes_every_summary_key(tiny):
    assert tiny["rc"] == 0, tiny["stderr"]
    s = tiny["summary"]
    assert len(s["runs"]) == 4 and len(s["configs"]) == 2
    for run in s["runs"]:
        assert set(RUN_KEYS) <= set(run)
        assert run["status"] == "ok" and run["error"] is None
        assert isinstance(run["eval_return"], float)
        assert len(run["max_abs_ex"]) == 14 and {"mu0.4_v100", "mu0.7_v100", "mu0.4_v130",
                                                  "ood"} <= set(run["max_abs_ex"])
        assert all(v > 0 for v in run["max_abs_ex"].values())
        d = Path(run["dir"])
        assert d.parent.parent == tiny["out"]
        for name in ("checkpoint.pt", "policy.pt", "returns.csv", "config.json", "eval.json",
                     "train.log", "result.json"):
            assert (d / name).is_file(), name
        assert len(train_returns(d)) == 3
        rows = json.loads((d / "eval.json").read_text())["conditions"]
        policy_rows = [r for r in rows if r["tuner"] == "DDPG"]
        assert len(policy_rows) == 14 and len(rows) > 14  # evaluate adds reference rows
        assert sorted(r["max_abs_ex"] for r in policy_rows) == sorted(run["max_abs_ex"].values())
        assert read_progress(d)["episode"] == 3  # the last episode reached the progress file
        command = json.loads((d / "config.json").read_text())["command"]
        assert command.startswith("tv train --episodes 3 --reward-scale=")
        # a population's members train in turn in a sweep: it already runs one run per CPU
        assert command.endswith(" --population-workers 1")
    assert [r["config"] for r in s["runs"]] == [{"reward_scale": 1e-5}] * 2 + [
        {"reward_scale": 1e-4}] * 2
    assert [r["seed"] for r in s["runs"]] == [0, 1, 0, 1]
    for c in s["configs"]:
        assert set(CONFIG_KEYS) <= set(c) and c["n_ok"] == 2
        assert c["eval_return_std"] is not None
    assert s["complete"] is True and s["sweep"]["seeds"] == [0, 1]
    assert "reward_scale=1e-5" in tiny["stdout"] and "mean ± std" in tiny["stdout"]


def test_same_run_alone_and_in_a_sweep_identical(tiny, tmp_path, restore_torch_threads):
    in_sweep = tiny["summary"]["runs"][3]  # reward_scale=1e-4, seed 1: the sweep's last run
    spec = RunSpec((("reward_scale", "1e-4"),), 1, str(tmp_path / "alone"),
                   ("--episodes", "3", "--reward-scale=1e-4"))
    alone = run_one(spec, tv_train)  # in this process, no Ray, nothing before it
    assert alone["status"] == "ok", alone["error"]
    assert train_returns(spec.dir) == train_returns(in_sweep["dir"])
    assert alone["eval_return"] == in_sweep["eval_return"]
    assert alone["eval_returns"] == in_sweep["eval_returns"]
    assert alone["max_abs_ex"] == in_sweep["max_abs_ex"]
    # and the seeds differ from each other
    assert train_returns(tiny["summary"]["runs"][2]["dir"]) != train_returns(spec.dir)


def test_failing_run_is_recorded_and_the_others_finish(local_ray, tmp_path):
    out = tmp_path / "fail"
    rc, stdout, stderr = sweep("--seeds", "0", "--grid", "duration=-1,15", "--episodes", "1",
                               "--out", str(out))
    assert rc == 1
    assert "FAILED duration=-1 seed 0: ValueError: duration must be" in stderr  # progress lines
    assert "ok 1 failed 1 running 0" in stderr  # the bar's last state
    s = json.loads((out / "summary.json").read_text())
    bad, good = s["runs"]
    assert bad["config"] == {"duration": -1} and bad["status"] == "failed"
    assert "duration must be finite and > 0" in bad["error"]
    assert bad["eval_return"] is None and bad["max_abs_ex"] is None
    assert "Traceback" in (Path(bad["dir"]) / "train.log").read_text()
    assert good["status"] == "ok" and isinstance(good["eval_return"], float)
    assert [c["n_ok"] for c in s["configs"]] == [0, 1]
    assert "1 of 2 runs failed" in stderr


def test_resume_skips_finished_runs(tiny, tmp_path):
    out = tmp_path / "resumed"
    shutil.copytree(tiny["out"], out)
    runs = tiny["summary"]["runs"]
    redo = out / Path(runs[1]["dir"]).relative_to(tiny["out"])
    (redo / RESULT_FILE).unlink()
    kept = {p: p.stat().st_mtime_ns for p in out.glob("*/seed-*/" + RESULT_FILE)}
    assert len(kept) == 3
    argv = ["--seeds", "0-1", *GRID, *TRAIN, "--out", str(out), "--quiet"]
    rc, _, stderr = sweep(*argv)
    assert rc == 0 and "3 already finished, 1 to run" in stderr
    assert {p: p.stat().st_mtime_ns for p in kept} == kept  # not run again
    s = json.loads((out / "summary.json").read_text())
    assert [r["status"] for r in s["runs"]] == ["ok"] * 4
    assert s["runs"][1]["dir"] == str(redo)
    assert s["runs"][1]["eval_return"] == runs[1]["eval_return"]  # reproducible, too
    # everything finished: nothing to run, no Ray needed
    rc, _, stderr = sweep(*argv)
    assert rc == 0 and "4 already finished, 0 to run" in stderr
    # other options are another sweep: nothing is skipped
    rc, _, stderr = sweep("--seeds", "0", "--grid", "reward_scale=1e-5", "--episodes", "2",
                          "--out", str(tmp_path / "other"), "--quiet")
    assert rc == 0 and "0 already finished, 1 to run" in stderr


def test_cluster_joined_with_address_and_stopped_alone(local_ray, tmp_path):
    """``ray start --head`` on 127.0.0.1, ``tv sweep --address``, then that cluster only is
    stopped (SIGTERM to its ``ray start --block``; its processes, found by a marker of their
    own, are gone); the module's local runtime still works."""
    import ray

    tmp = Path(f"/tmp/tvray-{uuid.uuid4().hex[:8]}")  # short: Ray's socket paths must fit
    tmp.mkdir()
    (tmp / "token").write_text(uuid.uuid4().hex + uuid.uuid4().hex)
    mark = uuid.uuid4().hex
    env = {**os.environ, "TV_SWEEP_TEST_CLUSTER": mark, "RAY_AUTH_MODE": "token",
           "RAY_AUTH_TOKEN_PATH": str(tmp / "token"), "RAY_GRACEFUL_SHUTDOWN_DRAIN_TIMEOUT_S": "0"}
    port = free_port()
    log = open(tmp / "head.log", "w")
    head = subprocess.Popen(
        [str(Path(sys.executable).with_name("ray")), "start", "--head", "--block",
         "--node-ip-address", "127.0.0.1", "--port", str(port), "--num-cpus", "2",
         "--disable-usage-stats", "--include-dashboard=false", "--temp-dir", str(tmp),
         "--dashboard-port", str(free_port()), "--dashboard-agent-listen-port", str(free_port())],
        env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while "Ray runtime started" not in (tmp / "head.log").read_text():
            assert head.poll() is None and time.monotonic() < deadline, (
                (tmp / "head.log").read_text()[-2000:])
            time.sleep(0.2)
        out = tmp_path / "cluster"
        proc = subprocess.run(
            [sys.executable, "-m", "tv_bringup.cli", "sweep", "--address", f"127.0.0.1:{port}",
             "--seeds", "0", "--episodes", "2", "--out", str(out), "--quiet"],
            env=env, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr[-3000:]
        s = json.loads((out / "summary.json").read_text())
        assert [r["status"] for r in s["runs"]] == ["ok"] and s["sweep"]["address"].endswith(
            f":{port}")
        assert marked_pids(mark, "TV_SWEEP_TEST_CLUSTER")  # the cluster is still up
    finally:
        head.send_signal(signal.SIGTERM)  # `ray stop` would stop every Ray of this user
        try:
            head.wait(timeout=30)
        finally:
            left = wait_gone(mark, 15.0, "TV_SWEEP_TEST_CLUSTER")
            with contextlib.suppress(OSError):
                os.killpg(head.pid, signal.SIGKILL)
            for pid in left:
                with contextlib.suppress(OSError):
                    os.kill(pid, signal.SIGKILL)
            log.close()
            shutil.rmtree(tmp, ignore_errors=True)
    assert not left, f"the cluster's processes outlived its stop: {left}"
    assert ray.is_initialized()
    assert ray.get(ray.remote(lambda: 41).remote()) == 41  # the local runtime is untouched
