# The performance monitor: monitoring time and required performance J_r.
# Generated: python -m cnc_friction.nodes.graph --write-config config
# '/**/' matches the node in any namespace (-r __ns:=/cnc1).
/**/performance_monitor:
  ros__parameters:
    monitoring_time_s: 0.2  # monitoring time Tm after each reversal (s)
    path_window_samples: 200  # contour error on a general path: command samples searched on each side
