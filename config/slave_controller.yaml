# The slave controller: core ControllerParams (axis gains under gains.),
# CompensationParams (compensation.), the nominal plant model (nominal., read-only)
# and the pulse functions (pulse.<channel>.amplitude.* / .duration.*; empty arrays:
# no function for that channel; channels x, y for both directions, x_pos / x_neg /
# y_pos / y_neg for one new direction of motion).
# Generated: python -m cnc_friction.client.graph --write-config config
# '/**/' matches the node in any namespace (-r __ns:=/cnc1).
/**/slave_controller:
  ros__parameters:
    sample_period_s: 0.001  # servo period Ts [read-only]
    gains.x.position.p: 62.57547139056672  # position loop gain Kp (1/s)
    gains.x.velocity.p: 69.01520413134607  # velocity loop proportional gain (A per m/s)
    gains.x.velocity.i: 4318.658931635167  # velocity loop integral gain (A per m)
    gains.x.velocity.i_clamp_max: 10.0  # integral term limit (A)
    gains.x.velocity.antiwindup_strategy: "back_calculation"  # anti-windup at the current limit
    gains.x.velocity.tracking_time_constant_s: 0.01  # back-calculation tracking time constant
    gains.x.ff_velocity_scale: 1.0  # velocity feedforward scale
    gains.x.ff_acceleration_scale: 1.0  # acceleration feedforward scale
    gains.x.ff_velocity_half_sample_delay: true  # delay the velocity feedforward by Ts/2 to match the encoder's backward difference (without it an acceleration a leaves a lag a Ts / (2 Kp))
    gains.x.current_limit_A: 15.0  # current command limit (A)
    gains.x.nominal_mass_kg: 89.21762640653614  # nominal moving mass, motor side included (kg)
    gains.x.force_constant_N_A: 314.1592653589793  # nominal force constant at the table (N/A)
    gains.y.position.p: 62.57547139056672  # position loop gain Kp (1/s)
    gains.y.velocity.p: 92.22200986394847  # velocity loop proportional gain (A per m/s)
    gains.y.velocity.i: 5770.83573982207  # velocity loop integral gain (A per m)
    gains.y.velocity.i_clamp_max: 10.0  # integral term limit (A)
    gains.y.velocity.antiwindup_strategy: "back_calculation"  # anti-windup at the current limit
    gains.y.velocity.tracking_time_constant_s: 0.01  # back-calculation tracking time constant
    gains.y.ff_velocity_scale: 1.0  # velocity feedforward scale
    gains.y.ff_acceleration_scale: 1.0  # acceleration feedforward scale
    gains.y.ff_velocity_half_sample_delay: true  # delay the velocity feedforward by Ts/2 to match the encoder's backward difference (without it an acceleration a leaves a lag a Ts / (2 Kp))
    gains.y.current_limit_A: 15.0  # current command limit (A)
    gains.y.nominal_mass_kg: 119.21762640653614  # nominal moving mass, motor side included (kg)
    gains.y.force_constant_N_A: 314.1592653589793  # nominal force constant at the table (N/A)
    observer.bandwidth_rad_s: 0.0  # disturbance observer Q-filter bandwidth g of mode dob; 0 = chosen by the stated tuning rule
    observer.paper_bandwidth_rad_s: 14.0  # bandwidth g of mode dob_paper, the paper's observer: calibrated so that its X peak contour errors lie within +-35 % of Table 3's WDOB (docs/method.md)
    compensation.mode: "none"  # friction compensation in use (core/modes.py)
    compensation.rise_time_s: 0.002  # trapezoidal pulse rise time Tr (a constant)
    compensation.fall_time_s: 0.06  # mode shaped_pulse: the pulse falls over this time instead of Tr (a constant; docs/method-beyond.md)
    compensation.decay_time_constants: 1.0  # mode decaying_pulse: decay time constants between the end of its rise and the end of the pulse at its duration (tau = (Td - Tr) / n; a constant, docs/method-beyond.md)
    compensation.max_amplitude_m_s: 0.05  # velocity pulse amplitude never exceeds this
    compensation.max_position_amplitude_m: 0.0001  # position pulse amplitude limit
    compensation.reversal_deadband_m: 1.0e-12  # position-command differences within this count as standstill
    compensation.lookahead_periods: 2.5  # feed-forward modes: servo periods the friction current is issued ahead of the command it belongs to (the drive alone takes 1.66: command delay, half a period of hold, current loop lag; 2.5 from the scan in docs/method-beyond.md)
    compensation.max_feedforward_A: 2.0  # feed-forward modes: the friction current swing never exceeds this
    compensation.sinumerik.FRICT_COMP_ADAPT_ENABLE: true  # MD32510: the amplitude follows the adaptation characteristic over the reverse acceleration (false: dn_max at every acceleration)
    compensation.sinumerik.FRICT_COMP_CONST_MAX_mm_min: 60.0  # MD32520 dn_max: injection amplitude on the speed setpoint, the characteristic's maximum (mm/min UNVERIFIED)
    compensation.sinumerik.FRICT_COMP_CONST_MIN_mm_min: 30.0  # MD32530 dn_min: the amplitude at a >= a3 (mm/min UNVERIFIED)
    compensation.sinumerik.FRICT_COMP_TIME_s: 0.015  # MD32540: time constant of the injected pulse, one for every acceleration (s UNVERIFIED; the decay form is reconstructed, docs/method-controls.md)
    compensation.sinumerik.FRICT_COMP_ACCEL1_m_s2: 0.005  # MD32550 a1: below it the amplitude rises linearly from 0 to dn_max (m/s^2 UNVERIFIED)
    compensation.sinumerik.FRICT_COMP_ACCEL2_m_s2: 0.02  # MD32560 a2: the end of the constant dn_max (m/s^2 UNVERIFIED)
    compensation.sinumerik.FRICT_COMP_ACCEL3_m_s2: 0.08  # MD32570 a3: from here on dn_min, straight from dn_max between a2 and a3 (m/s^2 UNVERIFIED)
    compensation.heidenhain.compStrength_mm: 0.04  # MP_compStrength: area under the compensation curve at compRefAcc, the extra distance the axis travels (mm)
    compensation.heidenhain.compWidth_s: 0.04  # MP_compWidth: width of the compensation parabola (s UNVERIFIED)
    compensation.heidenhain.compTimeOffset_mm_min: 0.0  # MP_compTimeOffset: the axis velocity at which the maximum is reached: 0 at the reversal, > 0 later, < 0 earlier (mm/min)
    compensation.heidenhain.compRefAcc_m_s2: 0.0  # MP_compRefAcc: the acceleration at which compStrength holds; 0 = no correction (m/s^2 UNVERIFIED)
    compensation.heidenhain.compFFAdjust_mm: 0.0  # MP_compFFAdjust: correction of compStrength for other accelerations, linear in the acceleration (reconstructed), > 0 more area at low a (mm)
    compensation.fagor.BAKANOUT_mm_min: 60.0  # BAKANOUT: amplitude of the extra velocity command pulse (the control takes DAC counts or rpm: mm/min here, UNVERIFIED conversion)
    compensation.fagor.BAKTIME_ms: 40.0  # BAKTIME: duration of the pulse (ms)
    compensation.fagor.ACTBAKAN_exponential: true  # ACTBAKAN bit 0: exponential pulse (true) or rectangular (false); which bit value means which is UNVERIFIED
    compensation.isg.table_velocities_mm_min: [0.0, 1000.0]  # P-COMP-00041..62: velocities of the friction current table, increasing, up to 20 (mm/min; the numbering of each entry is UNVERIFIED)
    compensation.isg.table_currents_A: [0.085, 0.1]  # P-COMP-00041..62: additive current at each table velocity (A UNVERIFIED; empty = no current)
    compensation.isg.P_COMP_00043_build_up_travel_0_1um: 20  # P-COMP-00043: travel over which the current builds up after a reversal (0.1 um units)
    compensation.isg.P_COMP_00044_lookahead_cycles: 2  # P-COMP-00044: cycles before a reversal over which the current decays
    compensation.isg.P_COMP_00058_delay_cycles: 0  # P-COMP-00058: cycles after a reversal before the build-up starts
    compensation.per_axis_machine_data_ENABLE: false  # SINUMERIK and Fagor (machine data per axis): the Y axis takes its own set, compensation.sinumerik_y / fagor_y (false: both axes take compensation.sinumerik / fagor)
    compensation.sinumerik_y.FRICT_COMP_ADAPT_ENABLE: true  # MD32510: the amplitude follows the adaptation characteristic over the reverse acceleration (false: dn_max at every acceleration)
    compensation.sinumerik_y.FRICT_COMP_CONST_MAX_mm_min: 60.0  # MD32520 dn_max: injection amplitude on the speed setpoint, the characteristic's maximum (mm/min UNVERIFIED)
    compensation.sinumerik_y.FRICT_COMP_CONST_MIN_mm_min: 30.0  # MD32530 dn_min: the amplitude at a >= a3 (mm/min UNVERIFIED)
    compensation.sinumerik_y.FRICT_COMP_TIME_s: 0.015  # MD32540: time constant of the injected pulse, one for every acceleration (s UNVERIFIED; the decay form is reconstructed, docs/method-controls.md)
    compensation.sinumerik_y.FRICT_COMP_ACCEL1_m_s2: 0.005  # MD32550 a1: below it the amplitude rises linearly from 0 to dn_max (m/s^2 UNVERIFIED)
    compensation.sinumerik_y.FRICT_COMP_ACCEL2_m_s2: 0.02  # MD32560 a2: the end of the constant dn_max (m/s^2 UNVERIFIED)
    compensation.sinumerik_y.FRICT_COMP_ACCEL3_m_s2: 0.08  # MD32570 a3: from here on dn_min, straight from dn_max between a2 and a3 (m/s^2 UNVERIFIED)
    compensation.fagor_y.BAKANOUT_mm_min: 60.0  # BAKANOUT: amplitude of the extra velocity command pulse (the control takes DAC counts or rpm: mm/min here, UNVERIFIED conversion)
    compensation.fagor_y.BAKTIME_ms: 40.0  # BAKTIME: duration of the pulse (ms)
    compensation.fagor_y.ACTBAKAN_exponential: true  # ACTBAKAN bit 0: exponential pulse (true) or rectangular (false); which bit value means which is UNVERIFIED
    nominal.x.table_mass_kg: 30.0  # moving mass on the table side (nominal plant model) [read-only]
    nominal.x.rotor_inertia_kg_m2: 0.00015  # rotor plus screw inertia (nominal plant model) [read-only]
    nominal.x.screw_lead_m: 0.01  # ball-screw lead (travel per revolution) (nominal plant model) [read-only]
    nominal.x.torque_constant_Nm_A: 0.5  # motor torque constant (nominal plant model) [read-only]
    nominal.x.peak_current_A: 20.0  # amplifier peak current (hard limit) (nominal plant model) [read-only]
    nominal.x.axial_stiffness_N_m: 100000000.0  # axial stiffness of screw, nut and bearings (nominal plant model) [read-only]
    nominal.x.axial_damping_Ns_m: 10000.0  # axial damping of the screw mode (about 10 % of critical) (nominal plant model) [read-only]
    nominal.x.backlash_m: 1.0e-06  # total backlash between nut and table (nominal plant model) [read-only]
    nominal.x.friction.coulomb_N: 16.5  # Coulomb friction force Fc (nominal plant model) [read-only]
    nominal.x.friction.static_N: 21.5  # static (break-away) friction force Fs, >= Fc (nominal plant model) [read-only]
    nominal.x.friction.stribeck_velocity_m_s: 0.001  # Stribeck velocity vs (nominal plant model) [read-only]
    nominal.x.friction.stribeck_exponent: 2.0  # Stribeck curve exponent delta (nominal plant model) [read-only]
    nominal.x.friction.sigma0_N_m: 5000000.0  # bristle (presliding) stiffness sigma0 (nominal plant model) [read-only]
    nominal.x.friction.sigma1_Ns_m: 24000.0  # bristle damping sigma1 at rest; fades as exp(-(v/vs)^2) with speed to keep the model passive (nominal plant model) [read-only]
    nominal.x.friction.sigma2_Ns_m: 100.0  # viscous friction coefficient sigma2 (nominal plant model) [read-only]
    nominal.x.friction.negative_direction_scale: 1.0  # multiplier on Fc and Fs while the table moves in the negative direction (friction that differs by direction: a preload, a load or wear on one side) (nominal plant model) [read-only]
    nominal.x.motor_coulomb_torque_Nm: 0.015  # motor-side Coulomb torque (bearings, seals) (nominal plant model) [read-only]
    nominal.x.motor_viscous_Nms_rad: 0.0001  # motor-side viscous torque coefficient (nominal plant model) [read-only]
    nominal.x.motor_presliding_m: 1.0e-06  # presliding range of the motor-side friction, in table travel (nominal plant model) [read-only]
    nominal.x.scale_resolution_m: 1.0e-07  # grating scale resolution (nominal plant model) [read-only]
    nominal.x.scale_noise_m: 2.0e-08  # grating scale noise (standard deviation) (nominal plant model) [read-only]
    nominal.x.encoder_counts_per_rev: 10000  # motor encoder counts per revolution as the slave reads them (2500-line A/B output, x4) (nominal plant model) [read-only]
    nominal.x.command_delay_periods: 1  # servo periods from the feedback sample to the current reaching the amplifier (slave computation) (nominal plant model) [read-only]
    nominal.x.current_loop_bandwidth_hz: 1000.0  # amplifier current loop bandwidth, first-order lag (0 = ideal) (nominal plant model) [read-only]
    nominal.x.dac_bits: 16  # current command DAC resolution over +-peak current (0 = unquantised) (nominal plant model) [read-only]
    nominal.x.stroke_min_m: -0.15  # negative end of the stroke (nominal plant model) [read-only]
    nominal.x.stroke_max_m: 0.15  # positive end of the stroke (nominal plant model) [read-only]
    nominal.y.table_mass_kg: 60.0  # moving mass on the table side (nominal plant model) [read-only]
    nominal.y.rotor_inertia_kg_m2: 0.00015  # rotor plus screw inertia (nominal plant model) [read-only]
    nominal.y.screw_lead_m: 0.01  # ball-screw lead (travel per revolution) (nominal plant model) [read-only]
    nominal.y.torque_constant_Nm_A: 0.5  # motor torque constant (nominal plant model) [read-only]
    nominal.y.peak_current_A: 20.0  # amplifier peak current (hard limit) (nominal plant model) [read-only]
    nominal.y.axial_stiffness_N_m: 100000000.0  # axial stiffness of screw, nut and bearings (nominal plant model) [read-only]
    nominal.y.axial_damping_Ns_m: 10000.0  # axial damping of the screw mode (about 10 % of critical) (nominal plant model) [read-only]
    nominal.y.backlash_m: 1.0e-06  # total backlash between nut and table (nominal plant model) [read-only]
    nominal.y.friction.coulomb_N: 25.0  # Coulomb friction force Fc (nominal plant model) [read-only]
    nominal.y.friction.static_N: 32.5  # static (break-away) friction force Fs, >= Fc (nominal plant model) [read-only]
    nominal.y.friction.stribeck_velocity_m_s: 0.001  # Stribeck velocity vs (nominal plant model) [read-only]
    nominal.y.friction.stribeck_exponent: 2.0  # Stribeck curve exponent delta (nominal plant model) [read-only]
    nominal.y.friction.sigma0_N_m: 5000000.0  # bristle (presliding) stiffness sigma0 (nominal plant model) [read-only]
    nominal.y.friction.sigma1_Ns_m: 34000.0  # bristle damping sigma1 at rest; fades as exp(-(v/vs)^2) with speed to keep the model passive (nominal plant model) [read-only]
    nominal.y.friction.sigma2_Ns_m: 150.0  # viscous friction coefficient sigma2 (nominal plant model) [read-only]
    nominal.y.friction.negative_direction_scale: 1.0  # multiplier on Fc and Fs while the table moves in the negative direction (friction that differs by direction: a preload, a load or wear on one side) (nominal plant model) [read-only]
    nominal.y.motor_coulomb_torque_Nm: 0.02  # motor-side Coulomb torque (bearings, seals) (nominal plant model) [read-only]
    nominal.y.motor_viscous_Nms_rad: 0.0001  # motor-side viscous torque coefficient (nominal plant model) [read-only]
    nominal.y.motor_presliding_m: 1.0e-06  # presliding range of the motor-side friction, in table travel (nominal plant model) [read-only]
    nominal.y.scale_resolution_m: 1.0e-07  # grating scale resolution (nominal plant model) [read-only]
    nominal.y.scale_noise_m: 2.0e-08  # grating scale noise (standard deviation) (nominal plant model) [read-only]
    nominal.y.encoder_counts_per_rev: 10000  # motor encoder counts per revolution as the slave reads them (2500-line A/B output, x4) (nominal plant model) [read-only]
    nominal.y.command_delay_periods: 1  # servo periods from the feedback sample to the current reaching the amplifier (slave computation) (nominal plant model) [read-only]
    nominal.y.current_loop_bandwidth_hz: 1000.0  # amplifier current loop bandwidth, first-order lag (0 = ideal) (nominal plant model) [read-only]
    nominal.y.dac_bits: 16  # current command DAC resolution over +-peak current (0 = unquantised) (nominal plant model) [read-only]
    nominal.y.stroke_min_m: -0.15  # negative end of the stroke (nominal plant model) [read-only]
    nominal.y.stroke_max_m: 0.15  # positive end of the stroke (nominal plant model) [read-only]
    limits.max_velocity_m_s: 0.5  # largest commanded axis velocity (0.5 m/s = 30 m/min)
    limits.max_acceleration_m_s2: 5.0  # largest commanded axis acceleration
    limits.start_tolerance_m: 1.0e-05  # largest distance per axis between a program's first point and where the machine is
    limits.max_duration_s: 600.0  # longest program accepted (the servo record grows with it)
    safety.following_error_limit_m: 0.001  # largest |position command - grating scale| per axis; far above a friction glitch (tens of um), well below a crash
    safety.current_saturation_limit_s: 0.05  # a current command at its limit for longer than this is a fault
    safety.feedback_stale_periods: 5  # feedback older than this many servo periods is a fault (the node measures the age)
    safety.stop_deceleration_m_s2: 2.0  # deceleration of the controlled stop (the fastest axis; the others in proportion, so all stop together)
    safety.stop_hold_s: 0.05  # time at standstill with amplifiers on after the controlled stop, before they switch off
    block_size: 100  # servo samples per ~/servo_samples message
    clock_mode: "lock_step"  # the plant's clock: real_time adds the stale feedback check (in lock step the plant waits, feedback is never stale) [read-only]
    lock_step_feedback_timeout_s: 5.0  # lock_step: a motion that gets no new feedback for this long (wall time; the plant answers in microseconds) ends with a stale_feedback fault: the plant is gone
    pulse.x.amplitude.points_acceleration_m_s2: []  # GRNN training reverse accelerations (m/s^2); empty = no function for this channel
    pulse.x.amplitude.points_amplitude: []  # GRNN training amplitudes (m/s for the velocity pulse, m for the position pulse, A of friction current swing for the feed-forward)
    pulse.x.amplitude.smoothing: 0.0  # GRNN smoothing in normalised input units; 0 = choose by leave-one-out
    pulse.x.amplitude.input_scale: "log"  # GRNN input scale
    pulse.x.duration.points_acceleration_m_s2: []  # duration function reverse accelerations (m/s^2), strictly increasing
    pulse.x.duration.points_duration: []  # optimal pulse durations (s) at those accelerations; for the feed-forward its build-up distances (m)
    pulse.y.amplitude.points_acceleration_m_s2: []  # GRNN training reverse accelerations (m/s^2); empty = no function for this channel
    pulse.y.amplitude.points_amplitude: []  # GRNN training amplitudes (m/s for the velocity pulse, m for the position pulse, A of friction current swing for the feed-forward)
    pulse.y.amplitude.smoothing: 0.0  # GRNN smoothing in normalised input units; 0 = choose by leave-one-out
    pulse.y.amplitude.input_scale: "log"  # GRNN input scale
    pulse.y.duration.points_acceleration_m_s2: []  # duration function reverse accelerations (m/s^2), strictly increasing
    pulse.y.duration.points_duration: []  # optimal pulse durations (s) at those accelerations; for the feed-forward its build-up distances (m)
    pulse.x_pos.amplitude.points_acceleration_m_s2: []  # GRNN training reverse accelerations (m/s^2); empty = no function for this channel
    pulse.x_pos.amplitude.points_amplitude: []  # GRNN training amplitudes (m/s for the velocity pulse, m for the position pulse, A of friction current swing for the feed-forward)
    pulse.x_pos.amplitude.smoothing: 0.0  # GRNN smoothing in normalised input units; 0 = choose by leave-one-out
    pulse.x_pos.amplitude.input_scale: "log"  # GRNN input scale
    pulse.x_pos.duration.points_acceleration_m_s2: []  # duration function reverse accelerations (m/s^2), strictly increasing
    pulse.x_pos.duration.points_duration: []  # optimal pulse durations (s) at those accelerations; for the feed-forward its build-up distances (m)
    pulse.x_neg.amplitude.points_acceleration_m_s2: []  # GRNN training reverse accelerations (m/s^2); empty = no function for this channel
    pulse.x_neg.amplitude.points_amplitude: []  # GRNN training amplitudes (m/s for the velocity pulse, m for the position pulse, A of friction current swing for the feed-forward)
    pulse.x_neg.amplitude.smoothing: 0.0  # GRNN smoothing in normalised input units; 0 = choose by leave-one-out
    pulse.x_neg.amplitude.input_scale: "log"  # GRNN input scale
    pulse.x_neg.duration.points_acceleration_m_s2: []  # duration function reverse accelerations (m/s^2), strictly increasing
    pulse.x_neg.duration.points_duration: []  # optimal pulse durations (s) at those accelerations; for the feed-forward its build-up distances (m)
    pulse.y_pos.amplitude.points_acceleration_m_s2: []  # GRNN training reverse accelerations (m/s^2); empty = no function for this channel
    pulse.y_pos.amplitude.points_amplitude: []  # GRNN training amplitudes (m/s for the velocity pulse, m for the position pulse, A of friction current swing for the feed-forward)
    pulse.y_pos.amplitude.smoothing: 0.0  # GRNN smoothing in normalised input units; 0 = choose by leave-one-out
    pulse.y_pos.amplitude.input_scale: "log"  # GRNN input scale
    pulse.y_pos.duration.points_acceleration_m_s2: []  # duration function reverse accelerations (m/s^2), strictly increasing
    pulse.y_pos.duration.points_duration: []  # optimal pulse durations (s) at those accelerations; for the feed-forward its build-up distances (m)
    pulse.y_neg.amplitude.points_acceleration_m_s2: []  # GRNN training reverse accelerations (m/s^2); empty = no function for this channel
    pulse.y_neg.amplitude.points_amplitude: []  # GRNN training amplitudes (m/s for the velocity pulse, m for the position pulse, A of friction current swing for the feed-forward)
    pulse.y_neg.amplitude.smoothing: 0.0  # GRNN smoothing in normalised input units; 0 = choose by leave-one-out
    pulse.y_neg.amplitude.input_scale: "log"  # GRNN input scale
    pulse.y_neg.duration.points_acceleration_m_s2: []  # duration function reverse accelerations (m/s^2), strictly increasing
    pulse.y_neg.duration.points_duration: []  # optimal pulse durations (s) at those accelerations; for the feed-forward its build-up distances (m)
