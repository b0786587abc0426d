"""Driver-input manoeuvres (SPEC.md §6): road-wheel angle δ(t) (rad) and driver torques T_ff(t).

Every manoeuvre is a steering profile plus a torque profile. ``m(t)`` returns
``(delta, tff)`` with ``tff`` shape (4,) in N m (FL, FR, RL, RR); ``m.sample(t)`` is the
vectorised form returning ``delta`` (T,) and ``tff`` (T, 4). Steering-wheel angles given in
degrees are divided by the steering ratio (default 16) to get the road-wheel angle.

Names for :func:`make_manoeuvre`:

``paper``
    Our reading of the paper (its driver-input figure is not available):
    δ(t) = 1.0° · sin(2π · 0.2 Hz · (t − 1 s)) for 1 s ≤ t < 11 s, else 0 (road wheel);
    T_ff per wheel (all four equal), piecewise linear through
    (0, 0) (2, 0) (3, +150) (8, +150) (9, −300) (10.5, −300) (11.5, 0) [s, N m], 0 afterwards.
``step_steer``
    ISO 7401: steering-wheel ramp from 0 to ``amplitude_deg`` starting at ``t0`` at
    ``rate_deg_s`` (500 °/s), then held.
``sine_with_dwell``
    FMVSS 126: steering-wheel sine of 0.7 Hz starting at ``t0``; after 3/4 of a period
    (at the second peak, −A for positive ``amplitude_deg``) the angle is held for 0.5 s, then
    the last quarter period returns it to 0.
``constant``
    Constant road-wheel angle ``delta`` (rad).
``csv``
    A user file with header ``t,delta,tff_fl,tff_fr,tff_rl,tff_rr`` (s, rad, N m), strictly
    increasing t, linearly interpolated, values held beyond the first and last rows.

The ``torque`` keyword of ``step_steer``, ``sine_with_dwell`` and ``constant`` is ``0``
(default), a number (all four wheels), a length-4 sequence (per wheel, constant) or
``"paper"`` (the torque pulses of the ``paper`` manoeuvre).
"""

from __future__ import annotations

import csv
import inspect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tv_common.units import kmh_to_mps
from tv_sim.params import validate_mu

__all__ = [
    "CSV_HEADER",
    "MANOEUVRES",
    "PAPER_TORQUE_POINTS",
    "SCENARIOS",
    "CsvManoeuvre",
    "Manoeuvre",
    "Scenario",
    "make_manoeuvre",
    "make_scenario",
    "manoeuvre_parameters",
    "parse_manoeuvre_args",
    "scenario_parameters",
]

PAPER_TORQUE_POINTS: tuple[tuple[float, float], ...] = (
    (0.0, 0.0),
    (2.0, 0.0),
    (3.0, 150.0),
    (8.0, 150.0),
    (9.0, -300.0),
    (10.5, -300.0),
    (11.5, 0.0),
)
"""Breakpoints (t s, T_ff N m per wheel) of the ``paper`` driver torque; 0 after the last."""

CSV_HEADER = ("t", "delta", "tff_fl", "tff_fr", "tff_rl", "tff_rr")
DEFAULT_STEERING_RATIO = 16.0

SteerFn = Callable[[np.ndarray], np.ndarray]
TorqueFn = Callable[[np.ndarray], np.ndarray]


class Manoeuvre:
    """Driver input as a function of time: steering profile + torque profile."""

    def __init__(self, name: str, steer: SteerFn, torque: TorqueFn, description: str = "") -> None:
        self.name = name
        self.description = description
        self._steer = steer
        self._torque = torque

    def sample(self, t: np.ndarray | Sequence[float] | float) -> tuple[np.ndarray, np.ndarray]:
        """Road-wheel angle (T,) rad and driver torques (T, 4) N m at times ``t`` (s)."""
        ta = np.atleast_1d(np.asarray(t, dtype=np.float64))
        if ta.ndim != 1:
            raise ValueError(f"t must be a scalar or 1-D array, got shape {ta.shape}")
        if not np.all(np.isfinite(ta)):
            raise ValueError("t contains non-finite values")
        delta = np.asarray(self._steer(ta), dtype=np.float64).reshape(ta.shape)
        tff = np.asarray(self._torque(ta), dtype=np.float64).reshape(ta.shape[0], 4)
        return delta, tff

    def __call__(self, t: float) -> tuple[float, np.ndarray]:
        """Road-wheel angle (rad) and driver torques (4,) N m at time ``t`` (s)."""
        delta, tff = self.sample(np.array([float(t)]))
        return float(delta[0]), tff[0]

    def __repr__(self) -> str:
        return f"Manoeuvre({self.name!r})"


# --------------------------------------------------------------------------- torque profiles
def _paper_torque(t: np.ndarray) -> np.ndarray:
    tp = np.array([p[0] for p in PAPER_TORQUE_POINTS])
    vp = np.array([p[1] for p in PAPER_TORQUE_POINTS])
    v = np.interp(t, tp, vp, left=0.0, right=0.0)
    return np.repeat(v[:, None], 4, axis=1)


def _torque_profile(torque: float | Sequence[float] | str | None) -> TorqueFn:
    if isinstance(torque, str):
        if torque != "paper":
            raise ValueError(f"torque = {torque!r}: expected a number, 4 numbers or 'paper'")
        return _paper_torque
    if torque is None:
        torque = 0.0
    arr = np.asarray(torque, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(4, float(arr))
    if arr.shape != (4,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"torque = {torque!r}: expected a finite number or 4 finite numbers")
    const = arr.copy()
    return lambda t: np.broadcast_to(const, (t.shape[0], 4)).copy()


def _positive(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} = {value!r} must be finite and > 0")
    return v


def _finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} = {value!r} must be finite")
    return v


# --------------------------------------------------------------------------- manoeuvres
def paper(
    amplitude_deg: float = 1.0,
    frequency: float = 0.2,
    t_start: float = 1.0,
    t_end: float = 11.0,
    torque: float | Sequence[float] | str = "paper",
) -> Manoeuvre:
    """The ``paper`` manoeuvre: road-wheel sine δ = A sin(2π f (t − t_start)) on
    [t_start, t_end) (A in road-wheel degrees) with the paper torque pulses."""
    a = math.radians(_finite("amplitude_deg", amplitude_deg))
    f = _positive("frequency", frequency)
    t0 = _finite("t_start", t_start)
    t1 = _finite("t_end", t_end)

    def steer(t: np.ndarray) -> np.ndarray:
        on = (t >= t0) & (t < t1)
        return np.where(on, a * np.sin(2.0 * np.pi * f * (t - t0)), 0.0)

    return Manoeuvre("paper", steer, _torque_profile(torque), paper.__doc__ or "")


def step_steer(
    amplitude_deg: float = 50.0,
    t0: float = 1.0,
    rate_deg_s: float = 500.0,
    steering_ratio: float = DEFAULT_STEERING_RATIO,
    torque: float | Sequence[float] | str = 0.0,
) -> Manoeuvre:
    """ISO 7401 step steer: steering-wheel ramp 0 → ``amplitude_deg`` from ``t0`` at
    ``rate_deg_s``, held; road-wheel angle = steering-wheel angle / ``steering_ratio``."""
    a = math.radians(_finite("amplitude_deg", amplitude_deg)) / _positive(
        "steering_ratio", steering_ratio
    )
    start = _finite("t0", t0)
    t_ramp = abs(_finite("amplitude_deg", amplitude_deg)) / _positive("rate_deg_s", rate_deg_s)

    def steer(t: np.ndarray) -> np.ndarray:
        if t_ramp == 0.0:
            return np.where(t >= start, a, 0.0)
        return a * np.clip((t - start) / t_ramp, 0.0, 1.0)

    return Manoeuvre("step_steer", steer, _torque_profile(torque), step_steer.__doc__ or "")


def sine_with_dwell(
    amplitude_deg: float = 90.0,
    t0: float = 1.0,
    frequency: float = 0.7,
    dwell: float = 0.5,
    steering_ratio: float = DEFAULT_STEERING_RATIO,
    torque: float | Sequence[float] | str = 0.0,
) -> Manoeuvre:
    """FMVSS 126 sine with dwell: steering-wheel A sin(2π f (t − t0)) for 3/4 period, hold −A
    for ``dwell`` s, then the last quarter period back to 0 (A = ``amplitude_deg``)."""
    a = math.radians(_finite("amplitude_deg", amplitude_deg)) / _positive(
        "steering_ratio", steering_ratio
    )
    start = _finite("t0", t0)
    f = _positive("frequency", frequency)
    hold = float(dwell)
    if not (math.isfinite(hold) and hold >= 0.0):
        raise ValueError(f"dwell = {dwell!r} must be finite and >= 0")
    t_peak = 0.75 / f  # time of the second (negative) peak after t0
    t_end = 1.0 / f + hold

    def steer(t: np.ndarray) -> np.ndarray:
        tau = t - start
        # phase time: tau before the dwell, frozen during it, shifted by the dwell after it
        ph = np.where(tau < t_peak, tau, np.where(tau < t_peak + hold, t_peak, tau - hold))
        val = a * np.sin(2.0 * np.pi * f * ph)
        return np.where((tau >= 0.0) & (tau < t_end), val, 0.0)

    return Manoeuvre(
        "sine_with_dwell", steer, _torque_profile(torque), sine_with_dwell.__doc__ or ""
    )


def constant(delta: float = 0.0, torque: float | Sequence[float] | str = 0.0) -> Manoeuvre:
    """Constant road-wheel angle ``delta`` (rad) and the given torque profile."""
    d = _finite("delta", delta)
    return Manoeuvre(
        "constant", lambda t: np.full(t.shape, d), _torque_profile(torque), "constant input"
    )


class CsvManoeuvre(Manoeuvre):
    """Manoeuvre read from a CSV file (see module docstring for the format)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.table = _read_csv(self.path)
        tt = self.table[:, 0]
        cols = self.table

        def steer(t: np.ndarray) -> np.ndarray:
            return np.interp(t, tt, cols[:, 1])

        def torque(t: np.ndarray) -> np.ndarray:
            return np.stack([np.interp(t, tt, cols[:, 2 + i]) for i in range(4)], axis=1)

        super().__init__("csv", steer, torque, f"csv file {self.path}")


def _read_csv(path: Path) -> np.ndarray:
    """Parse and check a manoeuvre CSV; returns (T, 6) float64. Errors name file and line."""
    if not path.is_file():
        raise FileNotFoundError(f"manoeuvre CSV not found: {path}")
    rows: list[list[float]] = []
    header: list[str] | None = None
    with path.open(newline="") as fh:
        for lineno, raw in enumerate(csv.reader(fh), start=1):
            cells = [c.strip() for c in raw]
            if not cells or all(c == "" for c in cells) or cells[0].startswith("#"):
                continue
            if header is None:
                header = [c.lower() for c in cells]
                if tuple(header) != CSV_HEADER:
                    raise ValueError(
                        f"{path}:{lineno}: bad header {cells}; expected {list(CSV_HEADER)}"
                    )
                continue
            if len(cells) != len(CSV_HEADER):
                raise ValueError(
                    f"{path}:{lineno}: expected {len(CSV_HEADER)} columns, got {len(cells)}"
                )
            vals = []
            for name, cell in zip(CSV_HEADER, cells, strict=True):
                try:
                    v = float(cell)
                except ValueError:
                    raise ValueError(
                        f"{path}:{lineno}: column {name!r} is not a number: {cell!r}"
                    ) from None
                if not math.isfinite(v):
                    raise ValueError(f"{path}:{lineno}: column {name!r} is not finite: {cell!r}")
                vals.append(v)
            if rows and vals[0] <= rows[-1][0]:
                raise ValueError(
                    f"{path}:{lineno}: column 't' must be strictly increasing "
                    f"({vals[0]!r} after {rows[-1][0]!r})"
                )
            rows.append(vals)
    if header is None:
        raise ValueError(f"{path}: empty file; expected header {list(CSV_HEADER)}")
    if len(rows) < 2:
        raise ValueError(f"{path}: need at least 2 data rows, got {len(rows)}")
    return np.array(rows, dtype=np.float64)


MANOEUVRES: dict[str, Callable[..., Manoeuvre]] = {
    "paper": paper,
    "step_steer": step_steer,
    "sine_with_dwell": sine_with_dwell,
    "constant": constant,
    "csv": CsvManoeuvre,
}


def manoeuvre_parameters(name: str) -> dict[str, object]:
    """Keyword parameters of manoeuvre ``name`` and their defaults."""
    try:
        factory = MANOEUVRES[name]
    except KeyError:
        raise ValueError(f"unknown manoeuvre {name!r}; known: {sorted(MANOEUVRES)}") from None
    return {k: v.default for k, v in inspect.signature(factory).parameters.items()
            if v.kind in (v.POSITIONAL_OR_KEYWORD, v.KEYWORD_ONLY)}


def _arg_value(name: str, key: str, text: str, default: object) -> object:
    text = text.strip()
    if key == "torque":  # 0 / a number / FL,FR,RL,RR / "paper"
        if text == "paper":
            return text
        try:
            vals = [float(v) for v in text.split(",")]
        except ValueError:
            raise ValueError(f"manoeuvre {name}: torque={text!r} is not a number, four "
                             "comma-separated numbers or 'paper'") from None
        if len(vals) not in (1, 4) or not all(math.isfinite(v) for v in vals):
            raise ValueError(f"manoeuvre {name}: torque={text!r} needs 1 or 4 finite numbers")
        return vals[0] if len(vals) == 1 else vals
    if isinstance(default, int | float) and not isinstance(default, bool):
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f"manoeuvre {name}: {key}={text!r} is not a number") from None
        if not math.isfinite(value):
            raise ValueError(f"manoeuvre {name}: {key}={text!r} must be finite")
        return value
    if not text:
        raise ValueError(f"manoeuvre {name}: {key} is empty")
    return text


def parse_manoeuvre_args(name: str, items: Sequence[str]) -> dict[str, object]:
    """``["KEY=VALUE", …]`` → keyword arguments of manoeuvre ``name``; a clear ValueError for
    a missing '=', an unknown key (the known ones listed) or a value that is not a number."""
    known = manoeuvre_parameters(name)
    out: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"manoeuvre {name}: {item!r} is not KEY=VALUE")
        if key not in known:
            raise ValueError(f"manoeuvre {name}: unknown parameter {key!r} "
                             f"(known: {', '.join(known)})")
        out[key] = _arg_value(name, key, value, known[key])
    return out


def make_manoeuvre(name: str, **kwargs: object) -> Manoeuvre:
    """Build a manoeuvre by name (``paper``, ``step_steer``, ``sine_with_dwell``,
    ``constant``, ``csv`` with ``path=...``)."""
    try:
        factory = MANOEUVRES[name]
    except KeyError:
        raise ValueError(f"unknown manoeuvre {name!r}; known: {sorted(MANOEUVRES)}") from None
    try:
        return factory(**kwargs)
    except TypeError as exc:
        raise ValueError(f"manoeuvre {name!r}: bad arguments {sorted(kwargs)}: {exc}") from exc


# --------------------------------------------------------------------------- scenarios
@dataclass(frozen=True)
class Scenario:
    """A named run: manoeuvre, road friction μ, initial speed (km/h) and duration (s)."""

    name: str
    manoeuvre: Manoeuvre = field(compare=False)
    mu: float
    v0_kmh: float
    duration: float = 15.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "mu", float(validate_mu(self.mu, f"Scenario({self.name}).mu")))
        v = float(self.v0_kmh)
        if not (math.isfinite(v) and v > 0.0):
            raise ValueError(f"Scenario({self.name}).v0_kmh = {self.v0_kmh!r} must be > 0")
        object.__setattr__(self, "v0_kmh", v)
        d = float(self.duration)
        if not (math.isfinite(d) and d > 0.0):
            raise ValueError(f"Scenario({self.name}).duration = {self.duration!r} must be > 0")
        object.__setattr__(self, "duration", d)

    @property
    def v0(self) -> float:
        """Initial speed, m/s."""
        return kmh_to_mps(self.v0_kmh)

    def initial_state(self) -> np.ndarray:
        """Initial state (10,): straight at v0."""
        from tv_sim import vehicle  # numba: not needed to name or check a scenario

        return vehicle.initial_state(self.v0)

    def initial_state_batch(self, n: int) -> np.ndarray:
        """Batch of ``n`` identical initial states (n, 10)."""
        from tv_sim import vehicle

        return vehicle.initial_state_batch(self.v0, n)


SCENARIOS: dict[str, Scenario] = {
    # paper manoeuvre at the evaluation's base condition (SPEC §7: μ 0.4, 100 km/h)
    "paper": Scenario("paper", paper(), mu=0.4, v0_kmh=100.0, duration=15.0),
    # SPEC §6 out-of-distribution case: μ 0.3, 80 km/h, 50° steering-wheel step at 500 °/s
    # starting at t = 1 s (our choice of time), with the paper torque pulses
    "ood": Scenario(
        "ood",
        step_steer(amplitude_deg=50.0, t0=1.0, rate_deg_s=500.0, torque="paper"),
        mu=0.3,
        v0_kmh=80.0,
        duration=15.0,
    ),
}


def make_scenario(
    name: str, mu: float | None = None, v0_kmh: float | None = None, duration: float | None = None
) -> Scenario:
    """A preset from ``SCENARIOS`` with optional overrides of μ, v0 (km/h) and duration (s)."""
    try:
        base = SCENARIOS[name]
    except KeyError:
        raise ValueError(f"unknown scenario {name!r}; known: {sorted(SCENARIOS)}") from None
    return Scenario(
        base.name,
        base.manoeuvre,
        base.mu if mu is None else mu,
        base.v0_kmh if v0_kmh is None else v0_kmh,
        base.duration if duration is None else duration,
    )


def scenario_parameters(name: str, manoeuvre_args: Sequence[str] = ()) -> dict[str, object]:
    """The ``tv_sim`` node's scenario parameters for ``--scenario NAME [--manoeuvre-arg K=V …]``
    (``tv run`` and ``tv launch`` both map their options through here, so the same flags give
    the same run): a scenario preset as ``scenario``, or a manoeuvre run with the ``paper``
    preset's μ, v0 and duration (``scenario`` paper, ``manoeuvre``) and the items as
    ``manoeuvre_args``. ValueError for an unknown name, key or value, or arguments to a preset
    that fixes its manoeuvre. `scenario_from_parameters` builds the `Scenario` from them."""
    items = [str(item) for item in manoeuvre_args]
    if name in SCENARIOS and not (items and name in MANOEUVRES):
        if items:
            raise ValueError(f"--manoeuvre-arg: the preset {name!r} fixes its manoeuvre; give a "
                             f"manoeuvre ({', '.join(MANOEUVRES)}) as --scenario")
        return {"scenario": name}
    if name not in MANOEUVRES:
        known = sorted(set(SCENARIOS) | set(MANOEUVRES))
        raise ValueError(f"--scenario: unknown scenario or manoeuvre {name!r} (known: "
                         f"{', '.join(known)})")
    parse_manoeuvre_args(name, items)  # refuse a bad key or value now
    return {"scenario": "paper", "manoeuvre": name, "manoeuvre_args": ";".join(items)}


def scenario_from_parameters(cfg: dict[str, object]) -> Scenario:
    """The scenario the ``tv_sim`` node runs for its parameters ``cfg`` (``scenario``, ``mu``,
    ``v0_kmh``, ``duration``: 0 = the scenario's; ``manoeuvre``, ``manoeuvre_csv`` and
    ``manoeuvre_args`` override its manoeuvre), so that the launcher can run the same one
    in-process; ValueError for a bad combination."""
    def number(key: str) -> float | None:
        return float(cfg.get(key) or 0.0) or None

    scenario = make_scenario(str(cfg.get("scenario", "paper")), mu=number("mu"),
                             v0_kmh=number("v0_kmh"), duration=number("duration"))
    manoeuvre, args = str(cfg.get("manoeuvre") or ""), str(cfg.get("manoeuvre_args") or "")
    if not manoeuvre:
        if args.strip():
            raise ValueError("manoeuvre_args needs manoeuvre (the scenario's own manoeuvre "
                             "takes no arguments)")
        return scenario
    kwargs: dict[str, object] = (
        {"path": str(cfg.get("manoeuvre_csv") or "")} if manoeuvre == "csv" else {})
    kwargs.update(parse_manoeuvre_args(manoeuvre, [s for s in args.split(";") if s.strip()]))
    name = scenario.name if manoeuvre == scenario.name else manoeuvre  # what is driven
    return Scenario(name, make_manoeuvre(manoeuvre, **kwargs), scenario.mu,
                    scenario.v0_kmh, scenario.duration)
