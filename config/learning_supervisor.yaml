# The learning supervisor: the test motion ~/run_test and ~/evaluate run, the
# mode ~/set_compensation pushes to the slave (set_compensation.mode), the
# learning settings (core LearningSettings under learning.) and the
# learning's own switches, online monitoring beside J_r (core
# MonitoringSettings under monitoring.), and functions_file (empty:
# $CNC_FRICTION_HOME or ~/.cnc_friction, then <namespace or
# default>/learned_<learning.mode>.json).
# Generated: python -m cnc_friction.client.graph --write-config config
# '/**/' matches the node in any namespace (-r __ns:=/cnc1).
/**/learning_supervisor:
  ros__parameters:
    test.motion: "circle"  # the motion ~/run_test and ~/evaluate run
    test.radius_m: 0.025  # circle radius R (m)
    test.feed_mm_min: 1000.0  # circle feed F (mm/min)
    test.ccw: true  # circle counter-clockwise
    test.s_curve: "S1"  # the paper's S-shaped motion
    test.axis: "x"  # axis of the S-curve and of the sinusoid
    test.reverse_acceleration_m_s2: 0.0111  # sinusoid: reverse acceleration at its reversal (m/s^2)
    set_compensation.mode: "none"  # the mode ~/set_compensation pushes to the slave's compensation.mode
    service_timeout_s: 5.0  # wait for an answer of another node (s)
    result_timeout_s: 30.0  # wait for the monitor's indicators (or the record) after the slave finished (s)
    slave_timeout_s: 5.0  # a motion of which slave_controller says nothing for this long ends ABORTED (it reports at least every 0.5 s while executing) (s)
    trial_fault_reset: true  # a learning trial that ends in a following_error or current_saturation fault: reset it (slave_controller/reset_fault) and go on, the trial invalid (retried once, then skipped); false: such a fault stops the learning as every other fault does (the checkpoint keeps what was done)
    learning.a_min_m_s2: 0.002  # minimum reverse acceleration a_min
    learning.a_1_m_s2: 0.01  # reverse acceleration 1 (end of interval 1)
    learning.a_2_m_s2: 0.04  # reverse acceleration 2 (end of interval 2)
    learning.a_max_m_s2: 0.12  # maximum reverse acceleration a_max
    learning.n1: 4  # number of steps in reverse acceleration interval 1 [a_min, a_1]
    learning.n2: 3  # number of steps in reverse acceleration interval 2 [a_1, a_2]
    learning.n3: 2  # number of steps in reverse acceleration interval 3 [a_2, a_max]
    learning.rise_time_s: 0.002  # pulse rise time T_r of the trapezoidal pulse
    learning.max_allowed_acceleration_m_s2: 2.2  # maximum allowed acceleration a_allow; sets A_max = a_allow * T_r
    learning.friction_compensation_coefficient_k: 0.1  # friction compensation coefficient k; initial amplitude A0 = k * A_max
    learning.duration_increment_s: 0.004  # pulse duration increment dTd of pulse duration learning
    learning.amplitude_increment_m_s: 0.00025  # pulse amplitude increment dA of pulse duration learning
    learning.coarse_iterations: 16  # iteration number of coarse learning N_c (dA_c = (A_max - A0) / N_c)
    learning.fine_iterations: 8  # iteration number of fine learning N_f (dA_f = 2 dA_c / N_f)
    learning.fine_subdivisions: 2  # fine acceleration steps per coarse step (da_f = da_c / fine_subdivisions)
    learning.monitoring_time_s: 0.2  # monitoring time T_m after each reversal over which J and J_D are evaluated
    learning.required_J_m: 2.0e-06  # required friction compensation performance J_r
    learning.duration_search_factor: 1.5  # pulse duration learning sweeps Td up to this factor times the measured transition time
    learning.warm_start_bracket_steps: 2  # relearning: initial half-width, in increments, of the sweeps around the current functions' values (widened while the optimum sits on the edge)
    learning.learner: "efficient"  # paper: the paper's grid sweeps; efficient: bracketed searches with the same outputs and far fewer trials
    learning.relearning: "by_mode"  # efficient learner with current functions: 'by_mode' as the mode table says for the learned mode (its choice from the relearning trade-off; 'rescale' where it says nothing); 'rescale' searches duration and amplitude at the anchors and rescales the functions; 'factors' searches an amplitude and a duration factor at the anchors and scales the functions by them; 'full' relearns every point warm-started
    learning.relearning_duration_first: false  # relearning 'factors': search the duration factor before the amplitude factor
    learning.relearning_anchors: 4  # relearning 'rescale': anchors searched; 3 = a_min, the one nearest their geometric middle, a_max; 2 = the ends; the others move with them
    learning.per_direction: false  # learn separate functions for each new direction of motion after the reversal
    learning.learning_motion: "reversal"  # learning motion: 'reversal' (constant reverse acceleration across the reversal, as on the paper's R = 50 mm learning circles) or 'sinusoid' (one period, amplitude a T_h^2 / pi^2)
    learning.learning_approach_s: 0.25  # reversal motion: time at constant acceleration before and after the reversal at the settings' monitoring time (must cover it); a trial with a shorter Tm runs shorter by as much (approach_s)
    learning.learning_half_period_s: 0.6  # sinusoid motion: half period T_h (one reversal at T_h)
    learning.mode: "pulse"  # the compensation mode the learning tunes: pulse, shaped_pulse, decaying_pulse, position_pulse, feedforward, feedforward_dob
    learning.warm_start: true  # ~/start_learning relearns from the functions in use when there are any (efficient learner)
    learning.resume: true  # ~/start_learning resumes from the checkpoint of an interrupted learning with the same settings
    learning.auto_start: false  # start learning by itself when ~/evaluate finds J > J_r
    learning.auto_relearn: false  # relearn (warm-started) by itself when online monitoring finds learning necessary
    monitoring.window_reversals: 5  # reversals of one axis in one direction judged together: learning is necessary when a rule holds at a majority of them
    monitoring.reference_reversals: 3  # compensated reversals per axis, direction and reverse acceleration band after the functions were put in use whose median is what they reached there
    monitoring.J_margin: 0.15  # relative rise of J over its reference that counts as a degradation
    monitoring.peak_margin: 0.25  # relative rise of the peak tracking error over its reference that counts as a degradation
    monitoring.J_floor_m: 3.0e-07  # rise of J that never counts as a degradation, whatever the margin: what the encoder's luck moves it by on the calibrated drive
    monitoring.peak_floor_m: 1.0e-06  # rise of the peak tracking error that never counts as a degradation: one count of the 1 um motor encoder of the calibrated drive
    monitoring.band_ratio: 1.25  # reverse accelerations within this factor of a reference share it
    learning.enable_on_start: false  # switch compensation on with the kept functions at start-up (otherwise they are only loaded into the slave)
    functions_file: ""  # learned functions file; empty = $CNC_FRICTION_HOME (default ~/.cnc_friction)/<namespace or default>/learned_<mode>.json
