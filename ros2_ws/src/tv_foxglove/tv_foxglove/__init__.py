"""Live view of the tv graph in Foxglove (issue 14).

Pure parts (no rclpy): :mod:`.drop_queue` (the bounded queue that drops the oldest message),
:mod:`.channels` (the channel table: topic, type and ``ros2msg`` schema text, the same text the
recorder writes), :mod:`.forwarder` (the foxglove-sdk WebSocket server, the forwarding thread,
the log-time policy and the parameters capability) and :mod:`.layout` (the shipped Foxglove
layout ``docs/foxglove/tv.json``). ROS node: :mod:`.node` (console script ``tv_foxglove``).
"""
