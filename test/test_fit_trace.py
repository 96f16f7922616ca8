"""Traces of one axis: made by the emulator (cnc-friction trace), read and refused (core.trace)."""
import os

from cnc_friction.cli.main import main
from cnc_friction.core import params
from cnc_friction.core import trace as trace_mod
from cnc_friction.core.runner import MachineConfig, run_motion
from cnc_friction.experiments import fit
import numpy as np
import pytest

SHORT = {'feeds_mm_min': (1000.0, 3000.0), 'amplitude_m': 2.0e-3, 'periods': 1, 'dwell_s': 0.05}


def test_trace_program_reverses_at_every_stroke_end_and_returns_to_rest():
    prog = fit.trace_program((500.0, 1000.0, 2000.0), amplitude_m=5e-3, periods=2)
    x = prog.position_m[:, 0]
    v = prog.velocity_m_s[:, 0]
    # Two strokes per feed: a reversal at each end but the very first start and last end.
    assert trace_mod.count_reversals(v) == 2 * 2 * 3 - 1
    assert x[0] == x[-1] == 0.0 and v[-1] == 0.0
    assert np.max(x) == pytest.approx(1e-2, rel=1e-6)   # 2 A
    assert np.max(v) == pytest.approx(2000.0 / 60e3, rel=1e-4)   # the highest feed
    assert np.all(prog.position_m[:, 1] == 0.0)   # the other axis stands still
    with pytest.raises(ValueError, match='feeds'):
        fit.trace_program((0.0,))


def test_emulator_trace_is_the_slave_on_the_machine():
    config = params.replace(MachineConfig(), {'plant.x.friction.coulomb_N': 30.0,
                                              'plant.x.friction.static_N': 36.0})
    prog = fit.trace_program(**SHORT)
    cols = fit.emulator_trace(config, prog, 'x')
    record = run_motion(prog, config, 'none')
    kf = config.plant.x.force_constant_N_A
    # The same run as the core runner's, sample for sample.
    assert np.array_equal(cols['force_N'], kf * record.get('x', 'current_command_A'))
    assert np.array_equal(cols['position_m'], record.get('x', 'position_feedback_m'))
    assert np.array_equal(cols['position_command_m'], prog.position_m[:, 0])
    step = config.plant.x.screw_lead_m / config.plant.x.encoder_counts_per_rev
    counts = cols['position_motor_m'] / step
    assert np.allclose(counts, np.round(counts), atol=1e-6)
    # Motor and table differ by the backlash, the screw's stretch and a count at most.
    stretch = np.max(np.abs(cols['force_N'])) / config.plant.x.axial_stiffness_N_m
    gap = np.abs(cols['position_motor_m'] - record.get('x', 'position_feedback_m'))
    assert np.max(gap) < config.plant.x.backlash_m / 2 + stretch + step + 1e-7


def test_cli_trace_writes_the_columns_and_reads_back(tmp_path, capsys):
    out = str(tmp_path / 'x.csv')
    assert main(['trace', out, '--feeds-mm-min', '1000', '3000', '--amplitude-mm', '2',
                 '--periods', '1', '--set', 'plant.x.friction.coulomb_N=20']) == 0
    with open(out) as fh:
        header = fh.readline().strip().split(',')
    assert header == ['t_s', 'position_command_m', 'velocity_command_m_s',
                      'acceleration_command_m_s2', 'position_m', 'position_motor_m', 'force_N']
    tr = trace_mod.read_trace(out)
    assert tr.sample_period_s == pytest.approx(1e-3)
    assert tr.position_step_m == pytest.approx(1e-7, rel=1e-6)   # the grating resolution
    assert tr.motor_position_step_m == pytest.approx(1e-6, rel=1e-6)   # 10 mm / 10,000
    assert tr.reversal_count == 3


def test_cli_trace_refuses_a_bad_machine_and_writes_nothing(tmp_path, capsys):
    out = str(tmp_path / 'x.csv')
    assert main(['trace', out, '--set', 'plant.x.friction.coulomb_N=-1']) == 2
    assert 'coulomb_N' in capsys.readouterr().err
    assert not os.path.exists(out)
