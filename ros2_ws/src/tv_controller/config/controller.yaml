# Parameters of the tv_controller node (CIM + torque-vectoring allocator).
tv_controller:
  ros__parameters:
    use_sim_time: false
    preset: paper                      # controller parameter set (W_E, W_df bounds, manual W_df)
    vehicle: paper                     # vehicle parameter set the controller assumes (geometry)
    manual_w_df: [100.0, 100.0, 100.0, 100.0]  # fallback weights (paper's manual tuning)
    w_df_timeout: 1.5                  # /tv/w_df older than this [s] -> manual weights
    wait_for_weights: false            # lockstep: wait for the tuner's W_df of each agent step
    weights_timeout: 0.5               # ... at most this long [s] wall, then fall back
    agent_period: 0.5                  # [s] tuner period (for wait_for_weights)
    control_period: 0.01               # [s] (for the QoS deadlines and wait_for_weights)
    driver_input_wait: 0.005           # wait this long [s] wall for the DriverInput of a state
