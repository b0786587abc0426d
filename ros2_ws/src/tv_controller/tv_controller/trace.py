"""Trace of one closed-loop run: the per-control-step column layout (``T_*``) and `Trace`.

Row k holds the state x(t_k), the driver inputs held over step k, the tyre forces, the desired,
actual and error C.G. forces, the performance index P, the commanded torque, the accumulated
correction, the W_df used and the sideslip β(t_k). SI units throughout.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tv_sim.vehicle import N_STATE

T_T = 0  # time t_k, s
T_STATE = 1  # state x(t_k) (10,)
T_DELTA = 11  # road-wheel steer δ_k, rad
T_TFF = 12  # driver torque T_ff (4,), N m
T_FX = 16  # wheel-frame longitudinal tyre force (4,), N
T_FY = 20  # wheel-frame lateral tyre force (4,), N
T_DES = 24  # desired C.G. forces F* (3,), N, N, N m
T_ACT = 27  # actual C.G. forces F (3,)
T_ERR = 30  # error E = F* − F (3,)
T_P = 33  # performance index P
T_TORQUE = 34  # commanded torque T_cmd (4,), N m
T_CORR = 38  # accumulated correction u_k (4,), N m
T_WDF = 42  # W_df used (4,)
T_BETA = 46  # sideslip β(t_k), rad
T_MUHAT = 47  # friction estimate μ̂ the CIM used at step k (envelope; μ_nom for paper), -
N_TRACE = 48

WHEELS = ("FL", "FR", "RL", "RR")
STATE_NAMES = ("vx", "vy", "psi", "r", "X", "Y", "tact_FL", "tact_FR", "tact_RL", "tact_RR")
FORCE_NAMES = ("Fx", "Fy", "Gz")


def trace_column_names() -> list[str]:
    """Column names of the trace table, in `N_TRACE` order (SI units)."""
    names = ["t", *STATE_NAMES, "delta"]
    names += [f"tff_{w}" for w in WHEELS]
    names += [f"fx_{w}" for w in WHEELS] + [f"fy_{w}" for w in WHEELS]
    for kind in ("desired", "actual", "error"):
        names += [f"{kind}_{f}" for f in FORCE_NAMES]
    names += ["P"]
    names += [f"torque_{w}" for w in WHEELS] + [f"correction_{w}" for w in WHEELS]
    names += [f"w_df_{w}" for w in WHEELS] + ["beta", "mu_hat"]
    assert len(names) == N_TRACE
    return names


@dataclass
class Trace:
    """Per-control-step trace of one run (SI units). ``data`` is (K_run, N_TRACE) in the
    ``T_*`` column layout; the properties are views. ``x_final`` is the state after the last
    step (at t_end)."""

    data: np.ndarray
    x_final: np.ndarray
    terminated: bool
    t_end: float
    mu: float
    v0: float
    tv_enabled: bool = True
    n_clipped: int = 0

    def _cols(self, start: int, n: int) -> np.ndarray:
        return self.data[:, start : start + n]

    @property
    def t(self) -> np.ndarray:
        return self.data[:, T_T]

    @property
    def state(self) -> np.ndarray:
        return self._cols(T_STATE, N_STATE)

    @property
    def delta(self) -> np.ndarray:
        return self.data[:, T_DELTA]

    @property
    def tff(self) -> np.ndarray:
        return self._cols(T_TFF, 4)

    @property
    def fx(self) -> np.ndarray:
        return self._cols(T_FX, 4)

    @property
    def fy(self) -> np.ndarray:
        return self._cols(T_FY, 4)

    @property
    def desired(self) -> np.ndarray:
        return self._cols(T_DES, 3)

    @property
    def actual(self) -> np.ndarray:
        return self._cols(T_ACT, 3)

    @property
    def error(self) -> np.ndarray:
        return self._cols(T_ERR, 3)

    @property
    def P(self) -> np.ndarray:  # noqa: N802 - the paper's symbol
        return self.data[:, T_P]

    @property
    def torque(self) -> np.ndarray:
        return self._cols(T_TORQUE, 4)

    @property
    def correction(self) -> np.ndarray:
        return self._cols(T_CORR, 4)

    @property
    def w_df(self) -> np.ndarray:
        return self._cols(T_WDF, 4)

    @property
    def beta(self) -> np.ndarray:
        return self.data[:, T_BETA]

    @property
    def mu_hat(self) -> np.ndarray:
        return self.data[:, T_MUHAT]

    def __len__(self) -> int:
        return self.data.shape[0]

    def columns(self) -> dict[str, np.ndarray]:
        """Mapping column name → 1-D array (names from `trace_column_names`)."""
        return {n: self.data[:, i] for i, n in enumerate(trace_column_names())}
