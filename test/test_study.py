"""The fleet robustness study (experiments/study.py, ``cnc-friction study``)."""
import json
import os

from cnc_friction.cli.main import main
from cnc_friction.core import params
from cnc_friction.core.runner import MachineConfig
from cnc_friction.experiments import executor as ex
from cnc_friction.experiments import study as st
import pytest

# The cheapest learning that still learns (a handful of trials per reverse acceleration).
CHEAP = {'n1': 1, 'n2': 1, 'n3': 1, 'coarse_iterations': 2, 'fine_iterations': 1,
         'amplitude_increment_m_s': 0.001, 'duration_increment_s': 0.012,
         'monitoring_time_s': 0.1, 'learning_approach_s': 0.15}
VARY = ['plant.x.friction.coulomb_N=x0.5:x2', 'plant.seed=1:1000']
TINY = ['study', '--samples', '2', '--seed', '7', '--modes', 'feedforward',
        '--feeds-mm-min', '1000', '--curves', 'S1', '--processes', '1', '-q',
        *[a for v in VARY for a in ('--vary', v)],
        *[a for k, v in CHEAP.items() for a in ('--learning', f'{k}={v}')]]


def test_draws_are_seeded_and_within_their_ranges():
    base = MachineConfig()
    varies = [st.parse_vary(v, base) for v in VARY]
    a = st.draw_machines(base, varies, 50, seed=3)
    assert a == st.draw_machines(base, varies, 50, seed=3) != st.draw_machines(base, varies, 50, 4)
    c0 = base.plant.x.friction.coulomb_N
    for m in a:
        assert 0.5 * c0 <= m['changes']['plant.x.friction.coulomb_N'] <= 2.0 * c0
        seed = m['changes']['plant.seed']
        assert isinstance(seed, int) and 1 <= seed <= 1000
        params.replace(base, m['changes'])   # every drawn machine is a valid one


@pytest.mark.parametrize('spec, reason', [
    ('plant.x.friction.coulomb=x0.5:x2', 'unknown parameter'),
    ('plant.seed=5:4', 'empty range'),
    ('plant.seed=1.2:1.8', 'empty range'),   # no integer inside
    ('plant.x.friction.coulomb_N=x2:x0.5', 'empty range'),
    ('plant.seed=-5:3', 'below the minimum'),
    ('plant.seed=x1:3', 'both ends'),
    ('plant.seed', 'NAME=LOW:HIGH'),
    ('compensation.mode=1:2', 'not a number'),
])
def test_bad_ranges_are_refused(spec, reason):
    with pytest.raises(ValueError, match=reason):
        st.parse_vary(spec, MachineConfig())


def test_refusals_before_any_work(tmp_path, monkeypatch):
    out = tmp_path / 'study'
    base = ['study', '-q', '--out', str(out), '--vary', VARY[0]]
    assert main(['study', '-q', '--out', str(out), '--vary', 'plant.nope=1:2']) == 2
    assert main(['study', '-q', '--out', str(out), '--vary', 'plant.seed=9:3']) == 2
    assert main(base + ['--modes', 'dob']) == 2
    assert main(base + ['--samples', '0']) == 2
    files = {'good.json': {'plant.x.friction.coulomb_N': 40.0, 'plant.seed': 7},
             'unknown.json': {'plant.nope': 1}, 'list.json': [1, 2],
             'range.json': {'plant.seed': -1}}
    for name, content in files.items():
        (tmp_path / name).write_text(json.dumps(content))
    for name in ('unknown.json', 'list.json', 'range.json'):
        assert main(['study', '-q', '--out', str(out), '--machines', str(tmp_path / name)]) == 2
    assert main(base + ['--machines', str(tmp_path / 'good.json')]) == 2   # both: refused
    assert st.machine_files([str(tmp_path / 'good.json')], MachineConfig()) == [
        {'name': 'good', 'changes': files['good.json']}]
    monkeypatch.setattr(ex, 'CONNECT_TIMEOUT_S', 1.0)
    assert main(base + ['--scheduler', 'tcp://127.0.0.1:9']) == 1
    assert not out.exists()


def test_tiny_study_keeps_each_machine_resumes_and_reports(tmp_path, monkeypatch):
    out = str(tmp_path / 'study')
    real = st.machine_row
    ran = []

    def second_fails(job):
        ran.append(job[0])
        if job[0] == 1:
            raise RuntimeError('learning diverged (test)')
        return real(job)

    monkeypatch.setattr(st, 'machine_row', second_fails)
    assert main(TINY + ['--out', out]) == 1   # a failed machine: reported, the rest goes on
    failed = json.load(open(os.path.join(out, 'machines', '0001.failed.json')))
    assert failed['failed'] == 'RuntimeError: learning diverged (test)'
    first = open(os.path.join(out, 'machines', '0000.json')).read()
    assert 'learning diverged (test)' in open(os.path.join(out, 'study.md')).read()

    def recorded(job):
        ran.append(job[0])
        return real(job)

    monkeypatch.setattr(st, 'machine_row', recorded)
    assert main(TINY + ['--out', out]) == 0
    assert ran == [0, 1, 1]   # the restart ran only the machine not done
    assert open(os.path.join(out, 'machines', '0000.json')).read() == first
    assert not os.path.exists(os.path.join(out, 'machines', '0001.failed.json'))

    results = json.load(open(os.path.join(out, 'study_results.json')))
    base = MachineConfig()
    drawn = st.draw_machines(base, [st.parse_vary(v, base) for v in VARY], 2, 7)
    assert [r['changes'] for r in results['rows']] == [m['changes'] for m in drawn]
    for r in results['rows']:
        ff = r['modes']['feedforward']
        assert [c['cell'] for c in ff['cells']] == ['F1000 x', 'F1000 y', 'S1 x']
        assert ff['within_floor_count'] == sum(c['within_floor'] for c in ff['cells'])
        assert ff['goals']['within_floor'] == (ff['within_floor_count'] == 3)
        assert ff['worst_peak_above_floor_um'] == max(c['peak_above_floor_um']
                                                      for c in ff['cells'])
        assert ff['trials'] > 0 and set(r['calibration']['none_x_contour_error_peak_um']) == {
            '1000'}
    summ = results['summary']
    assert summ['judged_count'] == 2 and summ['failed'] == []
    assert summ['calibration_within_table3_band_count'] == sum(
        r['calibration']['within_table3_band'] for r in results['rows'])
    cell = summ['modes']['feedforward']['cells']['F1000 x']
    peaks = sorted(r['modes']['feedforward']['cells'][0]['peak_above_floor_um']
                   for r in results['rows'])
    assert (cell['peak_above_floor_um']['min'], cell['peak_above_floor_um']['max']) == (
        peaks[0], peaks[1])
    failing = summ['modes']['feedforward']['goals']['within_floor']['failing']
    assert failing == [r['name'] for r in results['rows']
                       if not r['modes']['feedforward']['goals']['within_floor']]
    for fig in ('study_box.png', 'study_scatter.png'):
        assert os.path.getsize(os.path.join(out, fig)) > 0
    # Another plan in the same directory is refused, nothing changed.
    assert main(TINY + ['--seed', '8', '--out', out]) == 2
