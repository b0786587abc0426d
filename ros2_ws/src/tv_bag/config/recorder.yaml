# Parameters of the tv_recorder node (MCAP, rosbag2 conventions; SPEC.md §8).
#   tv_recorder --ros-args --params-file recorder.yaml -p output:=/abs/run.mcap
tv_recorder:
  ros__parameters:
    use_sim_time: false                # tv launch sets true in lockstep: log_time = sim time
    output: run.mcap
    # every /tv topic of the contract, the controller's applied weights and /clock;
    # 'name:pkg/msg/Type' names the type of a topic outside the contract
    topics: ["/tv/driver_input", "/tv/vehicle_state", "/tv/wheel_torques", "/tv/cg_forces",
             "/tv/w_df", "/clock", "/tv/w_df_applied:tv_msgs/msg/ControlWeights"]
    discover: true                     # also record any other /tv/* topic that appears
    queue_depth: 1000                  # history depth of each subscription
    chunk_size: 1048576                # bytes before a chunk is compressed and written
    compression: zstd                  # zstd | lz4 | none
    flush_interval: 2.0                # [s] wall: finalise the open chunk at least this often,
                                       # so a SIGKILL loses at most this much (0: size only)
    parameter_nodes: ["tv_sim", "tv_controller", "tv_tuner"]  # -> 'parameters' metadata
    parameter_timeout: 30.0            # [s] wall
    summary: true                      # 'summary' metadata (SPEC §7 metrics) at the end
