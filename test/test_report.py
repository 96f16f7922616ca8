"""
The experiment report: files, JSON, markdown tables, figures, shortfalls, missing sections.

The inputs are faked in the runner's formats (results dict and ServoRecords with synthetic
reversal glitches) so the test is fast; one test runs the real core to check the record
format end to end.
"""
from __future__ import annotations

import copy
import json
import math

from cnc_friction.core.duration_function import DurationFunction
from cnc_friction.core.grnn import GRNN
from cnc_friction.core.record import Reversal, ServoRecord
from cnc_friction.experiments import paper_tables as paper
from cnc_friction.experiments.paper_results import PaperResults
from cnc_friction.report import report
import numpy as np
import pytest

FEEDS = (500.0, 1000.0, 2000.0, 3000.0)
MODES = ('none', 'dob_paper', 'dob', 'pulse', 'position_pulse', 'friction_free')
# Fraction of the uncompensated value per mode: every goal met with margin.
MODE_FACTOR = {'none': 1.0, 'dob_paper': 0.8, 'dob': 0.5, 'pulse': 0.08, 'position_pulse': 0.3,
               'friction_free': 0.06}
NONE_UM = {'contour_error_peak_um': 12.0, 'tracking_error_abs_mean_um': 4.0,
           'tracking_error_abs_peak_um': 12.5, 'tracking_error_rms_um': 6.0}
RECONSTRUCTIONS = ['J = RMS of e over T_m (reconstructed, Section 3).',
                   'Duration function: piecewise linear in a, clamped outside.']


# ---------------------------------------------------------------------------- builders

def indicators(factor: float, scale: float = 1.0) -> dict:
    out = {}
    for axis in ('x', 'y'):
        for key, v in NONE_UM.items():
            out[f'{axis}_{key}'] = v * scale * factor * (1.1 if axis == 'y' else 1.0)
    out['J_x_um'] = out['x_tracking_error_rms_um']
    out['J_y_um'] = out['y_tracking_error_rms_um']
    out['x_reversal_count'] = 2   # an extra key the report must tolerate
    return out


def modes(scale: float = 1.0) -> dict:
    return {m: indicators(MODE_FACTOR[m], scale) for m in MODES}


def learned_functions_dict() -> dict:
    channels = {}
    for axis, k in (('x', 1.0), ('y', 1.4)):
        a_dur = [0.002, 0.010, 0.040, 0.120]
        t_dur = [0.040 * k, 0.030 * k, 0.020 * k, 0.014 * k]
        a_amp = list(np.geomspace(0.002, 0.120, 12))
        y_amp = [1e-3 * k * (0.6 + 0.4 * math.log10(a / 0.002)) for a in a_amp]
        channels[axis] = {
            'duration_function': DurationFunction(a_dur, t_dur).to_parameters(),
            'amplitude_function': GRNN(a_amp, y_amp, smoothing=0.15).to_parameters(),
            'interval_accelerations_m_s2': a_dur, 'transition_times_s': [0.02] * 4,
            'duration_accelerations_m_s2': a_dur, 'optimal_durations_s': t_dur,
            'duration_J_D_m': [1e-6] * 4, 'duration_amplitudes_m_s': [1e-3] * 4,
            'coarse_accelerations_m_s2': a_amp[::2], 'coarse_amplitudes_m_s': y_amp[::2],
            'coarse_J_m': [1e-6] * 6, 'optimal_accelerations_m_s2': a_amp,
            'optimal_amplitudes_m_s': y_amp, 'optimal_J_m': [None] * 12,
        }
    return {'learner': 'efficient', 'rise_time_s': 0.002, 'trial_count': 57,
            'machine_time_s': 123.4, 'notes': ['fake functions'], 'channels': channels}


def full_results() -> dict:
    circles = [{'radius_mm': 25.0, 'feed_mm_min': f,
                'reverse_acceleration_mm_s2': paper.reverse_acceleration_mm_s2(f),
                'modes': modes(0.5 + f / 3000.0)} for f in FEEDS]
    s_curves = [{'name': name, 'axis': 'x', **p, 'modes': modes(0.8)}
                for name, p in paper.S_CURVES.items()]
    relearned = learned_functions_dict()
    for c in relearned['channels'].values():   # the step asks for stronger pulses
        amp = c['amplitude_function']
        amp['points_amplitude_m_s'] = [1.3 * v for v in amp['points_amplitude_m_s']]
    trace = []
    for i in range(30):
        j = 0.6 if i < 10 else (1.8 if i < 20 else 0.7)
        event = {10: 'friction step', 13: 'learning necessary', 20: 'relearned'}.get(i, '')
        # As the runner writes it: one axis per reversal, null for the other.
        trace.append({'index': i, 'machine_time_s': 1.2 * i,
                      'J_x_um': j if i % 2 == 0 else None,
                      'J_y_um': 1.1 * j if i % 2 else None, 'event': event})
    return {
        'settings': {'monitoring_time_s': 0.2, 'learning': {'learner': 'efficient',
                                                            'required_J_m': 1e-6}},
        'versions': {'cnc_friction': '0.1.0', 'python': '3.12'},
        'flow': {'J_before_um': 4.2, 'J_r_um': 1.0, 'learning_necessary': True},
        'circle': circles,
        's_curve': s_curves,
        'learning': {'learner': 'efficient', 'trials': 57, 'machine_time_s': 123.4,
                     'wall_time_s': 45.6, 'notes': ['fake functions'],
                     'position_pulse': {'learner': 'efficient', 'trials': 40,
                                        'machine_time_s': 80.0, 'wall_time_s': 30.0,
                                        'notes': []},
                     'comparison': {'paper': {'learner': 'paper', 'trials': 600,
                                              'machine_time_s': 1400.0, 'wall_time_s': 500.0,
                                              'J_x_um': 0.5, 'notes': ['grid sweeps']}},
                     'relearn_trials': 12,
                     'functions': learned_functions_dict()},
        'time_varying': {'before': indicators(0.05), 'after_step': indicators(0.2),
                         'after_step_none': indicators(1.4),
                         'after_relearning': indicators(0.06), 'relearn_trials': 12,
                         'relearn_machine_time_s': 30.5, 'relearn_wall_time_s': 9.0,
                         'functions_after_relearning': relearned,
                         'first_trials': 57, 'detected_after_reversals': 3,
                         'step': {'step_coulomb_scale': 1.4}, 'j_trace': trace,
                         'mode': 'pulse'},
        'reconstructions': list(RECONSTRUCTIONS),
    }


def _glitch_m(t_s, reversals, amplitude_m, tau_s=0.015):
    """Friction-like error after each reversal: a fast rise and an exponential decay."""
    e = np.zeros_like(t_s)
    for tr, sign in reversals:
        u = np.clip((t_s - tr) / tau_s, 0.0, None)
        e += sign * amplitude_m * u * np.exp(1.0 - u)
    return e


def fake_circle_record(feed_mm_min: float, mode: str, radius_m=0.025, seed=0) -> ServoRecord:
    ts = 0.001
    omega = feed_mm_min / 60e3 / radius_m
    n = int(round(2.0 * math.pi / omega / ts)) + 200
    rec = ServoRecord.empty(n, ts)
    t = rec.time_s
    theta = -math.pi / 4 + omega * np.clip(t - 0.1, 0.0, 2.0 * math.pi / omega)
    cmd = {'x': radius_m * np.cos(theta), 'y': radius_m * np.sin(theta)}
    rng = np.random.default_rng(seed)
    amp = 10e-6 * MODE_FACTOR[mode]
    for i, axis in enumerate(('x', 'y')):
        d = np.diff(cmd[axis])
        idx = [k + 1 for k in range(1, d.size) if d[k] * d[k - 1] < 0.0]
        revs = [(t[k], 1 if d[k] > 0 else -1) for k in idx]
        rec.columns[f'{axis}.position_command_m'] = cmd[axis]
        rec.columns[f'{axis}.position_feedback_m'] = (
            cmd[axis] - _glitch_m(t, revs, amp) + rng.normal(0.0, 0.02e-6, n))
        rec.reversals += [Reversal(axis, k, float(t[k]), s, radius_m * omega ** 2)
                          for k, (_, s) in zip(idx, revs)]
    rec.reversals.sort(key=lambda r: r.index)
    return rec


def fake_s_curve_record(mode: str, seed=0) -> ServoRecord:
    ts, n = 0.001, 1600
    rec = ServoRecord.empty(n, ts)
    t = rec.time_s
    x = 0.03 * np.sin(math.pi * t / 1.6) ** 2   # out and back with one reversal at 0.8 s
    k = 800
    rec.columns['x.position_command_m'] = x
    rng = np.random.default_rng(seed)
    rec.columns['x.position_feedback_m'] = (x
                                            - _glitch_m(t, [(t[k], -1)], 8e-6 * MODE_FACTOR[mode])
                                            + rng.normal(0.0, 0.02e-6, n))
    rec.reversals.append(Reversal('x', k, float(t[k]), -1, 0.01))
    return rec


def fake_records(feeds=FEEDS, s_names=tuple(paper.S_CURVES)) -> dict:
    recs = {}
    for f in feeds:
        for m in MODES:
            recs[f'circle_F{f:g}_{m}'] = fake_circle_record(f, m)
    for name in s_names:
        for m in MODES:
            recs[f's_curve_{name}_{m}'] = fake_s_curve_record(m)
    return recs


EXPECTED_PNGS = ([f'circle_polar_F{int(f)}.png' for f in FEEDS]
                 + [f'reversal_tracking_F{int(f)}.png' for f in FEEDS]
                 + [f's_curve_tracking_{n}.png' for n in paper.S_CURVES]
                 + ['learned_functions.png', 'indicator_bars.png', 'j_trace.png'])


@pytest.fixture(scope='module')
def full(tmp_path_factory):
    out = tmp_path_factory.mktemp('report')
    results = full_results()
    results['circle'][0]['modes']['dob']['x_contour_error_peak_um'] = math.nan  # -> null
    messages = []
    paths = report.write_report(out, results, fake_records(), progress=messages.append)
    return out, results, paths, messages


# ---------------------------------------------------------------------------- tests

def test_files_written_and_reported(full):
    out, _, paths, messages = full
    expected = set(EXPECTED_PNGS) | {'report.json', 'report.md'}
    assert set(paths) == expected
    for name in expected:
        assert (out / name).is_file(), name
    assert len(messages) == len(expected)   # one progress message per file


def test_report_json(full):
    out, results, _, _ = full
    text = (out / 'report.json').read_text(encoding='utf-8')
    assert 'NaN' not in text and 'Infinity' not in text
    data = json.loads(text)
    assert set(results) <= set(data)
    assert sorted(data['report_files']) == sorted(EXPECTED_PNGS + ['report.json', 'report.md'])
    assert data['circle'][0]['modes']['dob']['x_contour_error_peak_um'] is None
    assert data['learning']['functions']['channels']['x']['optimal_J_m'][0] is None
    assert data['settings'] == results['settings']
    assert text == json.dumps(data, indent=2, sort_keys=True) + '\n'   # stable key order


def test_report_markdown(full):
    out, _, _, _ = full
    md = (out / 'report.md').read_text(encoding='utf-8')
    for header in ('## Settings', '## Versions', '## Circles, X-axis reversal',
                   '## Circles, Y-axis reversal', '## S-curves S1-S4',
                   '## Pulse characteristic parameter learning',
                   '## Time-varying friction', '## What falls short',
                   '## Reconstruction choices', '| F (mm/min) | a (mm/s²) | indicator | '
                   'paper WTFC | paper WFC | paper WDOB |'):
        assert header in md, header
    for value in ('6.89', '3.33', '2.50', '4.96', '20.21', '8.15', '2.778', '100'):
        assert value in md, value
    for claim in ('> 63 %', '> 54 %', '> 58 %', '> 71 %', '> 62 %', '> 69 %', '> 76 %',
                  '> 75 %'):
        assert claim in md, claim
    for item in RECONSTRUCTIONS:
        assert f'- {item}' in md
    assert 'Every checked cell meets every goal.' in md
    assert '21.1 %' in md            # relearn trials 12 of 57
    assert 'after 3 reversals' in md
    assert 'J_r = 1 µm' in md
    assert 'learning is necessary' in md                      # the Figure 6 flow line
    assert '| relearning after the friction step | efficient | 12 |' in md
    assert '| comparison: paper learner | paper | 600 |' in md
    assert 'after the step, no compensation' in md
    assert 'functions_after_relearning' not in md            # containers stay in the JSON


def test_pngs_are_real_images(full):
    import matplotlib.image as mpimg

    out, _, _, _ = full
    for name in EXPECTED_PNGS:
        path = out / name
        raw = path.read_bytes()
        assert raw[:8] == b'\x89PNG\r\n\x1a\n', name
        assert len(raw) > 10_000, name
        img = mpimg.imread(path)
        assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 300, name
        assert float(np.var(img[..., :3])) > 1e-3, name


def test_shortfalls_exactly_the_failing_cells(tmp_path):
    results = full_results()
    assert report.shortfalls(PaperResults.from_dict(results)) == ([], [])
    c500 = results['circle'][0]['modes']
    c3000 = results['circle'][3]['modes']
    s2 = results['s_curve'][1]['modes']
    # X F500 RMS: pulse 30 % of none -> reduction 70 % < 80 %.
    c500['pulse']['x_tracking_error_rms_um'] = 0.3 * c500['none']['x_tracking_error_rms_um']
    # Y F3000 abs mean: dob_paper better than pulse (pulse still reduces > 80 %).
    c3000['dob_paper']['y_tracking_error_abs_mean_um'] = (
        0.5 * c3000['pulse']['y_tracking_error_abs_mean_um'])
    # The well-designed dob winning a cell is reported in its own section, not a shortfall.
    c3000['dob']['x_tracking_error_rms_um'] = 0.5 * c3000['pulse']['x_tracking_error_rms_um']
    # S2 X peak contour: pulse 1.1 um above the floor, reduction still >= 80 %.
    s2['pulse']['x_contour_error_peak_um'] = s2['friction_free']['x_contour_error_peak_um'] + 1.1
    # The Y axis of an X-only S-curve does not count: a bad value there is no shortfall.
    s2['pulse']['y_contour_error_peak_um'] = 1e3
    # S4 loses its friction-free run: the floor check is not made there, not failed.
    del results['s_curve'][3]['modes']['friction_free']

    missed, unchecked = report.shortfalls(PaperResults.from_dict(results))
    got = {(m['section'], m['case'], m['axis'], m['indicator'], m['goal']) for m in missed}
    assert got == {
        ('x_circle', 'F500', 'x', 'tracking_error_rms_um', 'reduction'),
        ('y_circle', 'F3000', 'y', 'tracking_error_abs_mean_um', 'better_than_dob_paper'),
        ('s_curve', 'S2', 'x', 'contour_error_peak_um', 'near_floor'),
    }
    assert len(missed) == 3
    assert {(u['case'], u['goal']) for u in unchecked} == {('S4', 'near_floor')}
    assert len(unchecked) == 2   # the two peaks of S4

    report.write_report(tmp_path, results, {})
    md = (tmp_path / 'report.md').read_text(encoding='utf-8')
    section = md.split('## What falls short', 1)[1].split('## Figures', 1)[0]
    assert '3 cells miss a goal:' in section
    bullets = [line for line in section.splitlines() if line.startswith('- ')]
    assert len(bullets) == 3 + 2
    assert 'X circle F = 500 mm/min, RMS tracking error: pulse reduces it by 70.0 %' in section
    assert 'not better than dob_paper' in section and 'above the friction-free' in section
    comp = md.split('## Two comparisons', 1)[1].split('\n## ', 1)[0]
    assert 'better in 47 of 48 cells' in comp    # paper: the one dob_paper cell
    assert 'better in 47 of 48 cells' in comp.split('honest comparison', 1)[1]
    assert 'X circle F = 3000 mm/min | RMS tracking error' in comp
    data = json.loads((tmp_path / 'report.json').read_text(encoding='utf-8'))
    assert data['comparisons']['honest']['losses'][0]['indicator'] == 'tracking_error_rms_um'


def test_missing_sections(tmp_path):
    # A quick run: circles only, no records, no learning, no time-varying case.
    results = {'circle': full_results()['circle'][:1], 'settings': {'quick': True}}
    messages = []
    paths = report.write_report(tmp_path / 'quick', results, {}, progress=messages.append)
    assert set(paths) == {'report.json', 'report.md', 'indicator_bars.png'}
    md = (tmp_path / 'quick' / 'report.md').read_text(encoding='utf-8')
    for section in ('s_curve', 'learning', 'time_varying', 'reconstructions', 'versions'):
        assert f'section `{section}` missing' in md, section
    assert 'circle_polar_F500.png not drawn' in md
    assert 'learned_functions.png not drawn' in md
    json.loads((tmp_path / 'quick' / 'report.json').read_text(encoding='utf-8'))

    # Nothing at all still gives a report.
    paths = report.write_report(tmp_path / 'empty', {}, None)
    assert set(paths) == {'report.json', 'report.md'}
    md = (tmp_path / 'empty' / 'report.md').read_text(encoding='utf-8')
    assert 'Nothing to check' in md


def test_output_is_deterministic(tmp_path):
    results = full_results()
    results['circle'] = results['circle'][1:2]
    results['s_curve'] = results['s_curve'][:1]
    recs = fake_records(feeds=(1000.0,), s_names=('S1',))
    a = report.write_report(tmp_path / 'a', copy.deepcopy(results), recs)
    b = report.write_report(tmp_path / 'b', copy.deepcopy(results), recs)
    assert sorted(a) == sorted(b)
    for name in a:
        assert (tmp_path / 'a' / name).read_bytes() == (tmp_path / 'b' / name).read_bytes(), name


def test_paper_tables():
    from cnc_friction.core.trajectory import PAPER_S_CURVES
    from cnc_friction.experiments import calibration

    accel = [round(r['reverse_acceleration_mm_s2'], 2) for r in paper.table3_rows()]
    assert accel == [2.78, 11.11, 44.44, 100.0]
    # The claims are the minima of Table 3's own columns, in the table's order.
    mins = paper.table3_min_reduction_pct('WFC')
    for key, claim in paper.CLAIMED_MIN_REDUCTION_PCT['x_circle'].items():
        assert abs(mins[key] - claim) < 1.0, key
    assert min(mins.values()) == pytest.approx(paper.CLAIMED_OVERALL_MIN_REDUCTION_PCT, abs=0.5)
    assert paper.S_CURVES == PAPER_S_CURVES
    for feed, cells in paper.TABLE3.items():
        assert cells == calibration.PAPER_TABLE3[feed]
    assert paper.TABLE3_ORDER == calibration.PAPER_TABLE3_ORDER


def test_with_records_from_the_core(tmp_path):
    from cnc_friction.core import indicators as ind
    from cnc_friction.core.runner import MachineConfig, run_motion
    from cnc_friction.core.trajectory import circle, mm_min_to_m_s

    feed = 3000.0
    program = circle(0.025, mm_min_to_m_s(feed))
    recs, entry_modes = {}, {}
    for mode in ('none', 'dob'):
        rec = run_motion(program, MachineConfig(), mode)
        recs[f'circle_F3000_{mode}'] = rec
        res = ind.motion_indicators(rec, 0.2, 'circle', center_m=(0.0, 0.0), radius_m=0.025)
        entry_modes[mode] = {k: v for k, v in res.items() if not k.endswith('per_reversal')}
    results = {'circle': [{'radius_mm': 25.0, 'feed_mm_min': feed,
                           'reverse_acceleration_mm_s2': 100.0, 'modes': entry_modes}]}
    paths = report.write_report(tmp_path, results, recs)
    assert {'circle_polar_F3000.png', 'reversal_tracking_F3000.png'} <= set(paths)
    md = (tmp_path / 'report.md').read_text(encoding='utf-8')
    assert 'figure circle_polar_F3000.png not drawn' not in md
    assert 'figure reversal_tracking_F3000.png not drawn' not in md
    assert '| 3000 | 100 | peak contour error | 20.09 |' in md


def test_required_J_and_monitoring_time_lookup():
    from cnc_friction.report import figures

    def of(d):
        return PaperResults.from_dict(d)

    assert figures.required_J_um(of({})) == (pytest.approx(2.0), False)   # the core's default
    assert figures.required_J_um(of({'settings': {'learning': {'required_J_m': 3e-6}}})) == (
        pytest.approx(3.0), True)
    assert figures.required_J_um(of({'flow': {'J_r_um': 0.5},
                                     'settings': {'required_J_m': 2e-6}})) == (0.5, True)
    assert figures.monitoring_time_s(of({'settings': {'a': {'monitoring_time_s': 0.1}}})) == 0.1
    assert figures.monitoring_time_s(of({})) == 0.2


def test_dob_bandwidth_sweep_figure(tmp_path):
    sweep = {'g_rad_s': [5.0, 14.0, 40.0, 100.0], 'dob_g_rad_s': 40.0, 'dob_paper_g_rad_s': 14.0,
             'by_feed': {f'{f:g}': {'reduction_pct': [5.0, 20.0, 40.0, 60.0 - f / 1e3]}
                         for f in FEEDS}}
    import matplotlib.image as mpimg
    paths = report.write_report(tmp_path, {'dob_bandwidth_sweep': sweep}, {})
    assert 'dob_bandwidth_sweep.png' in paths
    img = mpimg.imread(paths['dob_bandwidth_sweep.png'])
    assert img.shape[0] > 300 and float(np.var(img[..., :3])) > 1e-3
