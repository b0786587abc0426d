# Parameters of the tv_recorder node (MCAP, rosbag2 conventions).
tv_recorder:
  ros__parameters:
    use_sim_time: false
    output: run.mcap
    topics: ["/tv/driver_input", "/tv/vehicle_state", "/tv/wheel_torques", "/tv/cg_forces",
             "/tv/w_df", "/clock"]
    chunk_size: 1048576                # bytes before a chunk is compressed and written
    compression: zstd                  # zstd | lz4 | none
