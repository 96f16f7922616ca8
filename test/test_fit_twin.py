"""Learned on the twin (experiments/fit_twin.py, fit --learn/--functions, learn --machine core)."""
import dataclasses
import json
import os

from cnc_friction.cli.main import main
from cnc_friction.core import machine_file, params
from cnc_friction.core.learning import LearningSettings
from cnc_friction.core.persistence import load_learned
from cnc_friction.core.runner import MachineConfig
from cnc_friction.core.trace import write_trace
from cnc_friction.experiments import fit, fit_twin, fit_validation
import pytest

# A short learning (one step per interval, few amplitude iterations): these tests check the
# plumbing and the known answers below, not the learning, which test_learning.py checks.
SHORT = {'n1': 1, 'n2': 1, 'n3': 1, 'coarse_iterations': 4, 'fine_iterations': 2}
SHORT_ARGS = sum((['--learning', f'{k}={v}'] for k, v in SHORT.items()), [])


def _trace(path, config=None, feeds=fit.TRACE_FEEDS_MM_MIN):
    program = fit.trace_program(feeds, 2e-3, 1)
    return write_trace(path, fit.emulator_trace(config, program))


def test_stroke_feeds_are_the_trace_program_feeds():
    trace = fit.as_trace(fit.emulator_trace(None, fit.trace_program((500, 1250, 3000), 2e-3, 1)))
    assert fit_twin.stroke_feeds_mm_min([trace]) == [500.0, 1250.0, 3000.0]


def test_the_twin_of_the_default_machine_learns_what_the_default_machine_learns():
    # Known answer: the twin fitted from a trace of the default machine, its pulse learned,
    # applied on the default machine, leaves peaks within 0.5 um (the criterion) of
    # the pulse learned on the default machine itself, at circles no trace or learning ran.
    # (With this short learning's coarse grid both learnings pick the same points: the
    # difference measured is 0.0 um at 1250 and 2250 mm/min.)
    result = fit_validation.run_learning_comparison(
        given=[('default', {})], amplitude_m=2e-3, periods=1, max_iterations=2,
        learning=params.replace(LearningSettings(), SHORT), feeds_mm_min=(1250.0,))
    row = result['machines'][0]
    at = row['pulse_on_true_machine'][0]
    assert at['feed_mm_min'] == 1250.0
    # The compensation works on this machine: well below the uncompensated peak.
    assert at['peak_true_pulse_um'] < 0.5 * at['peak_none_um']
    assert abs(at['difference_um']) <= 0.5 and row['within_0_5_um']
    assert result['summary'] == {'machines': 1, 'within_0_5_um': 1,
                                 'twin_not_worse_by_0_5_um': 1,
                                 'twin_below_idim': int(row['twin_below_idim']),
                                 'peak_within_10_pct': int(row['peak_within_10_pct'])}


def test_fit_learn_reports_the_twin_section_and_functions_files_are_checked(tmp_path,
                                                                            capsys):
    # Two feeds: the circles at low feeds are the long runs.
    trace = _trace(str(tmp_path / 'a.csv'), feeds=(2000.0, 3000.0))
    out = str(tmp_path / 'fit')
    argv = ['fit', trace, '--max-iterations', '1', '--processes', '1', '--json', '-q']
    assert main(argv + ['--out', out, '--learn'] + SHORT_ARGS) == 0
    result = json.loads(capsys.readouterr().out)
    twin = result['learned_on_twin']
    assert twin['feeds_from'] == 'traces' and twin['radius_m'] == 0.025
    assert [r['feed_mm_min'] for r in twin['rows']] == [2000.0, 3000.0]
    for r in twin['rows']:
        assert set(r) == {'feed_mm_min', 'reverse_acceleration_m_s2', 'within_learned_range',
                          'none_um', 'pulse_um', 'feedforward_um'}
        assert r['reverse_acceleration_m_s2'] == pytest.approx(
            (r['feed_mm_min'] / 60e3) ** 2 / 0.025)
        assert r['within_learned_range']
        # Both learned compensations reduce the twin's peak.
        assert r['pulse_um'] < r['none_um'] and r['feedforward_um'] < r['none_um']
    drive = {d['name']: d for d in twin['drive_settings']}
    for name in ('plant.x.encoder_counts_per_rev', 'plant.x.current_loop_bandwidth_hz',
                 'plant.x.command_delay_periods', 'velocity estimate',
                 'controller.sample_period_s'):
        assert name in drive and drive[name]['value'] is not None and drive[name]['why']
    assert drive['plant.x.encoder_counts_per_rev']['value'] == 10000
    assert drive['plant.x.encoder_counts_per_rev']['source'] == 'agrees with the trace'
    assert drive['plant.x.current_loop_bandwidth_hz']['source'] == 'assumed (emulator default)'
    report = open(os.path.join(out, 'fit_report.md')).read()
    assert '## Learned on the twin' in report and 'Drive settings to check' in report
    # The functions files hold the machine they were learned on: the machine file's.
    twin_machine = machine_file.read_updates(os.path.join(out, 'machine.yaml'), MachineConfig())
    for mode in ('pulse', 'feedforward'):
        kept = load_learned(result['outputs'][f'learned_{mode}'])
        assert kept.mode == mode and kept.machine == twin_machine
    # Read back with --functions (the fit gives the same twin): the same predictions.
    out2 = str(tmp_path / 'fit2')
    pulse = os.path.join(out, 'learned_pulse.json')
    assert main(argv + ['--out', out2, '--functions', pulse]) == 0
    again = json.loads(capsys.readouterr().out)['learned_on_twin']
    assert [r['pulse_um'] for r in again['rows']] == [r['pulse_um'] for r in twin['rows']]
    assert again['functions']['pulse']['learned_here'] is False
    # Functions learned on another machine (the default one) are refused, nothing written.
    other = str(tmp_path / 'other.json')
    learned = load_learned(pulse).learned
    fit_twin.save(other, learned, LearningSettings(), MachineConfig(), 'pulse')
    out3 = str(tmp_path / 'fit3')
    assert main(argv + ['--out', out3, '--functions', other]) == 2
    err = capsys.readouterr().err
    assert 'refused, nothing written' in err and 'learned on another machine' in err
    assert 'plant.x.friction.coulomb_N' in err
    assert not os.path.exists(out3)


def test_functions_of_another_axis_or_without_a_machine_are_refused(tmp_path, capsys):
    config = params.replace(MachineConfig(), {'plant.x.friction.coulomb_N': 20.0})
    learned, _ = fit_twin.learn_on(config, 'pulse', params.replace(LearningSettings(), SHORT))
    path = fit_twin.save(str(tmp_path / 'p.json'), learned, LearningSettings(), config, 'pulse')
    kept = load_learned(path)
    assert fit_twin.check_functions(kept, config, 'x') is None
    only_y = dataclasses.replace(kept, learned=dataclasses.replace(learned, channels={
        ch: f for ch, f in learned.channels.items() if fit_twin.channel_axis_direction(ch)[0]
        == 'y'}))
    assert 'not for the fitted axis x' in fit_twin.check_functions(only_y, config, 'x')
    other = params.replace(config, {'plant.x.table_mass_kg': 40.0})
    assert 'plant.x.table_mass_kg 30.0 (this machine 40.0)' in fit_twin.check_functions(
        kept, other, 'x')
    # A file that records no machine (the graph's): judged by its friction state.
    bare = dataclasses.replace(kept, machine=None)
    assert fit_twin.check_functions(bare, other, 'x') is None
    assert 'learned on another friction' in fit_twin.check_functions(bare, MachineConfig(), 'x')
    nothing = dataclasses.replace(kept, machine=None, friction_state={})
    assert 'records neither' in fit_twin.check_functions(nothing, config, 'x')
    # fit refuses, before fitting, a file that is no functions file; nothing written.
    bad = str(tmp_path / 'bad.json')
    open(bad, 'w').write('{"format": "something else"}')
    trace = _trace(str(tmp_path / 'a.csv'), feeds=(2000.0, 3000.0))
    out = str(tmp_path / 'fit')
    for extra, why in ((['--functions', bad], 'not a cnc_friction learned-functions file'),
                       (['--functions', str(tmp_path / 'none.json')], 'no such file'),
                       (['--functions', path, path], 'two files of mode pulse'),
                       (['--learn', '--functions', path], '--learn or --functions'),
                       (['--feeds-mm-min', '1000'], 'go with --learn'),
                       (['--learn', '--feeds-mm-min', '-5'], 'finite and > 0'),
                       (['--learn', '--learning', 'n1=0'], '--learning')):
        assert main(['fit', trace, '--out', out, '-q'] + extra) == 2, extra
        assert why in capsys.readouterr().err
        assert not os.path.exists(out)


def test_learn_on_the_core_runner_writes_the_machine_files_functions(tmp_path, capsys):
    config = params.replace(MachineConfig(), {'plant.x.friction.coulomb_N': 20.0,
                                              'plant.x.table_mass_kg': 35.0})
    yaml_path = machine_file.write(str(tmp_path / 'm.yaml'), config, MachineConfig())
    out = str(tmp_path / 'learned')
    sets = sum((['--set', f'{k}={v}'] for k, v in SHORT.items()), [])
    assert main(['learn', '--machine', 'core', '--machine-file', yaml_path, '--mode',
                 'feedforward', '--out', out, '--json'] + sets) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary['mode'] == 'feedforward' and summary['trials'] > 0
    kept = load_learned(os.path.join(out, 'learned_feedforward.json'))
    assert kept.mode == 'feedforward'
    assert kept.machine == {'plant.x.friction.coulomb_N': 20.0, 'plant.x.table_mass_kg': 35.0}
    assert kept.friction_state['x.friction.coulomb_N'] == 20.0
    # The same functions as learning in-process on that machine (deterministic).
    learned, _ = fit_twin.learn_on(config, 'feedforward',
                                   params.replace(LearningSettings(), SHORT))
    assert kept.learned.to_dict() == json.loads(json.dumps(learned.to_dict()))
    # A bad learning setting is refused before learning; nothing written.
    out2 = str(tmp_path / 'learned2')
    assert main(['learn', '--machine', 'core', '--machine-file', yaml_path, '--out', out2,
                 '--set', 'n1=0']) == 2
    assert 'n1' in capsys.readouterr().err and not os.path.exists(out2)
