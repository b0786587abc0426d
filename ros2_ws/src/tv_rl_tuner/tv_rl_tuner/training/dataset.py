"""``tv bag dataset``: agent-period transitions (s, a, r, s', terminated, truncated) from
recordings, for offline training of the DDPG tuner (SPEC.md §5).

For agent period j of a run (control steps k0 = j·n … k1 − 1, n = agent_period / control_period
= 50, k1 = min(k0 + n, final step)):

- s  = [e_x, e_y, e_Mz, vx, vy, ψ, r, X, Y] at step k0: the error from ``/tv/cg_forces`` of that
  step, the state from ``/tv/vehicle_state`` of that step (SI units, as the environment);
- a  = the W_df the controller applied in the period (``/tv/cg_forces`` ``w_df`` of step k0; the
  ``action_constant`` flag says whether it was the same for every step of the period);
- r  = ``tv_rl_tuner.env.reward.reward`` of the period's mean squared and max absolute errors
  and its termination — the environment's own reward function (error weights (10, 5, 5) = the
  paper's, or ``reward_weights`` / ``tv bag dataset --reward-weights``: docs/beyond_paper.md);
- s' = the observation at k1: from the messages of step k1 when it is a control step, else (the
  final state) with the controller's CIM (``tv_controller.cim.desired_forces``) and C.G. forces
  (``tv_controller.allocation.cg_forces``) from the final VehicleState and DriverInput, since no
  CgForces belongs to it;
- terminated = the final state is terminated (|β| > 8°) and k1 is the final step;
  truncated = the run ended at k1 without termination (the 15 s episode, or a shorter run).

``layout`` ``driver`` (``tv bag dataset --observation-layout driver``, for ``tv train --offline``
of a ``driver`` policy): s and s' carry the driver's δ, T̄_ff and its rate since the step
before (``/tv/driver_input`` of steps k and k − 1, `tv_controller.observation`) in place of
ψ, X, Y; the dataset records its ``observation_layout``.

For a lockstep recording these equal, to rounding, the transitions of the in-process
``ClosedLoop.run_agent_period`` with the same weights (the test shows it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tv_bag.collector import RunCollector
from tv_bag.evaluate import controller_array_for

KEYS = ("obs", "action", "reward", "next_obs", "terminated", "truncated", "episode",
        "agent_step", "t", "action_constant")


class IncompleteRun(ValueError):
    """A recording that lost messages a transition needs."""


def final_observation(run: RunCollector, step: int, c: np.ndarray) -> np.ndarray:
    """Observation of state ``step`` computed with the CIM from its VehicleState and
    DriverInput (the controller's functions, as the tuner node does); the CIM follows every
    recorded step up to ``step`` in order, so the envelope's friction estimate is the
    controller's."""
    from tv_controller.allocation import cg_forces
    from tv_controller.cim import CommandInterpreter

    cim = CommandInterpreter(c)
    obs = None
    for k in range(step + 1):
        _t, _beta, _term, x6, wt, fx, fy, steer, _mu = run.states[k]
        di = run.inputs.get(k)
        delta = steer if di is None else di[0]
        tff = np.zeros(4) if di is None else np.asarray(di[1], dtype=np.float64)
        actual = cg_forces(np.asarray(fx, dtype=np.float64), np.asarray(fy, dtype=np.float64),
                           delta, c)
        vy = x6[1]
        desired, _ = cim.step(delta, tff, x6[0], vy, x6[3], actual,
                              np.asarray(wt, dtype=np.float64))
        obs = np.concatenate([desired - actual, np.asarray(x6, dtype=np.float64)])
    assert obs is not None
    return obs


def transitions(run: RunCollector, steps_per_agent: int = 50, c: np.ndarray | None = None,
                episode: int = 0, reward_weights=None, layout: str = "pose",
                dt_control: float = 0.01) -> dict[str, np.ndarray]:
    """The transitions of one collected run (``full=True``); raises :class:`IncompleteRun`.
    ``reward_weights``: error weights of the reward (None: the paper's (10, 5, 5));
    ``layout``: the observation layout (module docstring), ``dt_control`` its rate's step, s."""
    from tv_controller.observation import check_layout, driver_features, with_layout
    from tv_rl_tuner.env.reward import ERROR_WEIGHTS, check_error_weights, reward

    check_layout(layout)

    weights = check_error_weights(ERROR_WEIGHTS if reward_weights is None else reward_weights)
    c = controller_array_for() if c is None else c
    final = run.final_step
    if final <= 0:
        raise IncompleteRun("fewer than two states recorded")
    missing_states = [k for k in range(final + 1) if k not in run.states]
    missing_forces = [k for k in range(final) if k not in run.forces]
    if missing_states or missing_forces:
        raise IncompleteRun(f"lost {len(missing_states)} states and {len(missing_forces)} "
                            f"C.G. force messages (first: {(missing_states + missing_forces)[0]})")
    terminated_run = bool(run.states[final][2])

    def driver(k: int) -> tuple[float, float, float]:
        di, prev = run.inputs.get(k), run.inputs.get(k - 1) if k > 0 else None
        if di is None or (k > 0 and prev is None):
            raise IncompleteRun(f"lost the DriverInput of step {k if di is None else k - 1}, "
                                f"which the driver observation needs")
        return driver_features(di[0], di[1], None if prev is None else prev[1], dt_control)

    def obs(k: int) -> np.ndarray:
        if k == final:
            s = final_observation(run, k, c)
        else:
            s = np.concatenate([np.asarray(run.forces[k][0], dtype=np.float64),
                                np.asarray(run.states[k][3], dtype=np.float64)])
        return s if layout == "pose" else with_layout(s, layout, driver(k))

    rows: dict[str, list] = {k: [] for k in KEYS}
    for j, k0 in enumerate(range(0, final, steps_per_agent)):
        k1 = min(k0 + steps_per_agent, final)
        e = np.array([run.forces[k][0] for k in range(k0, k1)], dtype=np.float64)
        w = np.array([run.forces[k][5] for k in range(k0, k1)], dtype=np.float64)
        end = k1 == final
        term = terminated_run and end
        rows["obs"].append(obs(k0))
        rows["action"].append(w[0])
        rows["action_constant"].append(bool(np.all(w == w[0])))
        rows["reward"].append(reward(np.mean(e**2, axis=0), np.max(np.abs(e), axis=0), term,
                                     weights))
        rows["next_obs"].append(obs(k1))
        rows["terminated"].append(term)
        rows["truncated"].append(end and not term)
        rows["episode"].append(episode)
        rows["agent_step"].append(j)
        rows["t"].append(run.states[k0][0])
    return {
        "obs": np.array(rows["obs"], dtype=np.float64).reshape(-1, 9),
        "action": np.array(rows["action"], dtype=np.float64).reshape(-1, 4),
        "reward": np.array(rows["reward"], dtype=np.float64),
        "next_obs": np.array(rows["next_obs"], dtype=np.float64).reshape(-1, 9),
        "terminated": np.array(rows["terminated"], dtype=bool),
        "truncated": np.array(rows["truncated"], dtype=bool),
        "episode": np.array(rows["episode"], dtype=np.int64),
        "agent_step": np.array(rows["agent_step"], dtype=np.int64),
        "t": np.array(rows["t"], dtype=np.float64),
        "action_constant": np.array(rows["action_constant"], dtype=bool),
    }


def steps_per_agent_of(params: dict[str, dict]) -> int:
    """Control steps per agent period from the recorded controller parameters (default 50)."""
    ctrl = params.get("tv_controller", {})
    try:
        return max(1, round(float(ctrl["agent_period"]) / float(ctrl["control_period"])))
    except (KeyError, TypeError, ValueError, ZeroDivisionError):
        return 50


def control_period_of(params: dict[str, dict]) -> float:
    """The recorded controller's control period, s (default 0.01)."""
    try:
        return float(params.get("tv_controller", {})["control_period"])
    except (KeyError, TypeError, ValueError):
        return 0.01


def dataset_from_files(paths: list[str | Path], reward_weights=None, layout: str = "pose"
                       ) -> tuple[dict[str, np.ndarray], list[str]]:
    """Transitions of every readable recording, concatenated (plus ``files``, the
    ``reward_weights`` used, None → the paper's, and the ``observation_layout``); plus one error
    line per recording that could not be used."""
    from tv_bag import reader
    from tv_rl_tuner.env.reward import ERROR_WEIGHTS, check_error_weights

    weights = check_error_weights(ERROR_WEIGHTS if reward_weights is None else reward_weights)

    parts, errors = [], []
    for i, path in enumerate(paths):
        try:
            params = reader.recorded_parameters(reader.read_metadata(path))
            ctrl = params.get("tv_controller", {})
            c = controller_array_for(str(ctrl.get("vehicle", "paper")),
                                     str(ctrl.get("preset", "paper")))
            run = reader.read_run(path, full=True)
            parts.append(transitions(run, steps_per_agent_of(params), c, episode=i,
                                     reward_weights=weights, layout=layout,
                                     dt_control=control_period_of(params)))
        except Exception as exc:  # noqa: BLE001 - report and go on with the other files
            errors.append(f"{path}: {type(exc).__name__}: {exc}")
    if not parts:
        return {}, errors
    data = {k: np.concatenate([p[k] for p in parts]) for k in KEYS}
    data["files"] = np.array([str(p) for p in paths])
    data["reward_weights"] = np.array(weights, dtype=np.float64)
    data["observation_layout"] = np.array(layout)
    return data, errors
