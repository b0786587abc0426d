"""MCAP recordings of the tv graph with rosbag2 conventions (SPEC.md §8).

Pure parts (no rclpy): :mod:`.schema` (message definitions and type hashes from the installed
``.msg``/``.json`` files), :mod:`.writer` (the MCAP writer wrapper), :mod:`.reader` (opening and
decoding recordings), :mod:`.evaluate` (SPEC §7 metrics from a recording, the same function as the
live summary of ``tv launch``), :mod:`.dataset` (agent-period transitions for offline RL),
:mod:`.recover` (complete a file left behind by a SIGKILL) and :mod:`.info`.
ROS nodes: :mod:`.recorder_node` (``tv_recorder``) and :mod:`.player_node` (``tv_player``).
Command line: :mod:`.cli` (``tv bag …``) and :mod:`.bench` (``tv bench record``).
"""
