"""tv_controller: command interpreter (CIM), torque-vectoring allocator and in-process closed loop.

Pure core (no rclpy). SI units throughout; wheel order FL, FR, RL, RR; ISO 8855 axes.
"""

__all__ = ["__version__"]

__version__ = "0.1.0"
