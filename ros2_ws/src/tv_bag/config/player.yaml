# Parameters of the tv_player node: republish an MCAP recording (tv bag play).
#   tv_player --ros-args --params-file player.yaml -p input:=/abs/run.mcap -p rate:=2.0
tv_player:
  ros__parameters:
    use_sim_time: false
    input: ""                          # the MCAP recording (required)
    rate: 1.0                          # playback speed factor
    topics: ["*"]                      # topics to play; "*" = every recorded topic
    loop: false                        # start again at the end
    clock: true                        # publish /clock: recorded one, else from the log times
    min_subscribers: 0                 # wait for this many subscribers on wait_topic ...
    wait_topic: /tv/vehicle_state
    start_timeout: 30.0                # ... for at most this long [s] wall
    start_delay: 0.5                   # then settle [s] wall
    drain_time: 0.5                    # keep spinning after the last message [s] wall
