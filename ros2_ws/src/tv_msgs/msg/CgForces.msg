# Desired, actual and error forces at the centre of gravity, and the allocator's cost.
# Vector order: [Fx (longitudinal) [N], Fy (lateral) [N], Gz (yaw moment) [N*m]], body frame, ISO 8855.

std_msgs/Header header      # stamp: sim time of the VehicleState these forces belong to
uint64 step                 # control-step counter of that VehicleState
float64[3] desired          # command interpreter output [Fx*, Fy*, Gz*] [N, N, N*m]
float64[3] actual           # forces from the tyres [Fx, Fy, Gz] [N, N, N*m]
float64[3] error            # E = desired - actual [N, N, N*m]
float64 performance_index   # P = 1/2 [(E - J dF)' W_E (E - J dF) + dF' W_df dF] [-]
float64[4] w_df             # diagonal of W_df used for this step, wheel order FL, FR, RL, RR [-]
