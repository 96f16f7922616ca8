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


# ------------------------------------------------------------------ the reader's refusals

@pytest.fixture(scope='module')
def columns():
    """Return a short emulator trace (3 reversals, 1 kHz)."""
    return fit.emulator_trace(MachineConfig(), fit.trace_program(**SHORT), 'x')


def _write(tmp_path, columns, name='t.csv', **changes):
    cols = {k: np.array(v, dtype=float) for k, v in columns.items()}
    for k, v in changes.items():
        if v is None:
            del cols[k]
        else:
            cols[k] = v
    return trace_mod.write_trace(str(tmp_path / name), cols)


def _refused(path, row, column, text, **kwargs):
    with pytest.raises(trace_mod.TraceError) as info:
        trace_mod.read_trace(path, **kwargs)
    err = info.value
    assert (err.file, err.row, err.column) == (path, row, column)
    assert text in str(err) and path in str(err)
    return err


def test_reader_infers_period_and_steps_and_converts_torque(tmp_path, columns):
    path = _write(tmp_path, columns)
    tr = trace_mod.read_trace(path)
    assert tr.force_source == 'force_N' and len(tr) == len(columns['t_s'])
    assert np.allclose(tr.force_N, columns['force_N'], rtol=1e-11, atol=1e-9)
    lead = 0.01
    torque = columns['force_N'] * lead / (2 * np.pi)
    path = _write(tmp_path, columns, 'q.csv', force_N=None, torque_Nm=torque)
    tq = trace_mod.read_trace(path, screw_lead_m=lead)
    assert tq.force_source == 'torque_Nm'
    assert np.allclose(tq.force_N, columns['force_N'], rtol=1e-9, atol=1e-9)
    current = columns['force_N'] * lead / (2 * np.pi * 0.5)
    path = _write(tmp_path, columns, 'i.csv', force_N=None, current_A=current)
    ti = trace_mod.read_trace(path, screw_lead_m=lead, torque_constant_Nm_A=0.5)
    assert np.allclose(ti.force_N, columns['force_N'], rtol=1e-9, atol=1e-9)


def test_several_files_hold_the_last_out(tmp_path, columns):
    paths = [_write(tmp_path, columns, f'{i}.csv') for i in range(3)]
    fitted, held = trace_mod.read_traces(paths)
    assert [t.path for t in fitted] == paths[:2] and held.path == paths[2]
    fitted, held = trace_mod.read_traces(paths[:1])
    assert len(fitted) == 1 and held is None


def test_refuses_a_missing_column(tmp_path, columns):
    path = _write(tmp_path, columns, position_m=None)
    _refused(path, 1, 'position_m', 'missing')
    path = _write(tmp_path, columns, 'f.csv', force_N=None)
    _refused(path, 1, 'force_N', 'one of force_N, torque_Nm, current_A')


def test_refuses_a_column_without_a_unit(tmp_path, columns):
    path = _write(tmp_path, columns)
    text = open(path).read().replace('force_N', 'force', 1)
    open(path, 'w').write(text)
    _refused(path, 1, 'force', 'names no unit')


def test_refuses_a_torque_without_the_lead(tmp_path, columns):
    path = _write(tmp_path, columns, force_N=None, torque_Nm=columns['force_N'] * 1e-3)
    _refused(path, 1, 'torque_Nm', 'screw lead')


def test_refuses_time_not_increasing(tmp_path, columns):
    t = columns['t_s'].copy()
    t[100] = t[99]
    _refused(_write(tmp_path, columns, t_s=t), 102, 't_s', 'does not increase')


def test_refuses_uneven_sampling(tmp_path, columns):
    t = columns['t_s'].copy()
    t[200:] += 0.5e-3   # one step of 1.5 ms in a 1 ms trace
    _refused(_write(tmp_path, columns, t_s=t), 202, 't_s', 'unevenly sampled')


@pytest.mark.parametrize('bad', [float('nan'), float('inf'), -float('inf')])
def test_refuses_nan_and_inf(tmp_path, columns, bad):
    f = columns['force_N'].copy()
    f[300] = bad
    _refused(_write(tmp_path, columns, force_N=f), 302, 'force_N', 'NaN and inf are refused')


def test_refuses_a_cell_that_is_not_a_number(tmp_path, columns):
    path = _write(tmp_path, columns)
    lines = open(path).read().splitlines()
    cells = lines[10].split(',')
    cells[4] = 'abc'
    lines[10] = ','.join(cells)
    open(path, 'w').write('\n'.join(lines) + '\n')
    _refused(path, 11, 'position_m', 'not a number')


def test_refuses_a_trace_without_reversal(tmp_path, columns):
    n = len(columns['t_s'])
    ramp = np.linspace(0.0, 0.01, n)
    path = _write(tmp_path, columns, position_command_m=ramp, velocity_command_m_s=None,
                  acceleration_command_m_s2=None)
    err = _refused(path, f'2-{n + 1}', 'position_command_m', 'no reversal')
    assert 'Coulomb level per direction' in err.reason


def test_refuses_a_saturated_force(tmp_path, columns):
    f = columns['force_N'].copy()
    top = float(np.max(f)) + 1.0
    f[400:400 + trace_mod.SATURATION_RUN] = top
    _refused(_write(tmp_path, columns, force_N=f), 402, 'force_N', 'saturated')
    # At the drive's limit, even for one sample.
    path = _write(tmp_path, columns, 'l.csv')
    k = int(np.argmax(np.abs(columns['force_N'])))
    _refused(path, k + 2, 'force_N', 'drive limit',
             force_limit_N=float(np.abs(columns['force_N'][k])))


def test_refuses_too_few_samples(tmp_path, columns):
    short = {k: v[:trace_mod.MIN_SAMPLES - 1] for k, v in columns.items()}
    _refused(_write(tmp_path, short), trace_mod.MIN_SAMPLES, 't_s', 'too few samples')
