"""
Numerical core: plant, controller, compensation pulse, mode table, learning, GRNN, indicators.

The table of compensation modes is modes.py.

Nothing in this package imports rclpy or message types; the nodes wrap it.
Units are SI throughout (m, m/s, m/s^2, s, A, N); names carry their unit.
"""
