"""Vehicle parameters and simulation timing (SPEC.md §3).

All values are SI (kg, m, s, N, N·m, rad). `VehicleParams` is immutable and validated on
construction; `as_array()` packs it into the flat float64 vector the numba kernels read, indexed
by the module-level ``P_*`` constants.

Road friction μ is *not* a vehicle parameter: it is a per-vehicle input of the plant, checked
by :func:`validate_mu` wherever it enters the public API.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

__all__ = [
    "MU_MAX",
    "N_PARAMS",
    "SimConfig",
    "VehicleParams",
    "available_param_sets",
    "load_params",
    "params_array",
    "validate_mu",
]

MU_MAX = 1.5
"""Upper bound of the road friction coefficient accepted by the public API."""


def _check(name: str, value: float, ok: bool, requirement: str) -> None:
    if not ok:
        raise ValueError(f"VehicleParams.{name} = {value!r} is invalid: must be {requirement}")


@dataclass(frozen=True)
class VehicleParams:
    """Parameters of the four-wheel plant (defaults: SPEC.md §3 set ``paper``)."""

    m: float = 1360.0  # kg
    iz: float = 2050.0  # kg m^2
    r_eff: float = 0.3  # m
    lf: float = 1.43  # m
    lr: float = 1.21  # m
    tf: float = 1.5  # m
    tr: float = 1.5  # m
    b_f: float = 12.0  # 1/rad
    b_r: float = 14.0  # 1/rad
    c_shape: float = 1.3  # -
    e_curv: float = -0.5  # -
    lambda_f: float = 0.85  # -
    lambda_r: float = 1.0  # -
    tau_m: float = 0.02  # s
    t_max: float = 1000.0  # N m
    rho: float = 1.2  # kg/m^3
    cd_a: float = 0.7  # m^2
    c_rr: float = 0.015  # -
    g: float = 9.81  # m/s^2
    steering_ratio: float = 16.0  # -
    v_min: float = 1.0  # m/s

    def __post_init__(self) -> None:
        for f in fields(self):
            raw = getattr(self, f.name)
            if isinstance(raw, bool) or not isinstance(raw, (int, float, np.integer, np.floating)):
                raise ValueError(
                    f"VehicleParams.{f.name} = {raw!r} is invalid: must be a real number"
                )
            value = float(raw)
            _check(f.name, value, math.isfinite(value), "finite")
            object.__setattr__(self, f.name, value)
        positive = (
            "m",
            "iz",
            "r_eff",
            "lf",
            "lr",
            "tf",
            "tr",
            "b_f",
            "b_r",
            "lambda_f",
            "lambda_r",
            "tau_m",
            "t_max",
            "g",
            "steering_ratio",
            "v_min",
        )
        for name in positive:
            _check(name, getattr(self, name), getattr(self, name) > 0.0, "> 0")
        for name in ("rho", "cd_a", "c_rr"):
            _check(name, getattr(self, name), getattr(self, name) >= 0.0, ">= 0")
        _check("c_shape", self.c_shape, 0.0 < self.c_shape < 2.0, "in (0, 2)")
        _check("e_curv", self.e_curv, self.e_curv <= 1.0, "<= 1 (Magic Formula requirement)")

    @property
    def wheelbase(self) -> float:
        """Wheelbase L = lf + lr, m."""
        return self.lf + self.lr

    @property
    def fz(self) -> np.ndarray:
        """Constant normal loads (4,) FL, FR, RL, RR, N: m g lr/(2L) front, m g lf/(2L) rear."""
        w = self.m * self.g / (2.0 * self.wheelbase)
        return np.array([w * self.lr, w * self.lr, w * self.lf, w * self.lf])

    @property
    def x_pos(self) -> np.ndarray:
        """Longitudinal wheel positions (4,) relative to the C.G., m."""
        return np.array([self.lf, self.lf, -self.lr, -self.lr])

    @property
    def y_pos(self) -> np.ndarray:
        """Lateral wheel positions (4,) relative to the C.G. (left positive), m."""
        return np.array([self.tf / 2, -self.tf / 2, self.tr / 2, -self.tr / 2])

    @property
    def b(self) -> np.ndarray:
        """Magic Formula stiffness factor per wheel (4,), 1/rad."""
        return np.array([self.b_f, self.b_f, self.b_r, self.b_r])

    @property
    def lam(self) -> np.ndarray:
        """Peak-friction factor per wheel (4,), -."""
        return np.array([self.lambda_f, self.lambda_f, self.lambda_r, self.lambda_r])

    def cornering_stiffness(self, mu: float = 1.0, with_lambda: bool = True) -> np.ndarray:
        """Magic Formula slope at zero slip per wheel (4,), N/rad: B_i C λ_i μ F_z,i.

        ``with_lambda=False`` gives the CIM's μ = 1, λ = 1 reference B_i C F_z,i (SPEC §3).
        """
        lam = self.lam if with_lambda else np.ones(4)
        return self.b * self.c_shape * lam * mu * self.fz

    def as_array(self) -> np.ndarray:
        """Flat float64 vector (N_PARAMS,) for the numba kernels, indexed by ``P_*``."""
        return np.array([getattr(self, f.name) for f in fields(self)], dtype=np.float64)

    def replace(self, **changes: Any) -> VehicleParams:
        """Copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)


_FIELD_ORDER = [f.name for f in fields(VehicleParams)]


def _index(name: str) -> int:
    return _FIELD_ORDER.index(name)


# Index constants into VehicleParams.as_array(), looked up by field name (the array follows the
# dataclass field order, so the layout has one source: the dataclass).
P_M = _index("m")  # mass m, kg
P_IZ = _index("iz")  # yaw inertia I_z, kg m^2
P_REFF = _index("r_eff")  # effective wheel radius R_eff, m
P_LF = _index("lf")  # C.G. to front axle, m
P_LR = _index("lr")  # C.G. to rear axle, m
P_TF = _index("tf")  # front track, m
P_TR = _index("tr")  # rear track, m
P_BF = _index("b_f")  # Magic Formula stiffness factor B, front, 1/rad
P_BR = _index("b_r")  # Magic Formula stiffness factor B, rear, 1/rad
P_C = _index("c_shape")  # Magic Formula shape factor C, -
P_E = _index("e_curv")  # Magic Formula curvature factor E, -
P_LAMF = _index("lambda_f")  # peak-friction factor lambda, front axle, -
P_LAMR = _index("lambda_r")  # peak-friction factor lambda, rear axle, -
P_TAUM = _index("tau_m")  # motor torque lag time constant, s
P_TMAX = _index("t_max")  # motor torque limit per wheel, N m
P_RHO = _index("rho")  # air density, kg/m^3
P_CDA = _index("cd_a")  # drag area C_d A, m^2
P_CRR = _index("c_rr")  # rolling-resistance coefficient, -
P_G = _index("g")  # gravity, m/s^2
P_SR = _index("steering_ratio")  # steering ratio (steering-wheel / road-wheel angle), -
P_VMIN = _index("v_min")  # lower bound of the wheel longitudinal speed in the slip angle, m/s
N_PARAMS = len(_FIELD_ORDER)


def params_array(params: VehicleParams | np.ndarray) -> np.ndarray:
    """The float64 vector (N_PARAMS,) the kernels read, from a VehicleParams or an array."""
    if isinstance(params, VehicleParams):
        return params.as_array()
    p = np.ascontiguousarray(params, dtype=np.float64)
    if p.shape != (N_PARAMS,):
        raise ValueError(f"params must be VehicleParams or shape ({N_PARAMS},), got {p.shape}")
    return p


_META_KEYS = {"description", "name"}


def available_param_sets() -> list[str]:
    """Names of the parameter sets shipped in ``tv_sim/vehicles/*.yaml``."""
    base = resources.files("tv_sim").joinpath("vehicles")
    return sorted(p.name[:-5] for p in base.iterdir() if p.name.endswith(".yaml"))


def load_params(name_or_path: str | Path = "paper") -> VehicleParams:
    """Load a named parameter set (package data) or a user YAML file.

    The YAML is a flat mapping of ``VehicleParams`` field names to numbers (SI); keys
    ``name`` and ``description`` are ignored; missing fields take the ``paper`` defaults.
    Unknown keys, non-numbers and impossible values raise ``ValueError`` naming the field.
    """
    text_path = Path(name_or_path)
    if text_path.suffix in (".yaml", ".yml") or text_path.exists() or "/" in str(name_or_path):
        if not text_path.is_file():
            raise FileNotFoundError(f"vehicle parameter file not found: {text_path}")
        text = text_path.read_text()
        source = str(text_path)
    else:
        res = resources.files("tv_sim").joinpath("vehicles", f"{name_or_path}.yaml")
        if not res.is_file():
            raise ValueError(
                f"unknown vehicle parameter set {name_or_path!r}; "
                f"available: {available_param_sets()} (or pass a path to a YAML file)"
            )
        text = res.read_text()
        source = f"tv_sim/vehicles/{name_or_path}.yaml"
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"{source}: not valid YAML: {exc}") from exc
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError(f"{source}: expected a mapping of parameter names to numbers")
    unknown = sorted(set(data) - set(_FIELD_ORDER) - _META_KEYS)
    if unknown:
        raise ValueError(f"{source}: unknown parameter(s) {unknown}; known: {_FIELD_ORDER}")
    values = {k: v for k, v in data.items() if k in _FIELD_ORDER}
    try:
        return VehicleParams(**values)
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from exc


def validate_mu(mu: float | np.ndarray, name: str = "mu") -> np.ndarray:
    """Return μ as a float64 array; raise ``ValueError`` unless every value is in (0, 1.5]."""
    arr = np.asarray(mu, dtype=np.float64)
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0) or np.any(arr > MU_MAX):
        raise ValueError(f"{name} = {mu!r} is invalid: road friction must be in (0, {MU_MAX}]")
    return arr


@dataclass(frozen=True)
class SimConfig:
    """Timing: physics step, control period and agent period, s (SPEC.md §2).

    The control period must be an integer multiple of the physics step and the agent period
    an integer multiple of the control period (to 1e-9 relative).
    """

    dt_physics: float = 1e-3
    dt_control: float = 1e-2
    dt_agent: float = 0.5

    def __post_init__(self) -> None:
        for name in ("dt_physics", "dt_control", "dt_agent"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise ValueError(f"SimConfig.{name} = {v!r} is invalid: must be a real number")
            v = float(v)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"SimConfig.{name} = {v!r} is invalid: must be finite and > 0")
            object.__setattr__(self, name, v)
        for num, den in (("dt_control", "dt_physics"), ("dt_agent", "dt_control")):
            ratio = getattr(self, num) / getattr(self, den)
            if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-9 * ratio:
                raise ValueError(
                    f"SimConfig.{num} = {getattr(self, num)!r} is invalid: must be an integer "
                    f"multiple of {den} = {getattr(self, den)!r}"
                )

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return int(round(self.dt_control / self.dt_physics))

    @property
    def control_steps_per_agent(self) -> int:
        """Control periods per agent period."""
        return int(round(self.dt_agent / self.dt_control))
