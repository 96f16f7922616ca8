# The worktable plant: core WorktableParams (the dataclass's dotted names) and the
# node's own settings. Read-only entries are structural: settable here, at start-up.
# Generated: python -m cnc_friction.client.graph --write-config config
# '/**/' matches the node in any namespace (-r __ns:=/cnc1).
/**/worktable_plant:
  ros__parameters:
    sample_period_s: 0.001  # servo period Ts [read-only]
    substeps: 4  # integration substeps per servo period [read-only]
    seed: 1  # seed of the measurement noise
    friction_free: false  # remove all friction (the floor no compensation can beat)
    x.table_mass_kg: 30.0  # moving mass on the table side
    x.rotor_inertia_kg_m2: 0.00015  # rotor plus screw inertia
    x.screw_lead_m: 0.01  # ball-screw lead (travel per revolution)
    x.torque_constant_Nm_A: 0.5  # motor torque constant
    x.peak_current_A: 20.0  # amplifier peak current (hard limit)
    x.axial_stiffness_N_m: 100000000.0  # axial stiffness of screw, nut and bearings
    x.axial_damping_Ns_m: 10000.0  # axial damping of the screw mode (about 10 % of critical)
    x.backlash_m: 1.0e-06  # total backlash between nut and table
    x.friction.coulomb_N: 16.5  # Coulomb friction force Fc
    x.friction.static_N: 21.5  # static (break-away) friction force Fs, >= Fc
    x.friction.stribeck_velocity_m_s: 0.001  # Stribeck velocity vs
    x.friction.stribeck_exponent: 2.0  # Stribeck curve exponent delta
    x.friction.sigma0_N_m: 5000000.0  # bristle (presliding) stiffness sigma0
    x.friction.sigma1_Ns_m: 24000.0  # bristle damping sigma1 at rest; fades as exp(-(v/vs)^2) with speed to keep the model passive
    x.friction.sigma2_Ns_m: 100.0  # viscous friction coefficient sigma2
    x.friction.negative_direction_scale: 1.0  # multiplier on Fc and Fs while the table moves in the negative direction (friction that differs by direction: a preload, a load or wear on one side)
    x.motor_coulomb_torque_Nm: 0.015  # motor-side Coulomb torque (bearings, seals)
    x.motor_viscous_Nms_rad: 0.0001  # motor-side viscous torque coefficient
    x.motor_presliding_m: 1.0e-06  # presliding range of the motor-side friction, in table travel
    x.scale_resolution_m: 1.0e-07  # grating scale resolution
    x.scale_noise_m: 2.0e-08  # grating scale noise (standard deviation)
    x.encoder_counts_per_rev: 10000  # motor encoder counts per revolution as the slave reads them (2500-line A/B output, x4)
    x.command_delay_periods: 1  # servo periods from the feedback sample to the current reaching the amplifier (slave computation)
    x.current_loop_bandwidth_hz: 1000.0  # amplifier current loop bandwidth, first-order lag (0 = ideal)
    x.dac_bits: 16  # current command DAC resolution over +-peak current (0 = unquantised)
    x.stroke_min_m: -0.15  # negative end of the stroke
    x.stroke_max_m: 0.15  # positive end of the stroke
    y.table_mass_kg: 60.0  # moving mass on the table side
    y.rotor_inertia_kg_m2: 0.00015  # rotor plus screw inertia
    y.screw_lead_m: 0.01  # ball-screw lead (travel per revolution)
    y.torque_constant_Nm_A: 0.5  # motor torque constant
    y.peak_current_A: 20.0  # amplifier peak current (hard limit)
    y.axial_stiffness_N_m: 100000000.0  # axial stiffness of screw, nut and bearings
    y.axial_damping_Ns_m: 10000.0  # axial damping of the screw mode (about 10 % of critical)
    y.backlash_m: 1.0e-06  # total backlash between nut and table
    y.friction.coulomb_N: 25.0  # Coulomb friction force Fc
    y.friction.static_N: 32.5  # static (break-away) friction force Fs, >= Fc
    y.friction.stribeck_velocity_m_s: 0.001  # Stribeck velocity vs
    y.friction.stribeck_exponent: 2.0  # Stribeck curve exponent delta
    y.friction.sigma0_N_m: 5000000.0  # bristle (presliding) stiffness sigma0
    y.friction.sigma1_Ns_m: 34000.0  # bristle damping sigma1 at rest; fades as exp(-(v/vs)^2) with speed to keep the model passive
    y.friction.sigma2_Ns_m: 150.0  # viscous friction coefficient sigma2
    y.friction.negative_direction_scale: 1.0  # multiplier on Fc and Fs while the table moves in the negative direction (friction that differs by direction: a preload, a load or wear on one side)
    y.motor_coulomb_torque_Nm: 0.02  # motor-side Coulomb torque (bearings, seals)
    y.motor_viscous_Nms_rad: 0.0001  # motor-side viscous torque coefficient
    y.motor_presliding_m: 1.0e-06  # presliding range of the motor-side friction, in table travel
    y.scale_resolution_m: 1.0e-07  # grating scale resolution
    y.scale_noise_m: 2.0e-08  # grating scale noise (standard deviation)
    y.encoder_counts_per_rev: 10000  # motor encoder counts per revolution as the slave reads them (2500-line A/B output, x4)
    y.command_delay_periods: 1  # servo periods from the feedback sample to the current reaching the amplifier (slave computation)
    y.current_loop_bandwidth_hz: 1000.0  # amplifier current loop bandwidth, first-order lag (0 = ideal)
    y.dac_bits: 16  # current command DAC resolution over +-peak current (0 = unquantised)
    y.stroke_min_m: -0.15  # negative end of the stroke
    y.stroke_max_m: 0.15  # positive end of the stroke
    drift.warmup_coulomb_reduction: 0.0  # fraction by which Fc and Fs fall from cold to warm (0 = no warm-up)
    drift.warmup_viscous_reduction: 0.0  # fraction by which sigma2 falls from cold to warm
    drift.warmup_time_constant_s: 1800.0  # warm-up time constant
    drift.wear_per_m: 0.0  # relative change of Fc and Fs per metre travelled (negative: wear-in)
    drift.step_coulomb_scale: 1.0  # explicit multiplier on Fc and Fs
    drift.step_viscous_scale: 1.0  # explicit multiplier on sigma2
    clock_mode: "lock_step"  # lock_step: one period per command, as fast as possible; real_time: a wall timer at Ts [read-only]
    initial_position_m: [0.0, 0.0]  # where ~/reset puts the axes at rest [x, y] (m)
    heartbeat_period_s: 0.2  # idle republish period of the current sample (wall time) [read-only]
    command_timeout_s: 0.01  # real_time: a command older than this is dropped to zero current (amplifier watchdog)
    publish_clock: true  # publish the simulated time on /clock (disable, or remap, when several plants share a graph) [read-only]
