# Plant state and tyre forces at one control step, published by the simulator (or a vehicle stack).
# Wheel order in every array: FL, FR, RL, RR. Axes: ISO 8855 (x forward, y left, z up).

std_msgs/Header header      # stamp: sim time of the sample; frame_id: "base_link"
uint64 step                 # control-step counter; gaps reveal lost samples

# The six states of the double-track model
float64 vx                  # longitudinal velocity in the body frame [m/s]
float64 vy                  # lateral velocity in the body frame [m/s], positive = left
float64 yaw                 # yaw angle psi in the inertial frame [rad], counter-clockwise positive
float64 yaw_rate            # yaw rate r [rad/s], counter-clockwise positive
float64 x                   # C.G. position X in the inertial frame [m]
float64 y                   # C.G. position Y in the inertial frame [m]

float64 sideslip            # vehicle sideslip angle beta = atan2(vy, vx) [rad]
float64 steering_angle      # road-wheel angle delta_f applied during this step [rad]
float64[4] tire_fx          # longitudinal tyre force in each wheel frame [N]
float64[4] tire_fy          # lateral tyre force in each wheel frame [N]
float64[4] wheel_torque     # torque the motors actually deliver T_act [N*m]
float64 mu                  # road friction coefficient (ground truth: logging and evaluation only,
                            # no controller or policy may read it) [-]
bool terminated             # true once |sideslip| > 8 deg: the run is over
