# Parameters of the tv_tuner node: publishes W_df on /tv/w_df every agent period (2 Hz).
# Deploy next to your own stack with remapping, e.g.
#   tv_tuner --ros-args --params-file tuner.yaml -p mode:=policy -p policy_path:=ckpt.pt \
#            -r /tv/vehicle_state:=/my/state -r /tv/driver_input:=/my/driver
tv_tuner:
  ros__parameters:
    use_sim_time: false
    mode: manual                       # manual | ga | policy | random
    manual_w_df: [100.0, 100.0, 100.0, 100.0]
    ga_path: ""                        # tv ga result JSON (mode ga)
    policy_path: ""                    # tv train checkpoint (mode policy); "" = shipped policy
    seed: 0                            # mode random
    trigger: timer                     # timer: every agent_period on the node clock;
                                       # state: on each /tv/vehicle_state whose step starts an
                                       # agent period (deterministic lockstep)
    agent_period: 0.5                  # [s]
    control_period: 0.01               # [s] of the incoming state (trigger: state)
    state_timeout: 0.1                 # policy: no /tv/vehicle_state for this long [s] -> manual
    preset: paper                      # controller parameter set (CIM for the observation)
    vehicle: paper                     # vehicle parameter set (geometry for the observation)
