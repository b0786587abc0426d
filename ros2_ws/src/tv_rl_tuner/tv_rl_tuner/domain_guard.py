"""Domain guard (beyond the paper): a learned tuner acts only where it has been; elsewhere the
manual tuning.

A DDPG policy is trained on one manoeuvre over a range of μ and speeds; on other manoeuvres its
weights are extrapolation (docs/results.md: on the handling suite the shipped policy's max |e_x|
is above manual's in 91 of 92 cases). The guard keeps two boxes of what the policy meets on its
own training distribution — per entry e_x, e_y, e_Mz (N, N, N m), vx, vy (m/s) and r (rad/s),
min … max over greedy runs on `CALIBRATION_RUNS` seeded draws, widened by ``margin`` × the span
on each side (`tv_controller.observation_box.ObservationBox`):

- ``period``: the observations at the agent periods. An agent period whose observation leaves it
  gets the manual W_df (`GuardedTuner`, in the tuner).
- ``step``: the controller's error, state and friction estimate μ̂ at every control step, and
  (since session 15, `DEFAULT_STEER_BOX`) the driver's road-wheel angle δ and its rate. From a
  step outside it, the rest of that agent period runs on the manual W_df (`InPeriodGuard` in
  the controller node, `ClosedLoop.set_in_period_guard` in-process): a steering step from
  straight driving starts inside a period whose first observation was inside, which the 2 Hz
  tuner cannot see; μ̂ tells a road the policy was never trained on (μ 0.3) before the
  manoeuvre that exposes it; and a steering input larger or faster than the training
  manoeuvre's is one the policy never met, even while the errors it causes are still small.
  With a ``hold`` (since session 24, `DEFAULT_HOLD`: the envelope preset's 1) the next agent
  periods run on manual as well: the one after a steering step starts inside every box while
  the step's transient still decays, and a switch to the policy's weights there is what
  peaked above manual (docs/results.md).

`GuardBoxes` is stored next to a policy (`guard_path`: ``policy.guard.json``; `tv guard`), so a
node loads it instead of calibrating. Measured in ``scripts/domain_guard_check.py``
(docs/results.md).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tv_controller.observation_box import (
    GUARD_FILE_FORMAT,
    GUARDED,
    GUARDED_INDEX,
    STEP_BOX_ENTRIES,
    STEP_ENTRIES,
    ObservationBox,
    check_hold,
    read_guard_file,
)
from tv_rl_tuner.tuners import MANUAL_W_DF, Tuner

__all__ = ["DEFAULT_HOLD", "DEFAULT_STEER_BOX", "GUARDED", "GUARDED_INDEX", "GUARD_INPUTS",
           "STEP_BOX_ENTRIES", "ObservationBox", "GuardBoxes",
           "GuardedTuner", "calibrate_boxes", "calibrate_for_policy", "default_hold",
           "deployed_guard_path",
           "guard_path", "step_values", "training_distribution"]

#: widening of the boxes on each side, as a share of the span; chosen on the held-out manoeuvres
#: and validation conditions (scripts/domain_guard_check.py): 0.1 replaces no validation
#: period or step (0 replaced 0.3 % of the periods) and as many held-out periods as 0 does
DEFAULT_MARGIN = 0.1
CALIBRATION_RUNS = 200
CALIBRATION_SEED = 777
#: the controller's box bounds the driver's road-wheel angle δ and its rate as well (the policies
#: are trained on one manoeuvre, |δ| ≤ 1°, ≤ 1.26°/s); chosen on the held-out manoeuvres and the
#: validation sets by docs/study/steer_box_rule.txt (scripts/steer_box_check.py): held-out cases
#: above manual 4 → 1 of 14 (envelope), 3 → 0 (paper), no validation win lost
DEFAULT_STEER_BOX = "angle_rate"
#: agent periods the controller half keeps the manual W_df after a period in which it tripped,
#: per controller preset (others: 0); chosen on the held-out manoeuvres and the validation sets by
#: docs/study/guard_hold_rule.txt (scripts/guard_hold_check.py): envelope 1 (held-out cases above
#: manual 1 → 0 of 14, no validation win lost), paper 0 (0 of 14 without a hold)
DEFAULT_HOLD = {"envelope": 1}
#: what a guard's boxes were calibrated on: the sim's tyre forces (``tv launch``'s default
#: ``--inputs vehicle_state``) or standard inputs (odometry + IMU, ``--inputs standard``)
GUARD_INPUTS = ("vehicle_state", "standard")


@dataclass(frozen=True)
class GuardBoxes:
    """The tuner's box (``period``) and the controller's (``step``) of one policy, with how they
    were made (``margin``, ``runs``, ``seed``, ``controller_params``: preset name or "";
    ``inputs``: one of `GUARD_INPUTS`, what the calibration runs read) and the controller half's
    ``hold``: agent periods it keeps the manual W_df after the period that tripped (written to
    the file only when not 0, so files from before it read as 0)."""

    period: ObservationBox
    step: ObservationBox
    margin: float = DEFAULT_MARGIN
    runs: int = CALIBRATION_RUNS
    seed: int = CALIBRATION_SEED
    controller_params: str = ""
    inputs: str = "vehicle_state"
    hold: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "hold", check_hold(self.hold))

    def widened(self, margin: float) -> GuardBoxes:
        """Both boxes widened by ``margin`` × span (on top of this one's margin)."""
        return GuardBoxes(self.period.widened(margin), self.step.widened(margin),
                          self.margin + margin, self.runs, self.seed, self.controller_params,
                          self.inputs, self.hold)

    def made_for(self, preset: str) -> bool:
        """Whether these boxes were calibrated with controller preset ``preset`` (or with no
        preset recorded)."""
        return self.controller_params in ("", preset)

    def with_hold(self, hold: int) -> GuardBoxes:
        """These boxes with the controller half's hold ``hold`` (agent periods)."""
        return dataclasses.replace(self, hold=hold)

    def to_dict(self) -> dict[str, Any]:
        hold = {"hold": self.hold} if self.hold else {}
        return {"format": GUARD_FILE_FORMAT, "margin": self.margin, "runs": self.runs,
                "seed": self.seed, "controller_params": self.controller_params,
                "inputs": self.inputs, **hold, "period": self.period.to_dict(),
                "step": self.step.to_dict()}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> GuardBoxes:
        """The inverse of `to_dict` (the file's format is `read_guard_file`'s to check)."""
        return cls(ObservationBox.from_dict(data["period"]), ObservationBox.from_dict(data["step"]),
                   float(data["margin"]), int(data["runs"]), int(data["seed"]),
                   str(data.get("controller_params", "")),
                   _inputs(data.get("inputs", "vehicle_state")), check_hold(data.get("hold", 0)))

    def save(self, path: Path) -> None:
        """Write as JSON (atomically: a temporary file renamed)."""
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(self.to_dict(), indent=1) + "\n")
        tmp.replace(path)

    @classmethod
    def load(cls, path: Path) -> GuardBoxes:
        """Read `save`'s JSON; a missing or malformed file raises ValueError naming it."""
        data = read_guard_file(path)
        try:
            return cls.from_dict(data)
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: not a valid domain-guard file ({exc})") from exc


def default_hold(preset: str) -> int:
    """The controller half's hold for a guard calibrated with controller preset ``preset``
    (`DEFAULT_HOLD`)."""
    return DEFAULT_HOLD.get(preset, 0)


def _inputs(inputs: Any) -> str:
    if inputs not in GUARD_INPUTS:
        raise ValueError(f"inputs must be one of {', '.join(GUARD_INPUTS)}, got {inputs!r}")
    return str(inputs)


def guard_path(policy_path: Path, inputs: str = "vehicle_state") -> Path:
    """Where a policy's `GuardBoxes` live: ``<policy>.guard.json`` beside it (calibrated on tyre
    forces), ``<policy>.standard.guard.json`` for the boxes calibrated on standard inputs."""
    policy_path = Path(policy_path)
    suffix = ".guard.json" if _inputs(inputs) == "vehicle_state" else ".standard.guard.json"
    return policy_path.with_name(policy_path.stem + suffix)


def deployed_guard_path(policy_path: Path, inputs: str = "vehicle_state") -> Path:
    """The guard file a policy runs with on ``inputs``: the one calibrated on those inputs if
    the policy has it, else ``<policy>.guard.json`` (`tv launch` behind the guard, the tuner
    node)."""
    own = guard_path(policy_path, inputs)
    return own if own.is_file() else guard_path(policy_path)


def training_distribution(policy_path: Path) -> dict[str, Any]:
    """The training distribution (``mu_range``, ``v0_kmh_range``; None: the paper's) and
    controller preset (``controller_params``) of a ``tv train`` policy, which calibration needs:
    from the checkpoint's own record (``extra["env"]``, which travels with the file: a shipped
    copy has no run folder), else from the run's ``config.json`` beside it (older checkpoints);
    {} without either. ValueError for a config.json that is not JSON; a policy file that cannot
    be read counts as one without a record (loading it says what is wrong with it)."""
    from tv_rl_tuner.rl.numpy_actor import PolicyFileError, read_torch_checkpoint

    policy_path = Path(policy_path)
    try:
        extra = read_torch_checkpoint(policy_path).get("extra") or {}
    except PolicyFileError:
        extra = {}
    if isinstance(extra, dict):
        env = extra.get("env")
        if isinstance(env, dict) and "mu_range" in env:
            return _distribution(extra.get("controller_params"), env)
    path = policy_path.parent / "config.json"
    if not path.is_file():
        return {}
    try:
        cfg = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a tv train config.json ({exc})") from exc
    return _distribution(cfg.get("controller_params"), cfg.get("env") or {})


def _distribution(controller_params: Any, env: dict[str, Any]) -> dict[str, Any]:
    # a record without the preset is older than it, from when tv train's default was paper
    return {"controller_params": controller_params or "paper",
            "mu_range": env.get("mu_range"), "v0_kmh_range": env.get("v0_kmh_range")}


def calibrate_for_policy(policy_path: Path, tuner: Tuner, controller_params: Any = None,
                         preset_name: str = "", **kwargs: Any) -> GuardBoxes:
    """`calibrate_boxes` of the policy at ``policy_path`` (loaded as ``tuner``) on its own
    training distribution (`training_distribution`), as ``tv guard`` does; ``kwargs`` go to
    `calibrate_boxes` (margin, runs, inputs, steer_box, vehicle_params, ...)."""
    dist = training_distribution(policy_path)
    return calibrate_boxes(tuner, controller_params, mu_range=dist.get("mu_range"),
                           v0_kmh_range=dist.get("v0_kmh_range"), preset_name=preset_name,
                           **kwargs)


def step_values(trace: Any, entries: tuple[str, ...] = STEP_ENTRIES,
                dt: float = 0.01) -> NDArray[np.float64]:
    """The controller's box ``entries`` (one of `STEP_BOX_ENTRIES`: force error, vx, vy, r, μ̂
    and, if named, the driver's δ and its rate over the control step ``dt`` s, 0 at the first
    step) of every control step of a `tv_controller.trace.Trace`, (N, len(entries))."""
    from tv_sim.vehicle import S_R, S_VX, S_VY  # here: the tuner node stays numba-free

    st = trace.state
    delta = np.asarray(trace.delta, dtype=float)
    rate = np.concatenate([[0.0], (delta[1:] - delta[:-1]) / dt])
    columns = np.column_stack([trace.error, st[:, S_VX], st[:, S_VY], st[:, S_R], trace.mu_hat,
                               delta, rate])
    return columns[:, :len(entries)]


def calibrate_boxes(tuner: Tuner, controller_params: Any = None, margin: float = DEFAULT_MARGIN,
                    runs: int = CALIBRATION_RUNS, seed: int = CALIBRATION_SEED,
                    mu_range: Sequence[float] | None = None,
                    v0_kmh_range: Sequence[float] | None = None,
                    vehicle_params: Any = None, preset_name: str = "",
                    inputs: str = "vehicle_state",
                    steer_box: str = DEFAULT_STEER_BOX, hold: int | None = None) -> GuardBoxes:
    """The boxes of what ``tuner`` meets, greedy, on ``runs`` draws (``seed``) of its training
    distribution (default the paper's; the paper manoeuvre) with ``controller_params`` and
    ``vehicle_params`` (None: the defaults): the observations at its agent periods and the
    error, state and friction estimate of every control step. Deterministic; 4–7 s for 200 runs
    on this machine. ``inputs`` ``"standard"``: the runs read standard inputs
    (`StandardInputLoop`, what ``tv launch --inputs standard`` gives the nodes; ~40 s for 200),
    so the boxes are what the policy meets there. ``steer_box`` (a key of `STEP_BOX_ENTRIES`):
    whether the controller's box bounds the driver's road-wheel angle δ (``angle``) and its
    rate (``angle_rate``, the default) as well, or not (``none``). ``hold``: the controller
    half's (`GuardBoxes.hold`; None: ``preset_name``'s, `default_hold`)."""
    from tv_common.units import kmh_to_mps
    from tv_controller.closed_loop import ClosedLoop
    from tv_rl_tuner.env.environment import MU_RANGE, V0_KMH_RANGE
    from tv_rl_tuner.training.returns import evaluation_conditions

    if steer_box not in STEP_BOX_ENTRIES:
        raise ValueError(f"steer_box must be one of {', '.join(STEP_BOX_ENTRIES)}, "
                         f"got {steer_box!r}")
    entries = STEP_BOX_ENTRIES[steer_box]
    if _inputs(inputs) == "standard":
        from tv_controller.standard_loop import StandardInputLoop

        loop: Any = StandardInputLoop(vehicle_params, controller_params)
    else:
        loop = ClosedLoop(vehicle_params, controller_params)
    loop.set_observation_layout(getattr(tuner, "observation_layout", "pose"))
    seen: list[NDArray[np.float64]] = []
    steps: list[NDArray[np.float64]] = []

    def act(_j: int, obs: NDArray[np.float64]) -> NDArray[np.float64]:
        seen.append(np.array(obs, dtype=float))
        return tuner(obs)

    ranges = (tuple(mu_range or MU_RANGE), tuple(v0_kmh_range or V0_KMH_RANGE))
    for mu, v0 in evaluation_conditions(runs, seed, *ranges):
        steps.append(step_values(loop.run(mu, kmh_to_mps(v0), "paper", w_df=act)[0], entries,
                                 loop.dt_control))
    return GuardBoxes(ObservationBox.of(seen, margin),
                      ObservationBox.of_values(np.concatenate(steps), entries, margin),
                      margin, runs, seed, preset_name, inputs,
                      default_hold(preset_name) if hold is None else hold)


class GuardedTuner(Tuner):
    """``tuner`` inside ``box``, ``fallback`` (default the manual W_df) outside; counts the agent
    periods it replaced."""

    constant = False

    def __init__(self, tuner: Tuner, box: ObservationBox,
                 fallback: ArrayLike = MANUAL_W_DF) -> None:
        self.tuner, self.box = tuner, box
        self.fallback = np.asarray(fallback, dtype=float)
        self.name = tuner.name
        self.observation_layout = tuner.observation_layout
        self.periods = 0
        self.replaced = 0
        self.last_replaced = False  # whether the last observation got the fallback

    def batch(self, obs: ArrayLike) -> NDArray[np.float64]:
        obs = np.atleast_2d(np.asarray(obs, dtype=float))
        w = np.array(self.tuner.batch(obs), dtype=float)
        outside = ~self.box.contains(obs)
        w[outside] = self.fallback
        self.periods += len(obs)
        self.replaced += int(outside.sum())
        self.last_replaced = bool(outside[-1])
        return w

    def describe(self) -> dict[str, Any]:
        return {**self.tuner.describe(), "domain_guard": self.box.to_dict(),
                "periods": self.periods, "replaced": self.replaced}


def guard_as_deployed(loop: Any, tuner: Tuner, boxes: GuardBoxes) -> GuardedTuner:
    """Both halves of the domain guard in-process, as the nodes deploy them: ``loop``'s
    controller half on ``boxes.step`` (`ClosedLoop.set_in_period_guard`; a `StandardInputLoop`
    too) and ``tuner`` inside ``boxes.period``, both falling back to the manual W_df of the
    loop's controller preset (what the controller node and the tuner node of that ``preset``
    fall back to). Returns a new `GuardedTuner` (its counts start at 0), so call it once per
    run whose replaced periods are counted."""
    manual = np.asarray(loop.controller_params.w_df_manual, dtype=float)
    loop.set_in_period_guard(boxes.step, manual, boxes.hold)
    return GuardedTuner(tuner, boxes.period, manual)

