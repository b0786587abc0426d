"""tv_sim: four-wheel vehicle plant, manoeuvres and the simulator node (pure core has no rclpy)."""

__version__ = "0.1.0"
