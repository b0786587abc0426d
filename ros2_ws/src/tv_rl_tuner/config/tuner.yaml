# Parameters of the tv_tuner node: publishes W_df on /tv/w_df every agent period (2 Hz).
# Deploy next to your own stack with remapping, e.g.
#   tv_tuner --ros-args --params-file tuner.yaml -p mode:=policy -p policy_path:=ckpt.pt \
#            -p inputs:=standard -r /tv/odom:=/my/odom -r /tv/imu:=/my/imu \
#            -r /tv/driver_input:=/my/driver
tv_tuner:
  ros__parameters:
    use_sim_time: false
    mode: manual                       # manual | ga | policy | random
    manual_w_df: [100.0, 100.0, 100.0, 100.0]
    ga_path: ""                        # tv ga result JSON (mode ga)
    policy_path: ""                    # tv train checkpoint (mode policy); "" = shipped policy
    domain_guard: false                # mode policy: manual W_df where the observation leaves
                                       # the policy's training box (tv_rl_tuner/domain_guard.py)
    domain_guard_box: ""               # tv guard's file; "": POLICY.guard.json beside the
                                       # policy (inputs standard: POLICY.standard.guard.json
                                       # if there is one), else calibrated at configure (4–7 s)
    seed: 0                            # mode random
    trigger: timer                     # timer: every agent_period on the node clock;
                                       # state: on each /tv/vehicle_state whose step starts an
                                       # agent period (deterministic lockstep)
    agent_period: 0.5                  # [s]
    control_period: 0.01               # [s] of the incoming state (trigger: state)
    state_timeout: 0.1                 # policy: no /tv/vehicle_state for this long [s] -> manual
    preset: envelope                   # controller parameter set (CIM for the observation)
    vehicle: paper                     # vehicle parameter set (geometry for the observation)
    lifecycle: false                   # true: managed node (configure/activate by a lifecycle
                                       # manager; inactive -> nothing on /tv/w_df)
    inputs: vehicle_state              # vehicle_state | standard (/tv/odom + /tv/imu +
                                       # /tv/driver_input, remappable)
    input_qos: reliable                # standard inputs: reliable | sensor_data (best effort)
    base_frame: base_link              # standard inputs: frame of the odometry twist and the IMU
    stamp_tolerance: 0.005             # standard inputs: pair by stamp, nearest within [s]; 0 exact
    yaw_acceleration: bdf2             # standard inputs: r_dot from 3 yaw rates (or backward: 2)
