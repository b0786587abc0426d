"""Tyre model of the plant (SPEC.md §3): slip angle, lateral Magic Formula, combined slip.

    α    = atan2(v_c, max(v_l, v_min))                       (wheel-frame velocity v_l, v_c)
    f_y0 = −D sin(C atan(B α − E (B α − atan(B α))))         D = λ μ F_z
    f_x  = clip(T_act / R_eff, −D, +D)                       (quasi-static wheel)
    f_y  = f_y0 · sqrt(1 − (f_x / D)²)                       (friction ellipse)

The sign makes the force oppose the slip angle (ISO 8855: positive α gives a negative lateral
force). The slope at α = 0 is −B C D (the linearised cornering stiffness B C D, N/rad).

The ``*_nb`` kernels are inlined into the vehicle kernels (``inline="always"``), so the single and
the vectorised batch plant evaluate the very same operations.
"""

from __future__ import annotations

import math

import numba

__all__ = [
    "atan_nb",
    "magic_formula_lateral_nb",
    "peak_slip_angle",
    "sin_nb",
    "slip_angle_nb",
    "wheel_forces_nb",
]


@numba.njit(cache=True, error_model="numpy", inline="always")
def slip_angle_nb(v_long: float, v_lat: float, v_min: float) -> float:
    """Slip angle α, rad, from the wheel-frame velocity (v_l, v_c), m/s, with the v_min floor.

    atan of the ratio equals atan2(v_c, max(v_l, v_min)) because the denominator is > 0.
    """
    return atan_nb(v_lat / max(v_long, v_min))


@numba.njit(cache=True, error_model="numpy", inline="always")
def magic_formula_lateral_nb(alpha: float, b: float, c: float, e: float, d: float) -> float:
    """Pure lateral force f_y0, N, at slip angle ``alpha`` (rad) with peak ``d`` (N)."""
    ba = b * alpha
    return -d * sin_nb(c * atan_nb(ba - e * (ba - atan_nb(ba))))


@numba.njit(cache=True, error_model="numpy", inline="always")
def wheel_forces_nb(
    alpha: float, f_drive: float, b: float, c: float, e: float, d: float
) -> tuple[float, float]:
    """Wheel-frame (f_x, f_y), N: the drive force ``f_drive`` = T_act / R_eff clipped to ±D and
    the Magic Formula lateral force reduced by the friction ellipse."""
    fy0 = magic_formula_lateral_nb(alpha, b, c, e, d)
    fx = f_drive
    if fx > d:
        fx = d
    elif fx < -d:
        fx = -d
    q = fx / d
    arg = 1.0 - q * q
    if arg < 0.0:
        arg = 0.0
    return fx, fy0 * math.sqrt(arg)


def peak_slip_angle(b: float, c: float, e: float) -> float:
    """Slip angle of the force peak, rad: solves B α − E(B α − atan B α) = tan(π / (2C)).

    Requires 1 < C < 2 (otherwise the curve has no interior peak).
    """
    if not 1.0 < c < 2.0:
        raise ValueError(f"c_shape = {c!r}: the Magic Formula has a peak only for 1 < C < 2")
    target = math.tan(math.pi / (2.0 * c))
    lo, hi = 0.0, 1.0
    while hi - e * (hi - math.atan(hi)) < target:
        hi *= 2.0
    for _ in range(200):  # bisection on the monotone inner function of u = B α
        mid = 0.5 * (lo + hi)
        if mid - e * (mid - math.atan(mid)) < target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi) / b


# ------------------------------------------------------- branch-light elementary functions
# Cephes-style atan and sin (≤ 1 and ≤ 2 ulp against libm over the plant's ranges; tested). They
# are pure arithmetic, so LLVM can vectorise the batch kernel over vehicles (no SVML here); the
# single-vehicle kernel uses the very same functions, which keeps batch == single bitwise.
_PIO2 = math.pi / 2
_PIO4 = math.pi / 4
_T3P8 = 2.41421356237309504880  # tan(3π/8)
_MOREBITS = 6.123233995736765886130e-17
_AP0, _AP1, _AP2, _AP3, _AP4 = (
    -8.750608600031904122785e-1,
    -1.615753718733365076637e1,
    -7.500855792314704667340e1,
    -1.228866684490136173410e2,
    -6.485021904942025371773e1,
)
_AQ0, _AQ1, _AQ2, _AQ3, _AQ4 = (
    2.485846490142306297962e1,
    1.650270098316988542046e2,
    4.328810604912902668951e2,
    4.853903996359136964868e2,
    1.945506571482613964425e2,
)
_S0, _S1, _S2, _S3, _S4, _S5 = (
    1.58962301576546568060e-10,
    -2.50507477628578072866e-8,
    2.75573136213857245213e-6,
    -1.98412698295895385996e-4,
    8.33333333332211858878e-3,
    -1.66666666666666307295e-1,
)
_C0, _C1, _C2, _C3, _C4, _C5 = (
    -1.13585365213876817300e-11,
    2.08757008419747316778e-9,
    -2.75573141792967388112e-7,
    2.48015872888517045348e-5,
    -1.38888888888730564116e-3,
    4.16666666666665929218e-2,
)
_DP1, _DP2, _DP3 = 7.85398125648498535156e-1, 3.77489470793079817668e-8, 2.69515142907905952645e-15


@numba.njit(cache=True, error_model="numpy", inline="always")
def atan_nb(x: float) -> float:
    """Arc tangent, rad (Cephes atan: rational approximation on three reduced ranges)."""
    a = abs(x)
    if a > _T3P8:
        y0 = _PIO2
        mb = _MOREBITS
        t = -1.0 / a
    elif a <= 0.66:
        y0 = 0.0
        mb = 0.0
        t = a
    else:
        y0 = _PIO4
        mb = 0.5 * _MOREBITS
        t = (a - 1.0) / (a + 1.0)
    z = t * t
    pz = (((_AP0 * z + _AP1) * z + _AP2) * z + _AP3) * z + _AP4
    qz = ((((z + _AQ0) * z + _AQ1) * z + _AQ2) * z + _AQ3) * z + _AQ4
    r = y0 + ((t * (z * pz / qz) + t) + mb)
    return -r if x < 0.0 else r


@numba.njit(cache=True, error_model="numpy", inline="always")
def sin_nb(x: float) -> float:
    """Sine (Cephes sin, octant reduction with a 3-part π/4); accurate for |x| < 1e8."""
    a = abs(x)
    y = math.floor(a / _PIO4)
    j = int(y)
    if j & 1:
        j += 1
        y += 1.0
    j = j & 7
    neg = x < 0.0
    if j > 3:
        neg = not neg
        j -= 4
    z = ((a - y * _DP1) - y * _DP2) - y * _DP3
    zz = z * z
    if j == 1 or j == 2:
        r = (
            1.0
            - 0.5 * zz
            + zz * zz * (((((_C0 * zz + _C1) * zz + _C2) * zz + _C3) * zz + _C4) * zz + _C5)
        )
    else:
        r = z + z * zz * (((((_S0 * zz + _S1) * zz + _S2) * zz + _S3) * zz + _S4) * zz + _S5)
    return -r if neg else r
