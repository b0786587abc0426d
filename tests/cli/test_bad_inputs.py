"""Every ``tv`` subcommand and console script on bad input: exit status 2, exactly one line on
stderr naming the input and what is wrong, no traceback (issue 15).

The tables run in this process through `tv_bringup.cli.main` (fast); a few cases, and the
console scripts (ROS nodes), run as subprocesses. ``--verbose`` shows the traceback; every
``--help`` ends with an example.
"""

from __future__ import annotations

import shutil
import struct
import subprocess
from pathlib import Path

import pytest

from tv_bringup.cli import COMMANDS
from tv_bringup.cli import main as tv
from tv_rl_tuner.shipped import shipped_policy

TIMEOUT = 60  # s per subprocess (each fails at start-up, in about a second)
ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "ros2_ws/src/tv_rl_tuner/tv_rl_tuner/policies/ddpg_envelope.pt"
#: every command names the flag of an unknown controller preset the same way
CP_NOSUCH = "--controller-params: controller parameter file "


# ----------------------------------------------------------------------------- inputs
class Files:
    """The bad (and a few good) inputs of the tables, in one folder."""

    def __init__(self, root: Path) -> None:
        from tv_bag.writer import BagWriter

        self.root = root
        self.dir = root / "a_dir"
        self.dir.mkdir()
        self.file = root / "a_file.txt"
        self.file.write_text("a file, not a folder\n")
        self.missing = root / "missing.mcap"
        self.notmcap = root / "notmcap.mcap"
        self.notmcap.write_text("hello, not MCAP\n")
        self.empty = root / "empty.mcap"
        self.empty.write_bytes(b"")
        self.good = root / "good.mcap"  # a finished MCAP file, but no tv run in it
        writer = BagWriter(self.good, chunk_size=4096)
        writer.add_channel("/tv/w_df", "tv_msgs/msg/ControlWeights", "[]")
        for i in range(500):
            payload = b"\x00\x01\x00\x00" + struct.pack("<iIQ", i, 0, i) + bytes(100)
            writer.write("/tv/w_df", payload, log_time=i + 1, publish_time=i + 1, sequence=i)
        writer.finish()
        self.trunc = root / "trunc.mcap"  # a recorder killed mid-write: no summary, cut chunk
        data = self.good.read_bytes()
        self.trunc.write_bytes(data[: len(data) // 2])
        self.corrupt = root / "corrupt.pt"
        self.corrupt.write_bytes(b"garbage, not a torch file" * 40)
        self.bad_json = root / "bad.json"
        self.bad_json.write_text("{not json")
        self.ga_out_of_range = root / "ga.json"
        self.ga_out_of_range.write_text('{"best_w_df": [1, 2, 3, 4]}')
        self.bad_yaml = root / "bad.yaml"
        self.bad_yaml.write_text("a: [1, 2\n")
        self.list_yaml = root / "list.yaml"
        self.list_yaml.write_text("[1, 2]\n")
        self.missing_yaml = root / "missing.yaml"
        self.wrong_shape, self.wrong_bounds = root / "small.pt", root / "bounds.pt"
        self._checkpoints()
        self.unguarded = root / "unguarded.pt"  # a shipped policy without its guard file
        shutil.copyfile(shipped_policy("paper"), self.unguarded)

    def _checkpoints(self) -> None:
        """A checkpoint of the wrong shape (5 observations, 3 actions) and one whose action
        range ([20, 900]) is not inside the presets' W_df bounds ([40, 1000])."""
        from tv_rl_tuner.rl.checkpoint import save_checkpoint
        from tv_rl_tuner.rl.ddpg import DDPGAgent, DDPGConfig

        small = DDPGConfig(obs_dim=5, obs_scale=(1.0,) * 5, obs_offset=(0.0,) * 5, action_dim=3,
                           buffer_size=10)
        save_checkpoint(self.wrong_shape, DDPGAgent(small), {})
        bounds = DDPGConfig(action_low=20.0, action_high=900.0, buffer_size=10)
        save_checkpoint(self.wrong_bounds, DDPGAgent(bounds), {})


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> Files:
    return Files(tmp_path_factory.mktemp("bad_inputs"))


def _table(f: Files) -> list[tuple[list[str], str]]:
    """(argv of ``tv``, a text the one line must hold) for every subcommand."""
    d, fl, out = str(f.dir), str(f.file), str(f.root / "out")
    no_summary = "no summary (unfinished recording?): run 'tv bag recover'"
    return [
        # tv
        ([], "no COMMAND"),
        (["--bogus"], "unrecognized arguments: --bogus"),
        (["nosuch"], "invalid choice: 'nosuch'"),
        # tv run
        (["run", "--mu", "5"], "--mu: 5 is out of range: must be in (0, 1.5]"),
        (["run", "--mu", "nan"], "not a finite number"),
        (["run", "--mu", "abc"], "'abc' is not a number"),
        (["run", "--v0", "-10"], "--v0"),
        (["run", "--v0", "inf"], "not a finite number"),
        (["run", "--duration", "0"], "--duration: 0 is out of range"),
        (["run", "--scenario", ""], "--scenario: must not be empty"),
        (["run", "--scenario", "nosuch"], "unknown scenario or manoeuvre 'nosuch'"),
        (["run", "--weights", "1,2"], "--weights"),
        (["run", "--vehicle-params", str(f.missing_yaml)], "not found"),
        (["run", "--vehicle-params", str(f.bad_yaml)], "not valid YAML"),
        (["run", "--controller-params", str(f.bad_yaml)],
         "--controller-params: " + str(f.bad_yaml)),
        (["run", "--controller-params", str(f.list_yaml)], "list.yaml: expected a mapping"),
        (["run", "--json", d], "--json: " + d + ": is a directory"),
        (["run", "--plot", fl + "/run.png"], "is a file, not a directory"),
        (["run", "--plot", out + "/run.gif"], "--plot must end in"),
        (["run", "--traces", out + "/t.txt"], "--traces must end in .csv or .parquet"),
        (["run", "--bogus"], "unrecognized arguments: --bogus"),
        # tv launch: everything is checked before any process starts
        (["launch", "--mu", "5"], "--mu: 5 is out of range: must be in (0, 1.5]"),
        (["launch", "--mu", "0"], "must be in (0, 1.5] (the tv_sim parameter mu)"),
        (["launch", "--mu", "nan"], "--mu: nan is not a finite number"),
        (["launch", "--v0", "500"], "--v0: 500 is out of range: must be in (0, 400]"),
        (["launch", "--duration", "-1"], "--duration"),
        (["launch", "--seed", "-1"], "--seed: -1 is out of range: must be in [0, 2147483647]"),
        (["launch", "--seed", "1.5"], "--seed: '1.5' is not an integer"),
        (["launch", "--foxglove", "70000"], "--foxglove: 70000 is out of range"),
        (["launch", "--foxglove-host", ""], "--foxglove-host: must not be empty"),
        (["launch", "--timeout", "0"], "--timeout"),
        (["launch", "--domain-guard"], "--domain-guard applies to --weights policy"),
        (["launch", "--controller-params", "nosuch"], CP_NOSUCH),
        (["launch", "--weights", "policy", "--policy", str(f.unguarded), "--domain-guard",
          "--controller-params", "paper"],
         "unguarded.guard.json beside the policy: make it with 'tv guard"),
        (["launch", "--mode", "fast"], "invalid choice: 'fast'"),
        (["launch", "--scenario", ""], "--scenario: must not be empty"),
        (["launch", "--scenario", "nosuch"], "nosuch"),
        (["launch", "--weights", "ga"], "--weights ga needs --ga"),
        (["launch", "--weights", "ga", "--ga", str(f.bad_json)], "not valid JSON"),
        (["launch", "--weights", "ga", "--ga", str(f.ga_out_of_range)], "outside [40"),
        (["launch", "--weights", "policy", "--policy", str(f.corrupt)], "--policy"),
        (["launch", "--weights", "policy", "--policy", str(f.wrong_shape)], "small.pt"),
        (["launch", "--weights", "policy", "--policy", str(f.wrong_bounds)], "bounds.pt"),
        (["launch", "--policy", d], "--policy: " + d + ": is a directory"),
        (["launch", "--policy", str(f.missing)], "no such file"),
        (["launch", "--record", d], "--record: " + d + ": is a directory"),
        (["launch", "--record", fl + "/run.mcap"], "is a file, not a directory"),
        (["launch", "--log-dir", fl], "--log-dir: " + fl + ": is a file, not a directory"),
        (["launch", "--summary-json", d], "--summary-json"),
        (["launch", "--trace", d], "--trace"),
        # tv train
        (["train"], "the following arguments are required: --out"),
        (["train", "--out", fl], "--out: " + fl + ": is a file, not a directory"),
        (["train", "--out", ""], "--out: an empty path"),
        (["train", "--out", out, "--episodes", "-1"], "--episodes"),
        (["train", "--out", out, "--episodes", "many"], "--episodes: 'many' is not an integer"),
        (["train", "--out", out, "--threads", "0"], "--threads"),
        (["train", "--out", out, "--seed", "-3"], "--seed"),
        (["train", "--out", out, "--duration", "nan"], "--duration"),
        (["train", "--out", out, "--duration", "-1", "--episodes", "1"],
         "duration must be finite and > 0"),
        (["train", "--out", out, "--reward-scale", "0"], "--reward-scale"),
        (["train", "--out", out, "--huber-delta", "0"], "--huber-delta"),
        (["train", "--out", out, "--objective", "paper", "--huber-delta", "3"],
         "--huber-delta applies to the Huber critic loss"),
        (["train", "--out", out, "--noise-sigma", "-1"], "--noise-sigma"),
        (["train", "--out", out, "--population", "0"], "--population: '0' must be >= 1"),
        (["train", "--out", out, "--population-workers", "0"], "--population-workers"),
        (["train", "--out", out, "--population", "2", "--objective", "paper"],
         "--population needs the checkpoint selection"),
        (["train", "--out", out, "--reward-weights", "1,2"], "--reward-weights"),
        (["train", "--out", out, "--objective", "nosuch"], "--objective"),
        (["train", "--out", out, "--mu-range", "0.6,0.4"], "--mu-range: expected LO <= HI"),
        (["train", "--out", out, "--v0-range", "80"], "--v0-range: expected LO,HI"),
        (["train", "--out", out, "--mu-range", "0,0.5", "--episodes", "1"],
         "mu_range must be a finite (low, high) with 0 < low"),
        (["train", "--out", out, "--action-range", "30,160"],
         "--action-range 30,160 must satisfy 40 <= LO < HI <= 1000"),
        (["train", "--out", out, "--action-range", "40,90"],
         "must hold the actor's initial W_df 100 strictly inside"),
        (["train", "--out", out, "--action-range", "40,nan"], "not a finite number"),
        (["train", "--out", out, "--action-range", "40,160", "--init", str(f.corrupt)],
         "--action-range applies to a fresh online training only"),
        (["train", "--out", out, "--offline", str(f.missing)], "--offline"),
        (["train", "--out", out, "--offline", d], "is a directory"),
        (["train", "--out", out, "--offline", str(f.bad_json)], "not a transition dataset"),
        (["train", "--out", out, "--init", str(f.corrupt), "--episodes", "1"],
         "not a tv checkpoint: " + str(f.corrupt)),
        (["train", "--out", out, "--init", str(f.wrong_shape), "--episodes", "1"],
         "observation dim 5, expected 9"),
        (["train", "--out", out, "--controller-params", "nosuch"], CP_NOSUCH),
        # tv ga
        (["ga"], "required: --out"),
        (["ga", "--out", d], "--out: " + d + ": is a directory"),
        (["ga", "--out", out + ".json", "--generations", "0"], "--generations"),
        (["ga", "--out", out + ".json", "--population", "-1"], "--population"),
        (["ga", "--out", out + ".json", "--mutation-probability", "2"], "not in [0, 1]"),
        (["ga", "--out", out + ".json", "--mutation-probability", "nan"], "not a finite"),
        (["ga", "--out", out + ".json", "--termination-penalty", "-5"], "--termination-penalty"),
        (["ga", "--out", out + ".json", "--seed", "x"], "--seed"),
        (["ga", "--out", out + ".json", "--cost-weights", "a,b,c"], "--cost-weights"),
        (["ga", "--out", out + ".json", "--controller-params", "nosuch"], CP_NOSUCH),
        # tv eval
        (["eval", "--policy", str(f.corrupt)], "not a tv checkpoint: " + str(f.corrupt)),
        (["eval", "--no-policy", "--domain-guard"], "--domain-guard needs a policy"),
        (["eval", "--policy", str(f.notmcap)], "not a tv checkpoint"),
        (["eval", "--policy", str(f.wrong_shape)], "observation dim 5, expected 9"),
        (["eval", "--policy", str(f.wrong_bounds)], "trained for W_df in [20, 900]"),
        (["eval", "--policy", d], "is a directory"),
        (["eval", "--policy", str(f.missing)], "no such file"),
        (["eval", "--no-policy", "--ga", str(f.bad_json)], "--ga: GA result"),
        (["eval", "--no-policy", "--ga", str(f.ga_out_of_range)], "outside [40"),
        (["eval", "--no-policy", "--json", d], "--json"),
        (["eval", "--no-policy", "--plots", fl], "--plots: " + fl + ": is a file"),
        (["eval", "--no-policy", "--reward-csv", str(f.missing)], "--reward-csv"),
        (["eval", "--no-policy", "--grid", "huge"], "invalid choice: 'huge'"),
        (["eval", "--no-policy", "--controller-params", str(f.bad_yaml)],
         "--controller-params: " + str(f.bad_yaml) + ": not valid YAML"),
        # tv guard
        (["guard", str(f.corrupt)], "not a tv checkpoint"),
        (["guard", str(f.wrong_bounds)], "trained for W_df"),
        (["guard", str(f.corrupt) + ".nope"], "no such file"),
        (["guard", str(SHIPPED), "--margin", "-1"], "--margin must be in [0, 10)"),
        (["guard", str(SHIPPED), "--runs", "0"], "--runs"),
        (["guard", str(SHIPPED), "--controller-params", "nosuch"], CP_NOSUCH),
        (["guard", str(SHIPPED), "--out", d], "--out"),
        (["guard", str(SHIPPED), "--hold", "-1"], "--hold: '-1' must be >= 0"),
        (["guard", str(SHIPPED), "--hold", "101"], "--hold: '101' must be <= 100"),
        (["guard", str(SHIPPED), "--hold", "one"], "--hold"),
        # tv handling
        (["handling", "--policy", str(f.corrupt)], "not a tv checkpoint"),
        (["handling", "--policy", str(f.wrong_bounds)], "trained for W_df"),
        (["handling", "--vehicle", str(f.missing_yaml)], "not found"),
        (["handling", "--vehicle", ""], "--vehicle: must not be empty"),
        (["handling", "--sideslip-shield"], "--sideslip-shield needs --policy"),
        (["handling", "--controller-params", "nosuch"], CP_NOSUCH),
        (["handling", "--json", d], "--json"),
        (["handling", "--plots", fl], "--plots"),
        # tv sweep (checked before Ray starts)
        (["sweep"], "required: --out"),
        (["sweep", "--out", fl], "--out"),
        (["sweep", "--out", ""], "--out: an empty path"),
        (["sweep", "--out", out, "--seeds", "x"], "--seeds"),
        (["sweep", "--out", out, "--grid", "bogus=1,2"], "--grid"),
        (["sweep", "--out", out, "--grid", "action_range=40,130"],
         "end it with ';': 'action_range=40,130;'"),
        (["sweep", "--out", out, "--cpus", "0"], "--cpus"),
        (["sweep", "--out", out, "--episodes", "-1"], "--episodes"),
        # tv bag: a truncated recording says the same in every subcommand
        (["bag"], "required: SUBCOMMAND"),
        (["bag", "bogus"], "invalid choice: 'bogus'"),
        (["bag", "info"], "required: RUN.mcap"),
        (["bag", "info", str(f.notmcap)], "notmcap.mcap: not an MCAP file"),
        (["bag", "info", str(f.trunc)], no_summary),
        (["bag", "info", str(f.empty)], "empty file"),
        (["bag", "info", str(f.missing)], "missing.mcap: no such file"),
        (["bag", "info", d], "is a directory"),
        (["bag", "eval", str(f.trunc)], no_summary),
        (["bag", "eval", str(f.notmcap)], "not an MCAP file"),
        (["bag", "eval", str(f.good)], "good.mcap: no control steps recorded"),
        (["bag", "eval", str(f.good), "--json", d], "--json"),
        (["bag", "dataset", str(f.trunc), "--out", out + ".npz"], no_summary),
        (["bag", "dataset", str(f.good), "--out", out + ".npz"], "no transitions: "),
        (["bag", "dataset", str(f.good), "--out", d], "--out"),
        (["bag", "dataset", str(f.good)], "required: --out"),
        (["bag", "play", str(f.trunc)], no_summary),
        (["bag", "play", str(f.notmcap)], "not an MCAP file"),
        (["bag", "play", str(f.good), "--rate", "0"], "--rate"),
        (["bag", "play", str(f.good), "--rate", "nan"], "--rate"),
        (["bag", "play", str(f.good), "--wait-subscribers", "-1"], "--wait-subscribers"),
        (["bag", "play", str(f.good), "--topics", ""], "--topics"),
        (["bag", "recover", str(f.notmcap)], "not an MCAP file"),
        (["bag", "recover", str(f.empty)], "empty file"),
        (["bag", "recover", str(f.missing)], "no such file"),
        (["bag", "recover", d], "is a directory"),
        (["bag", "recover", str(f.trunc), "-o", d], "--output"),
        (["bag", "recover", str(f.trunc), "-o", str(f.trunc)], "the output must differ"),
        # tv bench
        (["bench"], "required: BENCH"),
        (["bench", "nosuch"], "invalid choice: 'nosuch'"),
        (["bench", "plant", "--bogus"], "unrecognized arguments: --bogus"),
    ]


def test_every_subcommand_has_a_table(files: Files) -> None:
    covered = {argv[0] for argv, _ in _table(files) if argv and argv[0] in COMMANDS}
    assert covered == set(COMMANDS)
    bag = {argv[1] for argv, _ in _table(files) if argv[:1] == ["bag"] and len(argv) > 1}
    assert {"info", "play", "eval", "dataset", "recover"} <= bag


def test_bad_inputs_in_process(files: Files, capsys: pytest.CaptureFixture[str],
                               monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(files.root)  # a case that wrote anything would write it here
    monkeypatch.setenv("TV_ROOT", str(ROOT))  # tv bench finds benchmarks/ there
    failures = []
    for argv, text in _table(files):
        rc = tv(argv)
        err = capsys.readouterr().err
        lines = [line for line in err.splitlines() if line.strip()]
        prog = f"tv {argv[0]}" if argv and argv[0] in COMMANDS else "tv:"
        if (rc != 2 or len(lines) != 1 or "Traceback" in err or text not in lines[0]
                or not lines[0].startswith(prog)):
            failures.append(f"tv {' '.join(argv)} -> {rc}: {err!r} (wanted {text!r})")
    assert not failures, "\n".join(failures)
    assert not (files.root / "out").exists() and not (files.root / "out.json").exists()


def test_launch_started_nothing(files: Files, capsys: pytest.CaptureFixture[str]) -> None:
    """A bad tv launch returns before it creates a log folder or starts a node."""
    logs = files.root / "launch-logs"
    assert tv(["launch", "--mu", "5", "--log-dir", str(logs)]) == 2
    assert tv(["launch", "--weights", "policy", "--policy", str(files.corrupt),
               "--log-dir", str(logs)]) == 2
    assert tv(["launch", "--scenario", "nosuch", "--log-dir", str(logs)]) == 2
    capsys.readouterr()
    assert not logs.exists()


def test_verbose_shows_the_traceback(files: Files, capsys: pytest.CaptureFixture[str]) -> None:
    for argv in (["--verbose", "eval", "--policy", str(files.corrupt)],
                 ["eval", "--verbose", "--policy", str(files.corrupt)],
                 ["--verbose", "run", "--vehicle-params", str(files.bad_yaml)],
                 ["--verbose", "bag", "eval", str(files.good)]):
        assert tv(argv) == 2
        err = capsys.readouterr().err
        assert "Traceback" in err, argv
        assert err.strip().splitlines()[-1].startswith("tv "), err


def test_help_lists_commands_and_ends_with_an_example(capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    with pytest.raises(SystemExit) as exit_:
        tv(["--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    for name, (_module, line) in COMMANDS.items():
        assert f"  {name:<9} {line}" in text
    start = text.splitlines().index("getting started:")
    assert len(text.splitlines()[start + 1:]) == 3
    for argv in [[c] for c in COMMANDS] + [["bag", s] for s in
                                            ("info", "play", "eval", "dataset", "recover")]:
        with pytest.raises(SystemExit) as exit_:
            tv([*argv, "--help"])
        assert exit_.value.code == 0
        lines = capsys.readouterr().out.rstrip().splitlines()
        assert lines[-1].lstrip().startswith("tv " + argv[0]), (argv, lines[-3:])
        assert lines[-2].startswith("example") or lines[-1].startswith("example"), argv


# ----------------------------------------------------------------------------- subprocesses
def _subprocess_table(f: Files) -> list[tuple[list[str], str]]:
    """(argv, a text of the one line); a ``--verbose`` case ends with that line after the
    traceback."""
    return [
        (["tv", "bag", "info", str(f.notmcap)], "tv bag info: "),
        (["tv", "eval", "--policy", str(f.corrupt)], "tv eval: --policy: not a tv checkpoint"),
        (["tv", "launch", "--mu", "5"], "must be in (0, 1.5]"),
        (["tv_sim", "--ros-args", "-p", "mu:=5.0"], "tv_sim: "),
        (["tv_sim", "--ros-args", "--params-file", str(f.missing_yaml)], "missing.yaml"),
        (["tv_sim", "--bogus"], "tv_sim: unrecognized arguments: --bogus"),
        (["tv_sim", "--verbose", "--ros-args", "-p", f"vehicle:={f.missing_yaml}"],
         "tv_sim: vehicle parameter file not found"),
        (["tv_controller", "--ros-args", "-p", "preset:=nosuch"], "nosuch.yaml not found"),
        (["tv_tuner", "--ros-args", "-p", "mode:=policy", "-p", f"policy_path:={f.corrupt}"],
         "corrupt.pt"),
        (["tv_recorder", "--ros-args", "-p", f"output:={f.file}/run.mcap"], "tv_recorder: "),
        (["tv_player", "--ros-args", "-p", f"input:={f.trunc}"], "no summary"),
        (["tv_foxglove", "--ros-args", "-p", "port:=70000"], "port"),
    ]


def test_bad_inputs_as_processes(files: Files) -> None:
    """The console scripts (and the tv command once more) as a user starts them, all at once."""
    table = _subprocess_table(files)
    for argv, _ in table:
        assert shutil.which(argv[0]), f"{argv[0]} is not on PATH (source scripts/env.sh)"
    procs = [subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                              text=True, cwd=files.root) for argv, _ in table]
    failures = []
    for (argv, text), proc in zip(table, procs, strict=True):
        try:
            _, err = proc.communicate(timeout=TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
            failures.append(f"{' '.join(argv)}: still running after {TIMEOUT} s")
            continue
        lines = [line for line in err.splitlines() if line.strip()]
        verbose = "--verbose" in argv
        ok = (proc.returncode == 2 and bool(lines) and text in lines[-1]
              and ("Traceback" in err) == verbose and (verbose or len(lines) == 1))
        if not ok:
            failures.append(f"{' '.join(argv)} -> {proc.returncode}: {err!r} (wanted {text!r})")
    assert not failures, "\n".join(failures)


def test_ranges_read_from_the_node_sources_are_the_declared_ones() -> None:
    """`tv_bringup.node_params` reads the nodes' Param declarations from their source (no
    import at start-up); they must equal the imported declarations."""
    from tv_bringup.node_params import NODE_MODULES, declared_literals, node_specs

    for node in NODE_MODULES:
        imported = node_specs(node)
        read = declared_literals(node)
        assert read and set(read) <= set(imported), node
        for name, spec in read.items():
            want = imported[name]
            assert (spec.default, spec.low, spec.high, tuple(spec.choices)) == (
                want.default, want.low, want.high, tuple(want.choices)), (node, name)
    assert declared_literals("tv_sim")["mu"].high == 1.5
