"""The cnc-friction command line: known answers against the core, usage errors, demo output."""
import json
import os
import subprocess
import sys
import tempfile

from cnc_friction.cli import graph_link
from cnc_friction.cli.main import main
from cnc_friction.core.compensation import PulseFunctions
from cnc_friction.core.indicators import (INDICATOR_KEYS, motion_indicators,
                                          reconstructed_monitoring_times_s)
from cnc_friction.core.runner import MachineConfig, run_motion
from cnc_friction.core.strict_json import json_safe as jsonable
from cnc_friction.core.trajectory import circle, mm_min_to_m_s, paper_s_curve
import pytest

SRC = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'src')
CORE_KEYS = ([f'{a}_{k}' for a in ('x', 'y') for k in INDICATOR_KEYS]
             + ['J_x_um', 'J_y_um', 'x_reversal_count', 'y_reversal_count',
                'x_per_reversal', 'y_per_reversal', 'x_monitoring_time_s',
                'y_monitoring_time_s'])


def _json_out(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_run_circle_json_equals_core(capsys):
    out = _json_out(capsys, ['run', 'circle', '--radius-mm', '5', '--feed-mm-min', '1000',
                             '--json', '--embedded'])
    assert out['source'] == 'embedded' and out['mode'] == 'none'
    assert set(out['indicators']) == set(CORE_KEYS)
    prog = circle(0.005, mm_min_to_m_s(1000))
    rec = run_motion(prog, MachineConfig(), 'none')
    # The default Tm: reconstructed, t3 - t0 of the uncompensated motion (here itself).
    tm = reconstructed_monitoring_times_s(rec)
    assert out['monitoring_time_s'] == pytest.approx(tm)
    ind = motion_indicators(rec, tm, contour='circle', center_m=(0.0, 0.0), radius_m=0.005)
    assert out['indicators'] == jsonable(ind)
    assert out['program']['samples'] == len(prog)
    assert out['program']['metadata']['reverse_acceleration_m_s2'] == pytest.approx(
        mm_min_to_m_s(1000) ** 2 / 0.005)


def test_run_default_is_embedded_without_a_graph(capfd):
    # capfd: a graph lookup starts rclpy's EventsExecutor, which needs a real stderr fd.
    empty_ns = f'/no_graph_here_{os.getpid()}'
    out = _json_out(capfd, ['run', 'circle', '--radius-mm', '5', '--json',
                            '--namespace', empty_ns])
    assert out['source'] == 'embedded'


def test_run_hand_pulse_equals_core(capsys):
    out = _json_out(capsys, ['run', 'circle', '--radius-mm', '5', '--mode', 'pulse',
                             '--pulse-amplitude-mm-s', '2', '--pulse-duration-ms', '20',
                             '--json', '--embedded'])
    assert out['pulse']['amplitude_m_s'] == pytest.approx(2e-3)
    assert out['pulse']['duration_s'] == pytest.approx(0.02)
    prog = circle(0.005, mm_min_to_m_s(1000))
    rec = run_motion(prog, MachineConfig(), 'pulse', PulseFunctions.constant(2e-3, 0.02))
    # Judged over the Tm of the same circle run uncompensated, as the report does.
    tm = reconstructed_monitoring_times_s(run_motion(prog, MachineConfig(), 'none'))
    ind = motion_indicators(rec, tm, contour='circle', center_m=(0.0, 0.0), radius_m=0.005)
    assert out['indicators'] == jsonable(ind)


def test_run_s_curve_single_axis(capsys):
    out = _json_out(capsys, ['run', 's-curve', '--name', 'S2', '--axis', 'y', '--json',
                             '--embedded'])
    prog = paper_s_curve('S2', 'y')
    rec = run_motion(prog, MachineConfig(), 'none')
    ind = motion_indicators(rec, reconstructed_monitoring_times_s(rec), contour=None)
    assert out['indicators'] == jsonable(ind)
    assert out['indicators']['y_reversal_count'] == 1
    assert out['indicators']['x_reversal_count'] == 0
    assert out['indicators']['x_contour_error_peak_um'] is None   # NaN -> null


def test_run_set_and_friction_free(capsys):
    base = _json_out(capsys, ['run', 'sinusoid', '--json', '--embedded'])
    free = _json_out(capsys, ['run', 'sinusoid', '--json', '--embedded', '--friction-free'])
    more = _json_out(capsys, ['run', 'sinusoid', '--json', '--embedded',
                              '--set', 'plant.x.friction.coulomb_N=60'])
    peak = 'x_tracking_error_abs_peak_um'
    assert free['indicators'][peak] < base['indicators'][peak] < more['indicators'][peak]


def test_run_table_output(capsys):
    assert main(['run', 'circle', '--radius-mm', '5', '--embedded']) == 0
    text = capsys.readouterr().out
    for label in ('peak contour error', 'abs peak tracking error', 'RMS tracking error',
                  'abs mean tracking error', 'J (evaluation function)', 'reversals'):
        assert label in text


@pytest.mark.parametrize('argv, message', [
    ([], 'required'),
    (['frobnicate'], 'invalid choice'),
    (['run'], 'required'),
    (['run', 'spiral'], 'invalid choice'),
    (['run', 'circle', '--radius-mm', 'abc'], 'invalid float'),
    (['run', 'circle', '--radius-mm', '-5'], '--radius-mm must be > 0'),
    (['run', 'circle', '--mode', 'magic'], 'invalid choice'),
    (['run', 'circle', '--radius-mm', '1', '--feed-mm-min', '30000'], 'shorter than'),
    (['run', 'circle', '--mode', 'dob', '--pulse-duration-ms', '10'],
     '--pulse-duration-ms is for --mode pulse, shaped_pulse, decaying_pulse or position_pulse'),
    (['run', 'circle', '--mode', 'position_pulse', '--embedded'],
     'needs --pulse-amplitude-um'),
    (['run', 'circle', '--set', 'nonsense=1'], 'unknown parameter'),
    (['run', 'circle', '--set', 'plant.x.friction.coulomb_N=-1'], 'below the minimum'),
    (['run', 'circle', '--embedded', '--graph'], 'not allowed with'),
    (['run', 's-curve', '--name', 'S9'], 'invalid choice'),
    (['run', 's-curve', '--velocity-mm-s', '3'], 'custom s-curve'),
    (['demo', '--processes', '0'], '--processes'),
    (['demo', '--feeds-mm-min', '-1'], 'feeds must be > 0'),
    # refused before any work, also when the calibration (which checked it) is skipped
    (['demo', '--skip-calibration', '--set', 'plant.bogus=1'], 'unknown parameter'),
    (['mode', 'turbo'], 'invalid choice'),
])
def test_bad_arguments_exit_2_with_a_message(capsys, argv, message):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err
    assert 'usage:' in err
    assert 'Traceback' not in err


def test_help_exits_0(capsys):
    assert main(['--help']) == 0
    out = capsys.readouterr().out
    for cmd in ('demo', 'calibrate', 'run', 'up', 'mode', 'watch', 'state'):
        assert cmd in out


def test_graph_required_but_missing_is_a_clear_error(capfd):
    empty_ns = f'/no_graph_here_{os.getpid()}'
    assert main(['run', 'circle', '--graph', '--namespace', empty_ns,
                 '--graph-timeout-s', '0.5']) == 1
    err = capfd.readouterr().err
    assert 'not available' in err or 'no running graph' in err
    assert 'Traceback' not in err


def test_calibrate_quick_writes_calibration_json(tmp_path, capsys):
    out_dir = tmp_path / 'out'
    assert main(['calibrate', '--quick', '--out', str(out_dir)]) == 0
    captured = capsys.readouterr()
    assert 'paper WTFC' in captured.out and 'friction-free' in captured.out
    assert '[ 1/10]' in captured.err                # one progress line per run
    data = json.loads((out_dir / 'calibration.json').read_text())
    assert data['experiment'] == 'calibration'
    assert [r['feed_mm_min'] for r in data['feeds']] == [1000.0, 3000.0]
    for row in data['feeds']:
        assert set(row['runs']) == {'none', 'friction_free', 'hand_pulse', 'dob', 'dob_paper'}
        assert row['paper_wtfc_peak_contour_error_um'] in (13.37, 20.09)
        assert isinstance(row['within_band'], bool)


def test_demo_and_run_start_without_rclpy():
    code = ('import sys, io, contextlib\n'
            'from cnc_friction.cli.main import main\n'
            'with contextlib.redirect_stdout(io.StringIO()):\n'
            "    assert main(['run', 'circle', '--radius-mm', '5', '--json', '--embedded']) == 0\n"
            "    assert main(['--help']) == 0\n"
            "    assert main(['calibrate', '--quick', '--feeds-mm-min', '3000', '--out', "
            "sys.argv[1], '--quiet']) == 0\n"
            "assert 'rclpy' not in sys.modules, 'rclpy imported'\n")
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get('PYTHONPATH', ''))
    res = subprocess.run([sys.executable, '-c', code, tempfile.mkdtemp()], env=env,
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr


def test_benchmark_core_figure_layout(tmp_path, capsys):
    from cnc_friction.cli.benchmark import main as bench_main

    out = tmp_path / 'bench.json'
    assert bench_main(['--core-only', '--quick', '--duration-s', '0.5', '--out', str(out)]) == 0
    data = json.loads(out.read_text())
    fig = data['figures']['servo_period_cost']
    assert fig['unit'] == 'us/period' and fig['value'] > 0
    for mode in ('none', 'dob', 'pulse'):
        m = fig['modes'][mode]
        assert m['with_recording_mean_us'] > 0 and m['without_recording_mean_us'] > 0
        assert m['per_step']['p99_us'] >= m['per_step']['p50_us']
    assert 'us/period' in capsys.readouterr().out


@pytest.fixture
def running_graph(monkeypatch):
    """Yield the node graph in this process under a namespace of its own."""
    mod = graph_link.graph_module()
    if mod is None:
        pytest.skip('no graph module')
    # Keep the test's traffic on this host; a private namespace and no /clock keep it
    # apart from any other graph there.
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE',
                       os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST'))
    from cnc_friction.nodes import ros_context

    ns = f'/test_cli_{os.getpid()}'
    # Our own context: the default one cannot be re-initialised once shut down.
    with ros_context() as ctx:
        graph = mod.bring_up(namespace=ns, context=ctx, parameter_overrides_by_node={
            'worktable_plant': {'publish_clock': False}})
        try:
            yield ns
        finally:
            graph.shutdown()


def test_graph_run_equals_embedded_and_mode_state(running_graph, capfd):
    # capfd, not capsys: rclpy's EventsExecutor needs a real stderr file descriptor.
    capsys = capfd
    ns = running_graph
    argv = ['run', 'circle', '--radius-mm', '5', '--json']
    on_graph = _json_out(capsys, argv + ['--graph', '--namespace', ns])
    embedded = _json_out(capsys, argv + ['--embedded'])
    assert on_graph['source'] == 'graph' and embedded['source'] == 'embedded'
    assert on_graph['indicators'] == embedded['indicators']
    monitor = on_graph['graph_monitor_indicators']
    assert monitor['x_contour_error_peak_um'] == embedded['indicators']['x_contour_error_peak_um']

    assert main(['mode', 'dob', '--namespace', ns]) == 0
    assert 'dob' in capsys.readouterr().out
    state = _json_out(capsys, ['state', '--namespace', ns, '--json'])
    assert state['parameters']['slave_controller']['compensation.mode'] == 'dob'
    assert {'worktable_plant', 'slave_controller'} <= set(state['nodes'])
    # Options only the embedded machine has are refused on a graph.
    assert main(argv + ['--graph', '--namespace', ns, '--friction-free']) == 2
    assert '--embedded runs only' in capsys.readouterr().err


def test_mode_commands_offer_the_cores_modes(capsys):
    # `mode` and `run --mode` take their choices from the mode table (core/modes.py).
    from cnc_friction.core import modes
    for argv in (['mode', '--help'], ['run', 'circle', '--help']):
        assert main(argv) == 0
        assert '{' + ','.join(modes.names()) + '}' in capsys.readouterr().out
    assert 'dob_paper' in modes.names()
