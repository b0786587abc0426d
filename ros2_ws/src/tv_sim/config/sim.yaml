# Parameters of the tv_sim node (load with: tv_sim --ros-args --params-file sim.yaml).
# Every parameter is declared with a description and a range: `tv_sim --ros-args -p x:=...`
# with a value out of range is refused at start-up with the range in the message.
tv_sim:
  ros__parameters:
    mode: lockstep              # lockstep | realtime
    scenario: paper             # paper | ood (SPEC.md §6)
    manoeuvre: ""               # override: paper | step_steer | sine_with_dwell | constant | csv
    manoeuvre_csv: ""           # file for manoeuvre: csv (t, delta, tff_fl, tff_fr, tff_rl, tff_rr)
    mu: 0.0                     # road friction; 0 = the scenario's (0.4 for paper)
    v0_kmh: 0.0                 # initial speed [km/h]; 0 = the scenario's (100 for paper)
    duration: 0.0               # simulated time [s]; 0 = the scenario's (15 s)
    vehicle: paper              # vehicle parameter set name or YAML path
    dt_physics: 0.001           # RK4 step [s]
    dt_control: 0.01            # control period [s]
    command_timeout: 0.05       # hold the last correction this long [s] ...
    correction_ramp_time: 0.2   # ... then ramp it to zero over this time [s]
    lockstep_timeout: 0.5       # lockstep: wall time to wait for each command [s]
    min_subscribers: 1          # wait for this many /tv/vehicle_state subscribers before step 0
    start_timeout: 30.0         # [s] wall
    min_command_publishers: 1   # ... and this many /tv/wheel_torques publishers (0: no controller)
    min_odom_subscribers: 0     # ... and this many /tv/odom subscribers (nodes on standard inputs)
    publish_standard: true      # also publish /tv/odom (nav_msgs/Odometry), /tv/imu (sensor_msgs/Imu)
    start_delay: 0.0            # extra settle time once the graph is ready [s] wall
    publish_clock: true
