"""The fit's stage 2, output-error refinement: the simulation, the recovery, identifiability."""
from cnc_friction.core import output_error as oe
from cnc_friction.core import params
from cnc_friction.core.runner import MachineConfig, run_motion
from cnc_friction.core.trace import Trace
from cnc_friction.experiments import fit
import numpy as np
import pytest

SHORT = fit.trace_program((1000.0, 3000.0), 2e-3, 1, dwell_s=0.05)
TRUE = {'plant.x.friction.coulomb_N': 25.0, 'plant.x.friction.static_N': 33.0,
        'plant.x.friction.sigma2_Ns_m': 150.0, 'plant.x.friction.stribeck_velocity_m_s': 2e-3}


def _trace(config, program=SHORT):
    c = fit.emulator_trace(config, program, 'x')
    return Trace('emulated', c['t_s'], c['position_command_m'], c['position_m'], c['force_N'],
                 1e-3, 1e-7, 'force_N', c['velocity_command_m_s'],
                 c['acceleration_command_m_s2'], c['position_motor_m'])


def test_simulation_is_the_core_runner_sample_for_sample():
    config = params.replace(MachineConfig(), TRUE)
    tr = _trace(config)
    force, position = oe.simulate(config, 'x', oe.TraceData.of(tr))
    record = run_motion(SHORT, config, 'none')
    assert np.array_equal(force, config.plant.x.force_constant_N_A
                          * record.get('x', 'current_command_A'))
    assert np.array_equal(position, record.get('x', 'position_feedback_m'))


def test_refinement_recovers_a_synthetic_machines_friction_within_10_percent():
    true = params.replace(MachineConfig(), TRUE)
    tr = _trace(true)
    out = fit.fit_axis([tr], MachineConfig(), 'x', processes=1, max_iterations=4)
    f, t = out['config'].plant.x.friction, true.plant.x.friction
    assert f.coulomb_N == pytest.approx(t.coulomb_N, rel=0.10)
    assert f.static_N == pytest.approx(t.static_N, rel=0.10)
    assert f.sigma2_Ns_m == pytest.approx(t.sigma2_Ns_m, rel=0.10)
    assert out['config'].plant.x.table_mass_kg == pytest.approx(30.0, rel=0.05)
    s2 = out['stage2']
    assert s2.cost < s2.cost_start
    # The other axis and everything not fitted stay the base machine's.
    assert out['config'].plant.y == MachineConfig().plant.y
    assert out['config'].controller == MachineConfig().controller


def test_simulations_in_worker_processes_give_the_same_residuals():
    config = MachineConfig()
    data = oe.TraceData.of(_trace(config))
    values = oe.physical_values(config.plant.x)
    jobs = [(config, 'x', {**values, 'friction.sigma0_N_m': s}, data) for s in (3e6, 6e6, 9e6)]
    serial = oe.serial_map(oe._residual_job, jobs)
    parallel = fit.parallel_map(oe._residual_job, jobs, 2)
    assert all(np.array_equal(a, b) for a, b in zip(serial, parallel))
    assert not np.array_equal(serial[0], serial[2])


def test_a_parameter_the_trace_does_not_excite_stays_at_its_default():
    # No Stribeck drop (Fs = Fc): the Stribeck velocity changes nothing the trace can show.
    flat = {'plant.x.friction.static_N': 16.5}
    base = params.replace(MachineConfig(), flat)
    tr = _trace(base)
    out = fit.fit_axis([tr], base, 'x', processes=1, max_iterations=2)
    s2 = out['stage2']
    assert 'friction.stribeck_velocity_m_s' in s2.not_determined
    assert out['config'].plant.x.friction.stribeck_velocity_m_s == \
        base.plant.x.friction.stribeck_velocity_m_s
    assert any('stribeck_velocity_m_s not determined' in n for n in s2.notes)


def test_correlation_length_known_answers():
    assert oe.correlation_length(np.array([1.0, -1.0] * 50)) == 1.0   # alternating: none
    r = np.repeat(np.random.default_rng(0).normal(size=200), 10)   # blocks of 10 samples
    assert 6.0 < oe.correlation_length(r) < 12.0


def test_closed_loop_check_known_answers():
    true = params.replace(MachineConfig(), TRUE)
    tr = _trace(true)
    # The machine that made the trace, checked against it: no error at all.
    own = fit.closed_loop_errors(true, 'x', tr)
    assert own['force_relative_error'] == 0.0
    assert own['position_error_relative_error'] == 0.0
    # The default machine is not that machine: its errors are not zero, and the fitted
    # twin's force error on an unseen trace (other feeds) is below the default machine's.
    held = _trace(true, fit.trace_program((1500.0,), 2e-3, 1, dwell_s=0.05))
    out = fit.fit_axis([tr], MachineConfig(), 'x', processes=1, max_iterations=4)
    base = fit.closed_loop_errors(MachineConfig(), 'x', held, out['stage1'])
    twin = fit.closed_loop_errors(out['config'], 'x', held, out['stage1'])
    assert base['force_relative_error'] > 0.0
    assert twin['force_relative_error'] < base['force_relative_error']
    assert twin['force_relative_error'] < twin['idim_force_relative_error']
    assert twin['idim_force_relative_error'] == base['idim_force_relative_error']


def test_a_trace_that_determines_nothing_keeps_the_base_machine(tmp_path):
    # `cnc-friction trace a.csv --amplitude-mm 2 --periods 1` of the default machine, fitted
    # from the default machine: no refined parameter's change stands above the simulation
    # noise. Stage 2 has nothing to move and keeps the base values (it used to fail in
    # least_squares with an empty problem).
    from cnc_friction.core.trace import write_trace
    from cnc_friction.report import fit_report

    base = MachineConfig()
    path = write_trace(str(tmp_path / 'a.csv'), fit.emulator_trace(
        base, fit.trace_program(fit.TRACE_FEEDS_MM_MIN, 2e-3, 1)))
    result = fit_report.run_fit([path], base, 'x', processes=1, max_iterations=3)
    s2 = result['stage2']
    assert s2['determined'] == [] and set(s2['not_determined']) == set(oe.REFINED)
    kept = oe.physical_values(base.plant.x)
    assert {n: s2['values'][n] for n in oe.REFINED} == {n: kept[n] for n in oe.REFINED}
    assert s2['cost'] == s2['cost_start']
