"""The ISO 230-4 circular test in report.json and report.md, from real core records."""
import json

from cnc_friction.core.indicators import iso230_4_circular
from cnc_friction.core.runner import MachineConfig, run_motion
from cnc_friction.core.trajectory import circle, mm_min_to_m_s
from cnc_friction.report import circular_test
from cnc_friction.report.report import write_report
import pytest

RADIUS_MM = 5.0
FEED = 1000.0


@pytest.fixture(scope='module')
def records():
    program = circle(RADIUS_MM * 1e-3, mm_min_to_m_s(FEED))
    return {f'circle_F1000_{mode}': run_motion(program, MachineConfig(), mode)
            for mode in ('none', 'dob')}


def _results():
    # Only what the section reads; the indicators do not matter to it.
    return {'circle': [{'radius_mm': RADIUS_MM, 'feed_mm_min': FEED,
                        'reverse_acceleration_mm_s2': (FEED / 60.0) ** 2 / RADIUS_MM,
                        'modes': {'none': {}, 'dob': {}, 'pulse': {}}}]}


def test_report_states_G_F_and_the_conditions(records, tmp_path):
    write_report(tmp_path, _results(), records)
    section = json.loads((tmp_path / 'report.json').read_text())['iso230_4_circular_test']
    rows = {r['mode']: r for r in section['rows']}
    assert list(rows) == ['none', 'dob']
    assert section['records_missing'] == ['circle_F1000_pulse']
    for mode, row in rows.items():
        rec = records[f'circle_F1000_{mode}']
        want = iso230_4_circular(rec.get('x', 'position_feedback_m'),
                                 rec.get('y', 'position_feedback_m'), RADIUS_MM * 1e-3)
        assert row['G_um'] == want['G_um']
        assert row['F_max_um'] == want['F_max_um'] and row['F_min_um'] == want['F_min_um']
        assert row['G_um'] == pytest.approx(row['F_max_um'] - row['F_min_um'])
        assert row['sample_count'] == len(rec)
        # The default program: counter-clockwise from -45 degrees.
        assert (row['direction'], row['nominal_diameter_mm'], row['feed_mm_min']) == (
            'CCW', 10.0, 1000.0)
        assert row['start_angle_deg'] == pytest.approx(315.0)
    assert rows['none']['compensation_on'] is False
    assert rows['dob']['compensation'] == 'disturbance observer'
    assert rows['dob']['G_um'] < rows['none']['G_um']   # the observer rounds the glitches off

    md = (tmp_path / 'report.md').read_text()
    assert '## Circular test (ISO 230-4)' in md
    none, n = rows['none'], len(records['circle_F1000_none'])
    assert (f'| 1000 | 10 | CCW | 315.0 | none | off | {none["G_um"]:.2f} | '
            f'{none["F_max_um"]:.2f} | {none["F_min_um"]:.2f} | {n} |') in md
    assert 'Not tested (no record): circle_F1000_pulse.' in md


def test_direction_and_start_come_from_the_record():
    program = circle(RADIUS_MM * 1e-3, mm_min_to_m_s(FEED), ccw=False, start_angle_rad=0.5)
    rec = run_motion(program, MachineConfig(), 'none')
    direction, start = circular_test.direction_and_start(rec)
    assert direction == 'CW'
    assert start == pytest.approx(28.6478897565, abs=1e-6)   # 0.5 rad


def test_no_circles_no_section(tmp_path):
    write_report(tmp_path, {'settings': {}}, {})
    assert 'iso230_4_circular_test' not in json.loads((tmp_path / 'report.json').read_text())
    assert 'Circular test' not in (tmp_path / 'report.md').read_text()
