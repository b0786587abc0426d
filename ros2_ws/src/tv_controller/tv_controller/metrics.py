"""Run metrics of SPEC §7 (max |e_x|, RMS errors, max |β|, termination, …), from a trace or from
per-step arrays however they were obtained (in-process, the ROS graph's topics, a recording)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from tv_controller.params import C_IZ, C_TAUR
from tv_controller.trace import Trace


@dataclass(frozen=True)
class Metrics:
    """Per-run metrics (SPEC §7), SI except ``max_abs_beta_deg``.

    max_abs_ex / max_abs_ey: max |e_x|, |e_y| (N); rms_ex, rms_ey: N; rms_emz: N m;
    max_abs_beta_deg: max |β| incl. the final state (deg); terminated: |β| > 8° reached;
    t_end: time of the final state (s); mean_P: mean performance index;
    rms_yaw_rate_error: RMS of r_d − r (rad/s); n_steps: control steps run.
    """

    max_abs_ex: float
    rms_ex: float
    rms_ey: float
    rms_emz: float
    max_abs_beta_deg: float
    terminated: bool
    t_end: float
    mean_P: float  # noqa: N815 - the paper's symbol
    max_abs_ey: float
    rms_yaw_rate_error: float
    n_steps: int

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def metrics_from_arrays(error: np.ndarray, desired_gz: np.ndarray, P: np.ndarray,  # noqa: N803
                        beta: np.ndarray, terminated: bool, t_end: float,
                        c: np.ndarray) -> Metrics:
    """Metrics of SPEC §7 from per-step arrays, however they were obtained (in-process trace,
    the ROS graph's topics or a recording).

    error (K, 3) and P (K,) of the K control steps run, desired_gz (K,) Gz* (for r_d − r),
    beta (≥ K,) sideslip [rad] of every state including the final one, t_end time of the final
    state [s]; ``c`` is the controller array (τ_r, I_z).
    """
    e = np.asarray(error, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(beta, dtype=np.float64)
    max_beta = math.degrees(float(np.max(np.abs(b)))) if b.size else float("nan")
    if e.shape[0] == 0:
        nan = float("nan")
        return Metrics(nan, nan, nan, nan, max_beta, bool(terminated), float(t_end), nan, nan,
                       nan, 0)
    yaw_err = np.asarray(desired_gz, dtype=np.float64) * c[C_TAUR] / c[C_IZ]  # Gz* = I_z(r_d−r)/τ_r
    return Metrics(
        max_abs_ex=float(np.max(np.abs(e[:, 0]))),
        rms_ex=float(np.sqrt(np.mean(e[:, 0] ** 2))),
        rms_ey=float(np.sqrt(np.mean(e[:, 1] ** 2))),
        rms_emz=float(np.sqrt(np.mean(e[:, 2] ** 2))),
        max_abs_beta_deg=max_beta,
        terminated=bool(terminated),
        t_end=float(t_end),
        mean_P=float(np.mean(P)),
        max_abs_ey=float(np.max(np.abs(e[:, 1]))),
        rms_yaw_rate_error=float(np.sqrt(np.mean(yaw_err**2))),
        n_steps=int(e.shape[0]),
    )


def compute_metrics(trace: Trace, c: np.ndarray) -> Metrics:
    """Metrics of a trace; ``c`` is the controller array (for τ_r / I_z in r_d − r)."""
    beta_final = math.atan2(trace.x_final[1], trace.x_final[0])
    beta = np.append(trace.beta, beta_final)
    return metrics_from_arrays(trace.error, trace.desired[:, 2], trace.P, beta,
                               trace.terminated, trace.t_end, c)
