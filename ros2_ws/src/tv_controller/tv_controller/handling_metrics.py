"""Metrics of the standard handling tests, from time series (pure numpy, SI in, % / m / s out).

**FMVSS 126** (49 CFR 571.126, electronic stability control), sine with dwell (S7.9): a
steering-wheel sine of 0.7 Hz held for 0.5 s at its second peak; ``t_start`` is the beginning of
steer (BOS) and ``t_complete`` the completion of steer (COS, t_start + 1/0.7 + 0.5 s).

- lateral stability (S5.2.1, S5.2.2): the yaw rate 1.00 s and 1.75 s after COS, as a share of
  ψ̇_peak, "the first peak value of yaw rate recorded after the steering wheel angle changes
  sign" (the peak between the first and the second steering peak, in the direction of the
  dwell); limits 35 % and 20 %;
- responsiveness (S5.2.3): the lateral displacement of the C.G. from its initial straight path
  1.07 s after BOS, ≥ 1.83 m for a vehicle of GVWR ≤ 3 500 kg (for amplitudes of 5A and more).

**ISO 7401** (lateral transient response, step steer): the yaw-rate response time (from 50 % of
the steering input to 90 % of the steady-state yaw rate), the peak response time and the
overshoot (peak / steady state − 1).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike

#: FMVSS 126 limits: yaw-rate ratios (%) 1.0 s and 1.75 s after COS, lateral displacement (m)
FMVSS_RATIO_1S = 35.0
FMVSS_RATIO_175S = 20.0
FMVSS_LATERAL_M = 1.83
FMVSS_LATERAL_TIME_S = 1.07


def _interp(t: np.ndarray, y: np.ndarray, at: float) -> float:
    """y(at) by linear interpolation; NaN outside the samples."""
    if t.size == 0 or at < t[0] or at > t[-1]:
        return float("nan")
    return float(np.interp(at, t, y))


@dataclass(frozen=True)
class SineWithDwellResult:
    """FMVSS 126 metrics of one run (NaN where the run ended before the instant)."""

    yaw_rate_peak: float  # ψ̇_peak, rad/s (signed)
    ratio_1s_pct: float  # |ψ̇(COS + 1 s)| / |ψ̇_peak|, %
    ratio_175s_pct: float  # |ψ̇(COS + 1.75 s)| / |ψ̇_peak|, %
    lateral_displacement_m: float  # |Y(BOS + 1.07 s) − Y(BOS)| from the initial path, m
    stable: bool  # both ratios within their limits (and the run reached COS + 1.75 s)
    responsive: bool  # lateral displacement ≥ 1.83 m

    def to_dict(self) -> dict[str, float | bool]:
        return asdict(self)


def sine_with_dwell_metrics(
    t: ArrayLike, yaw_rate: ArrayLike, steer: ArrayLike, x: ArrayLike, y: ArrayLike,
    psi0: float, t_start: float, t_complete: float,
) -> SineWithDwellResult:
    """FMVSS 126 metrics from a run: time t (s), yaw rate (rad/s), steering angle (any unit:
    only its sign change is used), C.G. position x, y (m, inertial), initial heading psi0 (rad),
    beginning and completion of steer (s)."""
    t = np.asarray(t, dtype=np.float64)
    r = np.asarray(yaw_rate, dtype=np.float64)
    d = np.asarray(steer, dtype=np.float64)
    xs = np.asarray(x, dtype=np.float64)
    ys = np.asarray(y, dtype=np.float64)
    if not (t.shape == r.shape == d.shape == xs.shape == ys.shape) or t.ndim != 1:
        raise ValueError("t, yaw_rate, steer, x and y must be 1-D arrays of one length")
    on = (t >= t_start) & (t <= t_complete)
    idx = np.flatnonzero(on)
    peak = float("nan")
    if idx.size:
        first_sign = np.sign(d[idx][np.flatnonzero(d[idx] != 0.0)[:1]])
        if first_sign.size:
            flipped = idx[np.sign(d[idx]) == -first_sign[0]]
            if flipped.size:
                seg = np.arange(flipped[0], idx[-1] + 1)
                # the yaw-rate peak in the direction of the second steering half-wave
                k = seg[np.argmax(-first_sign[0] * r[seg])]
                peak = float(r[k])
    r1 = _interp(t, r, t_complete + 1.0)
    r175 = _interp(t, r, t_complete + 1.75)
    ratio1 = 100.0 * abs(r1) / abs(peak) if math.isfinite(peak) and peak != 0 else float("nan")
    ratio175 = (100.0 * abs(r175) / abs(peak) if math.isfinite(peak) and peak != 0
                else float("nan"))
    # lateral displacement from the initial straight path (heading psi0 through the BOS point)
    x0, y0 = _interp(t, xs, t_start), _interp(t, ys, t_start)
    t_lat = t_start + FMVSS_LATERAL_TIME_S
    x1, y1 = _interp(t, xs, t_lat), _interp(t, ys, t_lat)
    lat = abs(-(x1 - x0) * math.sin(psi0) + (y1 - y0) * math.cos(psi0))
    stable = bool(ratio1 <= FMVSS_RATIO_1S and ratio175 <= FMVSS_RATIO_175S)
    return SineWithDwellResult(peak, ratio1, ratio175, lat, stable,
                               bool(lat >= FMVSS_LATERAL_M))


@dataclass(frozen=True)
class StepSteerResult:
    """ISO 7401 step-steer metrics of one run."""

    yaw_rate_steady: float  # mean yaw rate over the last ``steady_window`` s, rad/s
    response_time_s: float  # 50 % steer → 90 % of steady yaw rate, s
    peak_response_time_s: float  # 50 % steer → peak yaw rate, s
    overshoot_pct: float  # (peak / steady − 1) · 100, %

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def step_steer_metrics(t: ArrayLike, yaw_rate: ArrayLike, steer: ArrayLike,
                       steady_window: float = 1.0) -> StepSteerResult:
    """ISO 7401 metrics: time t (s), yaw rate (rad/s), steering angle (any unit) of a step
    steer; the steady state is the mean over the last ``steady_window`` s of the run."""
    t = np.asarray(t, dtype=np.float64)
    r = np.asarray(yaw_rate, dtype=np.float64)
    d = np.asarray(steer, dtype=np.float64)
    if not (t.shape == r.shape == d.shape) or t.ndim != 1 or t.size < 2:
        raise ValueError("t, yaw_rate and steer must be 1-D arrays of one length (≥ 2)")
    nan = float("nan")
    final = d[-1]
    if final == 0.0:
        return StepSteerResult(nan, nan, nan, nan)
    tail = t >= t[-1] - steady_window
    r_ss = float(np.mean(r[tail]))
    k50 = int(np.argmax(d / final >= 0.5))
    t50 = float(t[k50])
    s = math.copysign(1.0, r_ss) if r_ss != 0 else 1.0
    after = np.arange(k50, t.size)
    reached = after[s * r[after] >= 0.9 * abs(r_ss)]
    t90 = float(t[reached[0]]) - t50 if reached.size else nan
    kp = after[np.argmax(s * r[after])]
    over = 100.0 * (s * r[kp] / abs(r_ss) - 1.0) if r_ss != 0 else nan
    return StepSteerResult(r_ss, t90, float(t[kp]) - t50, over)
