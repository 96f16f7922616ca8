# The performance monitor: monitoring time and required performance J_r.
# Generated: python -m cnc_friction.client.graph --write-config config
# '/**/' matches the node in any namespace (-r __ns:=/cnc1).
/**/performance_monitor:
  ros__parameters:
    monitoring_time_s: 0.2  # monitoring time Tm after each reversal (s), when no Tm(a) is known (neither monitoring_time_anchors_s nor the supervisor's)
    monitoring_time_anchors_s: []  # reconstructed Tm at the anchor accelerations (s, LearnedFunctions.monitoring_times_s; empty: those of the supervisor's functions in use); a reversal is judged over Tm at its reverse acceleration, piecewise linear, held outside
    monitoring_time_anchor_accelerations_m_s2: [0.002, 0.01, 0.04, 0.12]  # reverse accelerations of monitoring_time_anchors_s (the learning's a_min, a_1, a_2, a_max)
    path_window_samples: 200  # contour error on a general path: command samples searched on each side
