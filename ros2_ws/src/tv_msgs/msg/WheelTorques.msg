# Wheel torque command from the torque-vectoring controller for one control step.
# Wheel order: FL, FR, RL, RR.

std_msgs/Header header      # stamp: sim time of the VehicleState this answers
uint64 step                 # step of the VehicleState this command answers
float64[4] torque           # commanded total wheel torque T_cmd = T_ff + correction [N*m]
float64[4] correction       # torque-vectoring correction delta_T (accumulated) [N*m]
