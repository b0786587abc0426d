"""Controller parameters (SPEC §4): weights, bounds, CIM reference model, and the flat numba array.

`ControllerParams` is a frozen, validated dataclass; `load_controller_params` reads it from a named
preset (``presets/<name>.yaml`` next to this module) or a YAML file path. `controller_array` packs
the controller parameters together with the nominal vehicle parameters the controller needs into one
float64 array indexed by the ``C_*`` constants (so the numba kernels do not depend on the plant's
parameter layout).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

PRESET_DIR = Path(__file__).resolve().parent / "presets"
#: The recommended controller preset, the default of the ``tv`` commands and of the nodes'
#: ``preset`` parameter: ``envelope`` (beyond the paper: the paper's controller spins the car
#: where the car without torque vectoring stays on the road, docs/design.md); ``paper``
#: reproduces the paper.
RECOMMENDED_PRESET = "envelope"

#: Reference-model choices for the CIM understeer gradient.
REFERENCE_PLANT = "plant"  # plant's own μ = 1 linearisation: C_α,i = B_i C F_z,i (understeering)
REFERENCE_PAPER = "paper"  # paper's 16000 N/rad per tyre: OVERSTEERING, v_crit ≈ 98 km/h
REFERENCES = (REFERENCE_PLANT, REFERENCE_PAPER)

#: Command interpreters: the paper's (yaw-rate reference bounded by μ_nom g / vx only) and the
#: friction- and sideslip-aware ``envelope`` (μ̂ bound, β guard; see `cim` and docs/design.md).
CIM_PAPER = "paper"
CIM_ENVELOPE = "envelope"
CIMS = (CIM_PAPER, CIM_ENVELOPE)

# Flat controller-array layout (float64), consumed by the numba kernels.
C_M = 0  # mass, kg
C_IZ = 1  # yaw inertia, kg m^2
C_REFF = 2  # effective wheel radius, m
C_LF = 3  # C.G. to front axle, m
C_LR = 4  # C.G. to rear axle, m
C_TF = 5  # front track, m
C_TR = 6  # rear track, m
C_G = 7  # gravity, m/s^2
C_VMIN = 8  # speed guard for the CIM, m/s
C_KUS = 9  # reference understeer gradient, rad s^2/m
C_MUNOM = 10  # nominal friction of the reference, -
C_TAUR = 11  # yaw-rate reference time constant, s
C_WEX = 12  # W_E diagonal (Fx), 1/N^2 scale
C_WEY = 13  # W_E diagonal (Fy)
C_WEMZ = 14  # W_E diagonal (Gz)
C_TMAX = 15  # torque limit of correction and command, N m
C_AWTOL = 16  # anti-windup slip tolerance, N
C_AW = 17  # anti-windup on (1.0) / off (0.0)
# envelope CIM and friction estimator (unused by the paper's CIM)
C_CIM = 18  # 0.0 paper CIM, 1.0 envelope CIM
C_KYAW = 19  # yaw-rate bound factor k in |r_d| <= k mu_hat g / vx, -
C_KBETA = 20  # sideslip limit gain: beta_lim = atan(k_beta mu_hat g), s^2/m
C_BGUARD = 21  # |beta| / beta_lim at which the guard starts to lower the yaw demand, -
C_MUMIN = 22  # lower bound of mu_hat, -
C_MUTAU = 23  # estimator time constant while mu is observable, s
C_MUREC = 24  # recovery time constant towards mu_nom while it is not, s
C_MUEXC = 25  # predicted (mu = 1) lateral acceleration that makes mu observable, g
C_DT = 26  # control period, s
C_BF = 27  # nominal Magic Formula B, front, 1/rad
C_BR = 28  # nominal Magic Formula B, rear, 1/rad
C_CSH = 29  # nominal Magic Formula C, -
C_ECURV = 30  # nominal Magic Formula E, -
C_FZF = 31  # nominal front axle load lambda_f m g lr / L (mu = 1 peak force), N
C_FZR = 32  # nominal rear axle load lambda_r m g lf / L, N
N_CP = 33

#: controller state besides the correction u: the friction estimate mu_hat
E_MU = 0
N_EST = 1


@dataclass(frozen=True)
class ControllerParams:
    """Torque-vectoring controller parameters (SPEC §4 defaults).

    Attributes:
        w_e: diagonal of W_E for (Fx, Fy, Gz) errors (paper: 0.4, 0.02, 1500).
        w_df_min, w_df_max: bounds of the diagonal of W_df (paper: 40, 1000).
        w_df_manual: manual / fallback W_df diagonal, FL FR RL RR (paper: 100 each).
        tau_r: yaw-rate reference time constant in Gz* = I_z (r_d - r) / tau_r, s.
        mu_nom: friction the CIM assumes (normal high-friction driving), -.
        reference: ``"plant"`` (plant μ = 1 linearisation, understeering) or ``"paper"``
            (16000 N/rad per tyre; oversteering, critical speed ≈ 98 km/h).
        c_alpha_paper: per-tyre cornering stiffness of the ``"paper"`` reference, N/rad.
        t_max: torque limit for correction and command, N m; None = the vehicle's T_max.
        antiwindup: back-calculation anti-windup on the accumulated correction.
        antiwindup_tolerance: |T_act / R_eff| - |f_x| above which a wheel counts as saturated, N.
        command_stale_s: age after which the node falls back to the manual W_df, s.
        cim: ``"paper"`` (the paper's command interpreter) or ``"envelope"`` (friction- and
            sideslip-aware; the fields below are used only by it, see docs/design.md).
        yaw_bound_factor: k in |r_d| <= k mu_hat g / vx (Rajamani §8.5: 0.85), -.
        beta_limit_gain: k_beta in beta_lim = atan(k_beta mu_hat g), s^2/m (Rajamani's
            stability bound: 0.02; 0.0125 chosen by scripts/envelope_study.py).
        beta_guard_start: |beta| / beta_lim at which the yaw demand starts to fall to 0 at
            |beta| = beta_lim, -.
        mu_min: lower bound of the friction estimate, -.
        mu_tau: estimator time constant while friction is observable, s.
        mu_recover_tau: time constant of the return to mu_nom while it is not, s.
        mu_excitation: lateral acceleration the tyres would give at mu = 1 above which friction
            counts as observable, in g.
    """

    w_e: tuple[float, float, float] = (0.4, 0.02, 1500.0)
    w_df_min: float = 40.0
    w_df_max: float = 1000.0
    w_df_manual: tuple[float, float, float, float] = (100.0, 100.0, 100.0, 100.0)
    tau_r: float = 0.1
    mu_nom: float = 1.0
    reference: str = REFERENCE_PLANT
    c_alpha_paper: float = 16000.0
    t_max: float | None = None
    antiwindup: bool = True
    antiwindup_tolerance: float = 1.0
    command_stale_s: float = 1.5
    cim: str = CIM_PAPER
    yaw_bound_factor: float = 0.85
    beta_limit_gain: float = 0.0125
    beta_guard_start: float = 0.25
    mu_min: float = 0.1
    mu_tau: float = 0.05
    mu_recover_tau: float = 10.0
    mu_excitation: float = 0.15

    def __post_init__(self) -> None:
        object.__setattr__(self, "w_e", tuple(float(v) for v in self.w_e))
        object.__setattr__(self, "w_df_manual", tuple(float(v) for v in self.w_df_manual))
        if len(self.w_e) != 3 or not all(math.isfinite(v) and v > 0 for v in self.w_e):
            raise ValueError(f"w_e must be 3 finite positive values, got {self.w_e}")
        if not (math.isfinite(self.w_df_min) and math.isfinite(self.w_df_max)):
            raise ValueError("w_df bounds must be finite")
        if not 0 < self.w_df_min <= self.w_df_max:
            raise ValueError(
                f"need 0 < w_df_min <= w_df_max, got [{self.w_df_min}, {self.w_df_max}]"
            )
        if len(self.w_df_manual) != 4 or not all(
            math.isfinite(v) and self.w_df_min <= v <= self.w_df_max for v in self.w_df_manual
        ):
            raise ValueError(
                f"w_df_manual must be 4 finite values in [{self.w_df_min}, {self.w_df_max}], "
                f"got {self.w_df_manual}"
            )
        for name in ("tau_r", "mu_nom", "c_alpha_paper", "command_stale_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        if self.cim not in CIMS:
            raise ValueError(f"cim must be one of {CIMS}, got {self.cim!r}")
        for name in ("yaw_bound_factor", "beta_limit_gain", "mu_min", "mu_tau",
                     "mu_recover_tau", "mu_excitation"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        if not 0.0 <= self.beta_guard_start < 1.0:
            raise ValueError(f"beta_guard_start must be in [0, 1), got {self.beta_guard_start}")
        if not self.mu_min <= self.mu_nom:
            raise ValueError(f"need mu_min <= mu_nom, got {self.mu_min} > {self.mu_nom}")
        if self.reference not in REFERENCES:
            raise ValueError(f"reference must be one of {REFERENCES}, got {self.reference!r}")
        if self.t_max is not None and not (math.isfinite(self.t_max) and self.t_max > 0):
            raise ValueError(f"t_max must be None or finite > 0, got {self.t_max}")
        if not (math.isfinite(self.antiwindup_tolerance) and self.antiwindup_tolerance >= 0):
            raise ValueError("antiwindup_tolerance must be finite and >= 0")

    def replace(self, **changes: Any) -> ControllerParams:
        """Copy with fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    @property
    def w_df_manual_array(self) -> np.ndarray:
        """Manual W_df diagonal as a float64 (4,) array."""
        return np.array(self.w_df_manual, dtype=np.float64)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ControllerParams:
        """Build from a mapping (e.g. parsed YAML); unknown keys raise ValueError."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ValueError(f"unknown controller parameter(s): {sorted(unknown)}")
        kw = dict(data)
        for key in ("w_e", "w_df_manual"):
            if key in kw:
                kw[key] = tuple(kw[key])
        return cls(**kw)

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping (YAML-serialisable)."""
        d = dataclasses.asdict(self)
        d["w_e"] = list(self.w_e)
        d["w_df_manual"] = list(self.w_df_manual)
        return d


def load_controller_params(name_or_path: str | Path = "paper") -> ControllerParams:
    """Load a preset by name (``paper`` = ``default``; ``paper_16k``: the paper's 16000 N/rad
    oversteering reference) or a YAML file path.

    The YAML may hold the fields at top level or under a ``tv_controller`` key.
    """
    if name_or_path == "default":
        name_or_path = "paper"
    p = Path(name_or_path)
    if p.suffix not in (".yaml", ".yml"):
        p = PRESET_DIR / f"{name_or_path}.yaml"
    if not p.is_file():
        avail = sorted(q.stem for q in PRESET_DIR.glob("*.yaml"))
        raise FileNotFoundError(f"controller parameter file {p} not found (presets: {avail})")
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ValueError(f"{p}: not valid YAML: {' '.join(str(exc).split())}") from exc
    if isinstance(data, dict) and "tv_controller" in data:
        data = data["tv_controller"]
    if not isinstance(data, dict):
        raise ValueError(f"{p}: expected a mapping of controller parameter names to values")
    return ControllerParams.from_dict(data)


def cornering_stiffness(vp: Any, cp: ControllerParams) -> tuple[float, float]:
    """Per-tyre cornering stiffness (front, rear) of the CIM reference model, N/rad.

    ``plant``: the plant's Magic-Formula slope at zero slip with μ = 1, λ = 1: B_i C F_z,i.
    ``paper``: cp.c_alpha_paper on both axles (oversteering with lf > lr).
    """
    if cp.reference == REFERENCE_PAPER:
        return float(cp.c_alpha_paper), float(cp.c_alpha_paper)
    fz = np.asarray(vp.fz, dtype=np.float64)
    return float(vp.b_f * vp.c_shape * fz[0]), float(vp.b_r * vp.c_shape * fz[2])


def understeer_gradient(vp: Any, cp: ControllerParams) -> float:
    """K_us = (m / L)(lr / C_α,f,axle - lf / C_α,r,axle), rad s^2/m (> 0 understeer)."""
    c_f, c_r = cornering_stiffness(vp, cp)
    L = vp.lf + vp.lr
    return float(vp.m / L * (vp.lr / (2.0 * c_f) - vp.lf / (2.0 * c_r)))


def critical_speed(vp: Any, cp: ControllerParams) -> float:
    """Critical speed sqrt(-L / K_us) of an oversteering reference, m/s (inf if understeering)."""
    k = understeer_gradient(vp, cp)
    return math.inf if k >= 0 else math.sqrt(-(vp.lf + vp.lr) / k)


def controller_array(vp: Any, cp: ControllerParams | None = None,
                     dt_control: float = 0.01) -> np.ndarray:
    """Pack nominal vehicle + controller parameters into the flat float64 array (``C_*``);
    ``dt_control`` is the control period (s) the friction estimator integrates over."""
    cp = cp or ControllerParams()
    a = np.zeros(N_CP, dtype=np.float64)
    a[C_M] = vp.m
    a[C_IZ] = vp.iz
    a[C_REFF] = vp.r_eff
    a[C_LF] = vp.lf
    a[C_LR] = vp.lr
    a[C_TF] = vp.tf
    a[C_TR] = vp.tr
    a[C_G] = vp.g
    a[C_VMIN] = vp.v_min
    a[C_KUS] = understeer_gradient(vp, cp)
    a[C_MUNOM] = cp.mu_nom
    a[C_TAUR] = cp.tau_r
    a[C_WEX : C_WEMZ + 1] = cp.w_e
    a[C_TMAX] = vp.t_max if cp.t_max is None else cp.t_max
    a[C_AWTOL] = cp.antiwindup_tolerance
    a[C_AW] = 1.0 if cp.antiwindup else 0.0
    a[C_CIM] = 1.0 if cp.cim == CIM_ENVELOPE else 0.0
    a[C_KYAW] = cp.yaw_bound_factor
    a[C_KBETA] = cp.beta_limit_gain
    a[C_BGUARD] = cp.beta_guard_start
    a[C_MUMIN] = cp.mu_min
    a[C_MUTAU] = cp.mu_tau
    a[C_MUREC] = cp.mu_recover_tau
    a[C_MUEXC] = cp.mu_excitation
    if not (math.isfinite(dt_control) and dt_control > 0):
        raise ValueError(f"dt_control must be finite and > 0, got {dt_control}")
    a[C_DT] = dt_control
    a[C_BF] = vp.b_f
    a[C_BR] = vp.b_r
    a[C_CSH] = vp.c_shape
    a[C_ECURV] = vp.e_curv
    L = vp.lf + vp.lr
    a[C_FZF] = vp.lambda_f * vp.m * vp.g * vp.lr / L
    a[C_FZR] = vp.lambda_r * vp.m * vp.g * vp.lf / L
    return a


def initial_estimate(c: np.ndarray) -> np.ndarray:
    """Controller state besides u at the start of a run: mu_hat = mu_nom (``E_*`` layout)."""
    est = np.zeros(N_EST)
    est[E_MU] = c[C_MUNOM]
    return est


def validate_w_df(
    w: Any, lo: float = 40.0, hi: float = 1000.0
) -> tuple[np.ndarray, int]:
    """Check and clip a W_df diagonal.

    Returns (w_clipped float64 (4,) — or (..., 4) for a stack —, number of entries clipped).
    Raises ValueError for a wrong length or any non-finite entry.
    """
    try:
        arr = np.array(w, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"W_df must be numeric, got {w!r}") from exc
    if arr.ndim == 0 or arr.shape[-1] != 4:
        raise ValueError(f"W_df must have 4 entries (FL, FR, RL, RR), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"W_df must be finite, got {arr.tolist()}")
    clipped = np.clip(arr, lo, hi)
    return clipped, int(np.count_nonzero(clipped != arr))
