# Parameters of the tv_controller node (CIM + torque-vectoring allocator).
tv_controller:
  ros__parameters:
    use_sim_time: false
    preset: envelope                   # controller parameter set (W_E, W_df bounds, manual W_df,
                                       # CIM; envelope: the recommended, paper: the paper's)
    vehicle: paper                     # vehicle parameter set the controller assumes (geometry)
    manual_w_df: [100.0, 100.0, 100.0, 100.0]  # fallback weights (paper's manual tuning)
    w_df_timeout: 1.5                  # /tv/w_df older than this [s] -> manual weights
    wait_for_weights: false            # lockstep: wait for the tuner's W_df of each agent step
    weights_timeout: 0.5               # ... at most this long [s] wall, then fall back
    agent_period: 0.5                  # [s] tuner period (for wait_for_weights)
    control_period: 0.01               # [s] (for the QoS deadlines and wait_for_weights)
    driver_input_wait: 0.005           # wait this long [s] wall for the DriverInput of a state
    wait_for_sim: false                # subscribe to the state once /tv/wheel_torques has a
                                       # subscriber, the sim (tv launch sets it)
    stats_path: ""                     # per-step timing JSON written at shutdown (benchmarks)
    domain_guard_box: ""               # beyond the paper: tv guard's file; manual W_df for the
                                       # rest of an agent period from a step outside its box,
                                       # and for the file's "hold" periods after it
    sideslip_shield: auto              # beyond the paper: a period whose model prediction has a
                                       # larger peak |beta| with the tuner's W_df than with the
                                       # manual one runs on manual (auto: enabled with envelope;
                                       # enabled | disabled)
    inputs: vehicle_state              # vehicle_state (/tv/vehicle_state) | standard (/tv/odom +
                                       # /tv/imu + /tv/driver_input: a vehicle stack's messages)
    input_qos: reliable                # standard inputs: reliable | sensor_data (best effort)
    base_frame: base_link              # standard inputs: frame of the odometry twist and the IMU
    stamp_tolerance: 0.005             # standard inputs: pair by stamp, nearest within [s]; 0 exact
    yaw_acceleration: bdf2             # standard inputs: Gz = I_z r_dot, r_dot from 3 yaw rates
                                       # (bdf2) or 2 (backward: half a period late)
    wheel_model: true                  # standard inputs: T_act and the anti-windup's wheel forces
                                       # from the motor-lag and tyre model (false: T_act = last
                                       # command, no anti-windup)
