"""
Numerical core: plant, controller, compensation pulse, the table of compensation modes
(modes.py), learning, GRNN, indicators.

Nothing in this package imports rclpy or message types; the nodes wrap it.
Units are SI throughout (m, m/s, m/s^2, s, A, N); names carry their unit.
"""
