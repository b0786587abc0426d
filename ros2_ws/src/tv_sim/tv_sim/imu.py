"""What an IMU at the C.G. of the simulated car measures (the sim node's ``/tv/imu``).

    a_x = Σ F_x,i / m ,   a_y = Σ F_y,i / m        (base_link, ISO 8855)
    F_x,i = f_x,i cos δ_i − f_y,i sin δ_i ,  F_y,i = f_x,i sin δ_i + f_y,i cos δ_i   (δ_rear = 0)

the body-frame specific force of the tyre forces (the centripetal part included: a_y = v̇y + vx r).
Aerodynamic drag and rolling resistance are left out, so that m a_x is the tyre-force sum the
controller compares with its demand, as with the tyre forces of ``/tv/vehicle_state``; on a
vehicle the accelerometer includes them (docs/design.md, "Standard inputs"). The car is level, so
gravity has no x, y component; the ``z`` axis reads +g (REP 145: an accelerometer at rest
measures the reaction to gravity, upwards).

Pure numpy (no numba): the sim node and the in-process reference of the standard-input graph
call it alike.
"""

from __future__ import annotations

import math

import numpy as np

from tv_sim.params import P_G, P_M


def cg_accelerations(fx: np.ndarray, fy: np.ndarray, delta: float,
                     p: np.ndarray) -> tuple[float, float, float]:
    """(a_x, a_y, a_z) [m/s²] in base_link from the wheel-frame tyre forces fx, fy (4,) [N]
    (FL, FR, RL, RR), the road-wheel steer δ [rad] of both front wheels and the vehicle
    parameter array ``p`` (`VehicleParams.as_array`); a_z = +g."""
    cd, sd = math.cos(delta), math.sin(delta)
    sum_x = (fx[0] * cd - fy[0] * sd) + (fx[1] * cd - fy[1] * sd) + fx[2] + fx[3]
    sum_y = (fx[0] * sd + fy[0] * cd) + (fx[1] * sd + fy[1] * cd) + fy[2] + fy[3]
    m = p[P_M]
    return float(sum_x / m), float(sum_y / m), float(p[P_G])
