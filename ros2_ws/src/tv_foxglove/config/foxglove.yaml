# Parameters of the tv_foxglove bridge node (live view in Foxglove; issue 14).
#   tv_foxglove --ros-args --params-file foxglove.yaml -p port:=8765
# Foxglove: Open connection -> Foxglove WebSocket -> ws://127.0.0.1:8765; layout docs/foxglove/tv.json
tv_foxglove:
  ros__parameters:
    use_sim_time: false            # tv launch sets true in lockstep (only the diagnostics stamp)
    port: 8765                     # TCP port of the WebSocket server (0: any free port)
    host: 127.0.0.1                # 0.0.0.0 serves every interface: anyone who reaches this host can watch
    name: tv                       # server name shown in Foxglove
    # every /tv topic of the contract, /clock and /diagnostics ('name:pkg/msg/Type' for other topics)
    topics: ["/tv/driver_input", "/tv/vehicle_state", "/tv/wheel_torques", "/tv/cg_forces",
             "/tv/w_df", "/clock", "/tv/w_df_applied", "/diagnostics"]
    discover: true                 # also bridge any other /tv/* topic that appears
    queue_size: 2000               # forwarding queue; when full the oldest message is dropped (counted)
    depth: 100                     # history of each best-effort subscription (bursts)
    message_backlog: 1024          # per-client SDK buffer; a slow client loses its oldest messages
    poll_interval: 0.01            # [s] take what arrived this often (one wake-up per period)
    use_clock: true                # Foxglove time and log times from /clock (sim time); false: wall time
