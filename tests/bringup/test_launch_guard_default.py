"""``tv launch``'s domain-guard default (`supervisor.launch_guard`, `launch.check_inputs`): on
for ``--weights policy`` when a guard file for the inputs in use lies beside the policy, and
what the nodes are then given (`supervisor.build_children`). Real shipped files, no ROS."""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import pytest

from tv_bringup.commands.launch import add_arguments, check_inputs, unguarded_note
from tv_bringup.supervisor import build_children, launch_guard
from tv_rl_tuner.domain_guard import guard_path
from tv_rl_tuner.shipped import PAPER_REPRODUCTION_POLICY, shipped_policy


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return parser.parse_args(list(argv))


@pytest.mark.parametrize(("argv", "on"), [
    # the shipped paper policy has both guard files, the envelope one the tyre-force file only
    (("--controller-params", "paper", "--weights", "policy"), True),
    (("--controller-params", "paper", "--weights", "policy", "--inputs", "standard"), True),
    (("--controller-params", "envelope", "--weights", "policy"), True),
    (("--controller-params", "envelope", "--weights", "policy", "--inputs", "standard"), False),
    (("--controller-params", "paper", "--weights", "policy", "--no-domain-guard"), False),
    (("--controller-params", "envelope", "--weights", "policy", "--inputs", "standard",
      "--domain-guard"), True),
    (("--controller-params", "paper", "--weights", "manual"), False),
    (("--controller-params", "paper", "--weights", "ga"), False),
])
def test_guard_default_follows_the_policy_files(argv: tuple[str, ...], on: bool) -> None:
    args = _args(*argv)
    assert launch_guard(args) is on
    children = {c.name: c for c in build_children(args, Path("/tmp"))}
    tuner, ctrl = children["tuner"].parameters, children["controller"].parameters
    assert bool(tuner.get("domain_guard")) is on
    assert bool(ctrl.get("domain_guard_box")) is on
    if on:  # both halves read one file, the policy's own for these inputs when it has one
        assert tuner["domain_guard_box"] == ctrl["domain_guard_box"]
        preset = args.controller_params
        own = guard_path(shipped_policy(preset), args.inputs)
        expected = own if own.is_file() else guard_path(shipped_policy(preset))
        assert Path(tuner["domain_guard_box"]) == expected.resolve()


def test_the_paper_reproduction_runs_alone() -> None:
    """The paper's configuration (its policy has no guard file) stays the paper."""
    args = _args("--controller-params", "paper", "--weights", "policy", "--policy",
                 str(PAPER_REPRODUCTION_POLICY))
    assert not guard_path(PAPER_REPRODUCTION_POLICY).exists()
    assert not launch_guard(args)
    tuner = next(c for c in build_children(args, Path("/tmp")) if c.name == "tuner")
    assert tuner.parameters["domain_guard"] is False


def test_a_policy_of_ones_own_runs_alone_until_it_has_a_guard_file(tmp_path: Path) -> None:
    """Without a file the policy runs alone and ``tv launch`` says so in one line (and how to
    make the file); with the file (``tv guard`` writes it there) the guard is on."""
    shipped = shipped_policy("paper")
    policy = tmp_path / "mine.pt"
    shutil.copyfile(shipped, policy)
    args = _args("--controller-params", "paper", "--weights", "policy", "--policy", str(policy))
    assert check_inputs(args) is None
    assert not launch_guard(args)
    note = unguarded_note(args)
    assert note is not None and "runs alone" in note and f"tv guard {policy}" in note
    # --no-domain-guard: the same run, without the line
    alone = _args("--controller-params", "paper", "--weights", "policy", "--policy", str(policy),
                  "--no-domain-guard")
    assert check_inputs(alone) is None and unguarded_note(alone) is None
    shutil.copyfile(guard_path(shipped), guard_path(policy))
    assert launch_guard(args) and check_inputs(args) is None and unguarded_note(args) is None
    # a guard file made for another preset: refused, naming the way to run the policy alone
    shutil.copyfile(guard_path(shipped_policy("envelope")), guard_path(policy))
    problem = check_inputs(args)
    assert problem is not None and "made for controller preset" in problem
    assert "--no-domain-guard" in problem
    assert check_inputs(_args("--controller-params", "paper", "--weights", "policy", "--policy",
                              str(policy), "--no-domain-guard")) is None
