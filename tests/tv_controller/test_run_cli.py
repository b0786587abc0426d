"""`tv run` subcommand logic."""

from __future__ import annotations

import argparse
import importlib.util
import json

import numpy as np
import pytest

from tv_bringup.commands import run as run_cli


def _parse(argv):
    return run_cli.add_arguments(argparse.ArgumentParser()).parse_args(argv)


def test_run_writes_metrics_traces_plot(tmp_path, capsys):
    j, c, p = tmp_path / "m.json", tmp_path / "t.csv", tmp_path / "p.png"
    args = _parse(["--scenario", "paper", "--mu", "0.4", "--v0", "100", "--weights",
                   "100,100,100,100", "--duration", "3", "--json", str(j), "--traces", str(c),
                   "--plot", str(p)])
    assert run_cli.main(args) == 0
    out = capsys.readouterr().out
    assert "max |e_x|" in out and "100.0 km/h" in out
    doc = json.loads(j.read_text())
    assert doc["v0_kmh"] == pytest.approx(100.0) and doc["metrics"]["terminated"] is False
    data = np.genfromtxt(c, delimiter=",", names=True)
    assert len(data) == 300 and data["vx"][0] == pytest.approx(100 / 3.6)
    assert p.stat().st_size > 10_000


def test_bad_inputs_return_2(tmp_path, capsys):
    from tv_bringup.cli import main as tv  # bad input: exit 2, one line (tests/cli has them all)

    assert tv(["run", "--mu", "-1"]) == 2
    assert tv(["run", "--traces", str(tmp_path / "x.txt")]) == 2
    if importlib.util.find_spec("pyarrow") is None:
        assert tv(["run", "--traces", str(tmp_path / "x.parquet")]) == 2
        assert "pyarrow" in capsys.readouterr().err
    assert tv(["run", "--weights", "1,2,3"]) == 2
    assert "--weights" in capsys.readouterr().err


def test_no_tv_and_clipped_weights(capsys):
    assert run_cli.main(_parse(["--no-tv", "--duration", "1"])) == 0
    assert run_cli.main(_parse(["--weights", "5", "--duration", "1"])) == 0
    assert "clipped" in capsys.readouterr().err
