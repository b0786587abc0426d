# Driver (or manoeuvre player) inputs for one control step.
# Wheel order in every array: FL, FR, RL, RR. Axes: ISO 8855 (x forward, y left, z up).

std_msgs/Header header      # stamp: sim time of the sample; frame_id: "base_link"
uint64 step                 # control-step counter (0, 1, 2, ...); gaps reveal lost samples
float64 steering_angle      # road-wheel angle delta_f of both front wheels [rad], positive = left
float64[4] drive_torque     # driver torque demand T_ff per wheel [N*m], positive = traction
