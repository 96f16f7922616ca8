# The learning supervisor: the test motion ~/run_test runs and the mode
# ~/set_compensation pushes to the slave.
# Generated: python -m cnc_friction.nodes.graph --write-config config
# '/**/' matches the node in any namespace (-r __ns:=/cnc1).
/**/learning_supervisor:
  ros__parameters:
    test.motion: "circle"  # the motion ~/run_test runs
    test.radius_m: 0.025  # circle radius R (m)
    test.feed_mm_min: 1000.0  # circle feed F (mm/min)
    test.ccw: true  # circle counter-clockwise
    test.s_curve: "S1"  # the paper's S-shaped motion
    test.axis: "x"  # axis of the S-curve and of the sinusoid
    test.reverse_acceleration_m_s2: 0.0111  # sinusoid: reverse acceleration at its reversal (m/s^2)
    compensation.mode: "none"  # the mode ~/set_compensation pushes to the slave
    service_timeout_s: 5.0  # wait for an answer of another node (s)
    result_timeout_s: 30.0  # wait for the monitor's indicators after the slave finished (s)
