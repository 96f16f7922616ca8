"""
The ``cnc-friction`` command line: demo, calibration, single motions, graph control.

Subcommands that need ROS import rclpy only when they run, so ``demo`` and
``run --embedded`` start without it.
"""
