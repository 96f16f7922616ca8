"""The noise-seed study: the same verdicts as experiments/beyond.py on the same runs."""
import copy
import dataclasses
import math

from cnc_friction.client.machine import CoreMachine, indicators_for
from cnc_friction.core.indicators import INDICATOR_KEYS, reconstructed_monitoring_times_s
from cnc_friction.core.learning.trials import learned_pulse_functions
from cnc_friction.core.runner import MachineConfig
from cnc_friction.core.trajectory import circle, mm_min_to_m_s, paper_s_curve
from cnc_friction.experiments.beyond import cell_checks
from cnc_friction.experiments.noise_seeds import markdown, noise_seed_study, seed_row
from cnc_friction.experiments.paper_results import BEYOND_MODE, PaperResults
from cnc_friction.reliability.harness import SMALL_LEARNING
import pytest

FEEDS, CURVES = (1000.0,), ('S1',)


def _direct(seed, functions):
    """Judge the three cells by hand: none first (its Tm), the floor, the functions."""
    config = MachineConfig()
    config.plant.seed = seed
    machine = CoreMachine(config)
    rows = []
    for program, axes, keys in ((circle(0.025, mm_min_to_m_s(1000.0)), 'xy', INDICATOR_KEYS),
                                (paper_s_curve('S1', axis='x'), 'x', INDICATOR_KEYS[1:])):
        rec, _ = machine.run(program, 'none')
        tm = reconstructed_monitoring_times_s(rec)
        modes = {'none': indicators_for(rec, program, tm),
                 'friction_free': indicators_for(
                     machine.run(program, 'none', friction_free=True)[0], program, tm),
                 BEYOND_MODE: indicators_for(
                     machine.run(program, BEYOND_MODE, functions)[0], program, tm)}
        rows += [cell_checks('c', axis, keys, modes) for axis in axes]
    return rows


def test_a_seed_row_gives_the_verdicts_of_beyond_on_the_same_runs():
    config = MachineConfig()
    config.plant.seed = 3
    learned, stats = CoreMachine(copy.deepcopy(config)).learn(SMALL_LEARNING, mode=BEYOND_MODE)
    own = learned_pulse_functions(learned, BEYOND_MODE)
    # functions learned on the same seed as held ones: both verdicts are the same
    row = seed_row(MachineConfig(), 3, SMALL_LEARNING, own, FEEDS, CURVES)
    assert row['seed'] == 3 and row['trials'] == stats['trials']
    assert row['machine_time_s'] == pytest.approx(stats['machine_time_s'])
    assert row['held'] == row['own']
    direct = _direct(3, own)
    assert row['own']['cell_count'] == len(direct) == 3
    assert row['own']['within_floor_count'] == sum(r['within_floor'] for r in direct)
    assert row['own']['reduced_85_count'] == sum(r['reduced_85'] for r in direct)
    assert row['own']['worst_peak_above_floor_um'] == pytest.approx(
        max(r['peak_above_floor_um'] for r in direct))
    assert 'relearning' not in row['own']
    # the machine's own seed is the demo's row, not run again
    demo = PaperResults(settings={'learning': dataclasses.asdict(SMALL_LEARNING)},
                        learning={BEYOND_MODE: {'functions': learned.to_dict()}})
    study = noise_seed_study(config, demo, seeds=(3,))
    assert study['rows'] == [] and study['demo_seed'] == 3 and markdown(study) == []
    # held functions judged on another seed: the same functions, the other seed's luck; with
    # the friction step, the own functions are relearned as in the demo
    other = seed_row(MachineConfig(), 4, SMALL_LEARNING, own, FEEDS, CURVES, friction_step=1.4)
    assert other['held']['worst_peak_above_floor_um'] == pytest.approx(
        max(r['peak_above_floor_um'] for r in _direct(4, own)))
    rl = other['own']['relearning']
    assert 'relearning' not in other['held']
    assert rl['first_trials'] == other['trials'] and 0 < rl['relearn_trials'] < rl['first_trials']
    assert rl['fraction'] == pytest.approx(rl['relearn_trials'] / rl['first_trials'])
    assert math.isfinite(rl['peak_above_floor_um'])


def test_the_section_states_every_seed():
    verdict = {'within_floor_count': 9, 'reduced_85_count': 10, 'cell_count': 12,
               'worst_peak_above_floor_um': 2.46, 'worst_cell': 'F500 x'}
    study = {'mode': 'feedforward', 'demo_seed': 1,
             'demo': {'within_floor_count': 12, 'reduced_85_count': 10,
                      'worst_peak_above_floor_um': 0.99,
                      'relearning': {'relearn_trials': 46, 'fraction': 46 / 174,
                                     'peak_above_floor_um': 0.69}},
             'rows': [{'seed': 2, 'trials': 162, 'machine_time_s': 138.5,
                       'own': dict(verdict, relearning={'relearn_trials': 49,
                                                        'fraction': 49 / 162,
                                                        'peak_above_floor_um': 1.43}),
                       'held': dict(verdict, within_floor_count=10,
                                    worst_peak_above_floor_um=1.13, worst_cell='F3000 y')}]}
    text = '\n'.join(markdown(study))
    assert '| 1 (demo) | - | 12 | 0.99 | 10 | 46 (26 %), 0.69 |' in text
    assert ('| 2 | 162 / 138.5 | 10 / 9 | 1.13 (F3000 y) / 2.46 (F500 x) | 10 / 10 | '
            '49 (30 %), 1.43 |') in text
    assert 'Every cell within the floor + 1 um on 1 of 2 seeds' in text
    assert markdown({}) == [] and markdown({'rows': []}) == []
