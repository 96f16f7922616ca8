"""Experiments built on the numerical core (no ROS): calibration against the paper."""
