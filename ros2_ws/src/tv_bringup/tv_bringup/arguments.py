"""argparse ``type=`` helpers shared by the ``tv`` subcommands: clear error texts, and nothing
heavier than argparse imported until an option is parsed (``tv COMMAND --help`` stays fast)."""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from tv_rl_tuner.env.reward import ErrorWeights

#: what the controller and the tuner read (``tv launch --inputs``, ``tv guard --inputs``): the
#: nodes' `tv_controller.standard_inputs.INPUTS`, here without importing ROS messages
INPUTS = ("vehicle_state", "standard")
#: ``tv guard --steer-box``: `tv_controller.observation_box.STEP_BOX_ENTRIES`'s keys, here
#: without importing numpy
STEER_BOXES = ("none", "angle", "angle_rate")


def error_weights_arg(text: str) -> ErrorWeights:
    """argparse ``type=`` for ``--reward-weights`` / ``--cost-weights``: ``"WX,WY,WMZ"`` →
    validated error weights (`tv_rl_tuner.env.reward.parse_error_weights`)."""
    from tv_rl_tuner.env.reward import parse_error_weights

    try:
        return parse_error_weights(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def objective_terms_arg(text: str) -> tuple[float, float, float]:
    """argparse ``type=`` for ``--objective-terms``: ``"BETA,EY,MARGIN"`` → validated terms of
    the relative objective (`tv_rl_tuner.env.objective.parse_objective_terms`)."""
    from tv_rl_tuner.env.objective import parse_objective_terms

    try:
        return parse_objective_terms(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def range_arg(text: str) -> tuple[float, float]:
    """argparse ``type=`` for ``--mu-range`` / ``--v0-range``: ``"LO,HI"`` → two finite numbers
    with LO <= HI."""
    parts = [t.strip() for t in text.split(",")]
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected LO,HI (two numbers), got {text!r}")
    lo, hi = (_number(t) for t in parts)
    if lo > hi:
        raise argparse.ArgumentTypeError(f"expected LO <= HI, got {text!r}")
    return (lo, hi)


# ------------------------------------------------------------------ numbers and strings
def _number(text: str, kind: type = float) -> float:
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def finite_float(text: str) -> float:
    """argparse ``type=``: a finite number (no NaN, no infinity)."""
    return _number(text)


def positive_float(text: str) -> float:
    """argparse ``type=``: a finite number > 0."""
    value = _number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return value


def nonnegative_float(text: str) -> float:
    """argparse ``type=``: a finite number >= 0."""
    value = _number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return value


def probability(text: str) -> float:
    """argparse ``type=``: a number in [0, 1]."""
    value = _number(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"{text!r} is not in [0, 1]")
    return value


def positive_int(text: str) -> int:
    """argparse ``type=``: an integer >= 1."""
    value = int(_number(text, int))
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 1")
    return value


def nonnegative_int(text: str) -> int:
    """argparse ``type=``: an integer >= 0."""
    value = int(_number(text, int))
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return value


def nonempty(text: str) -> str:
    """argparse ``type=``: a string that is not empty or blank."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    return text


# ------------------------------------------------------------------ paths
def _path(text: str) -> Path:
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path")
    return Path(text)


def _file_in_the_way(path: Path) -> Path | None:
    """The first existing ancestor of ``path`` that is a file, not a directory (None: none)."""
    for parent in path.parents:
        if parent.exists():
            return parent if not parent.is_dir() else None
    return None


def input_file(text: str) -> Path:
    """argparse ``type=``: an existing, readable file (not a directory)."""
    path = _path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{path}: is a directory, not a file")
    if not path.exists():
        raise argparse.ArgumentTypeError(f"{path}: no such file")
    if not os.access(path, os.R_OK):
        raise argparse.ArgumentTypeError(f"{path}: not readable (permission denied)")
    return path


def input_dir(text: str) -> Path:
    """argparse ``type=``: an existing directory."""
    path = _path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{path}: is a file, not a directory")
    if not path.exists():
        raise argparse.ArgumentTypeError(f"{path}: no such directory")
    return path


def output_file(text: str) -> Path:
    """argparse ``type=``: a file to write (missing folders are created): not a directory, and
    no file where a folder of its path should be."""
    path = _path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{path}: is a directory, not a file")
    blocker = _file_in_the_way(path)
    if blocker is not None:
        raise argparse.ArgumentTypeError(f"{path}: {blocker} is a file, not a directory")
    return path


def output_dir(text: str) -> Path:
    """argparse ``type=``: a directory to write into (created if missing): not a file."""
    path = _path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{path}: is a file, not a directory")
    blocker = _file_in_the_way(path)
    if blocker is not None:
        raise argparse.ArgumentTypeError(f"{path}: {blocker} is a file, not a directory")
    return path


def recording(text: str) -> Path:
    """argparse ``type=``: a finished MCAP recording (`tv_bag.reader.check_recording`)."""
    return _mcap(text, finished=True)


def mcap_file(text: str) -> Path:
    """argparse ``type=``: an MCAP file, finished or not (for ``tv bag recover``)."""
    return _mcap(text, finished=False)


def _mcap(text: str, finished: bool) -> Path:
    from tv_bag.reader import RecordingError, check_recording

    path = input_file(text)
    try:
        check_recording(path, finished=finished)
    except RecordingError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return path


# ------------------------------------------------------------------ controller presets
def add_controller_params(parser: argparse.ArgumentParser, what: str) -> None:
    """``--controller-params NAME`` of a command (``what``: the runs it sets, for the help),
    default the recommended preset (`tv_controller.params.RECOMMENDED_PRESET`)."""
    from tv_controller.params import RECOMMENDED_PRESET

    parser.add_argument("--controller-params", type=nonempty, default=RECOMMENDED_PRESET,
                        metavar="NAME",
                        help=f"controller preset (envelope, paper, paper_16k) or YAML path {what} "
                        f"(default: {RECOMMENDED_PRESET}, the recommended; paper: the paper's "
                        "controller, bit for bit)")


def controller_params(name_or_path: object, flag: str = "--controller-params") -> object:
    """The `tv_controller.params.ControllerParams` of a preset name or YAML file; a `CliError`
    naming ``flag`` for an unknown preset, a missing file or a bad value (one message for every
    command)."""
    from tv_bringup.errors import CliError
    from tv_controller.params import load_controller_params

    try:
        return load_controller_params(name_or_path)
    except (FileNotFoundError, ValueError) as exc:
        raise CliError(f"{flag}: {exc}") from exc


# ------------------------------------------------------------------ checkpoints
def load_policy(path: Path, controller_params: object = None, flag: str = "--policy") -> object:
    """The `tv_rl_tuner.tuners.PolicyTuner` of checkpoint ``path``; a `CliError` naming ``flag``
    for a file that is not a tv checkpoint, has the wrong shape, or whose action range (``tv
    train --action-range``) is not inside the W_df bounds of ``controller_params`` (a
    `ControllerParams`, None: not checked)."""
    from tv_bringup.errors import CliError, reading
    from tv_rl_tuner.tuners import PolicyTuner

    with reading(path, flag):
        tuner = PolicyTuner.from_checkpoint(path)
    if controller_params is not None:
        lo, hi = controller_params.w_df_min, controller_params.w_df_max
        if not float(lo) <= float(tuner.low) < float(tuner.high) <= float(hi):
            raise CliError(f"{flag} {path}: the policy was trained for W_df in "
                           f"[{tuner.low:g}, {tuner.high:g}], the controller preset bounds "
                           f"W_df to [{lo:g}, {hi:g}]: train it with that preset")
    return tuner


def training_env(policy: Path) -> dict:
    """`tv_rl_tuner.domain_guard.training_distribution` of ``policy``; a `CliError` for a
    config.json that is not JSON."""
    from tv_bringup.errors import CliError
    from tv_rl_tuner.domain_guard import training_distribution

    try:
        return training_distribution(policy)
    except ValueError as exc:
        raise CliError(str(exc)) from exc


def guard_boxes(policy_path: Path, tuner: object, controller_params: object,
                preset_name: str) -> object:
    """The `tv_rl_tuner.domain_guard.GuardBoxes` of a policy: its ``POLICY.guard.json`` when
    that was made with controller preset ``preset_name``, else calibrated now on the policy's
    training distribution (`training_env`, as ``tv guard`` does; 4–7 s, said on stderr); a
    malformed file is a `CliError`."""
    import sys

    from tv_bringup.errors import CliError
    from tv_rl_tuner.domain_guard import GuardBoxes, calibrate_for_policy, guard_path

    path = guard_path(policy_path)
    if path.is_file():
        try:
            boxes = GuardBoxes.load(path)
        except ValueError as exc:
            raise CliError(str(exc)) from exc
        if boxes.made_for(preset_name):
            return boxes
        print(f"{path} was made for controller preset {boxes.controller_params!r}, not "
              f"{preset_name!r}: calibrating the domain guard now", file=sys.stderr)
    else:
        print(f"no {path}: calibrating the domain guard now (tv guard {policy_path} stores it)",
              file=sys.stderr)
    try:
        return calibrate_for_policy(policy_path, tuner, controller_params, preset_name)
    except ValueError as exc:  # a config.json that is not JSON
        raise CliError(str(exc)) from exc
