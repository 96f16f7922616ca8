"""The drift study's pieces (experiments/drift.py) and the plant's per-direction friction."""
import dataclasses

from cnc_friction.client.machine import CoreMachine
from cnc_friction.core.friction import LuGreParams, model_friction_along_N
from cnc_friction.core.learning import LearningSettings, MonitoringSettings, OnlineMonitor
from cnc_friction.core.plant import AxisPlantParams
from cnc_friction.core.runner import MachineConfig
from cnc_friction.experiments import drift
import pytest


def test_drifts_set_the_plant_parameters_they_name():
    nominal = drift.nominal_values(MachineConfig())
    step, ramp, axis, direction = (drift.DRIFTS[3], drift.DRIFTS[6], drift.DRIFTS[7],
                                   drift.DRIFTS[8])
    assert step.plant_values(nominal) == {'drift.step_coulomb_scale': 1.2}
    assert axis.plant_values(nominal) == {'x.friction.coulomb_N': 16.5 * 0.7,
                                          'x.friction.static_N': 21.5 * 0.7}
    assert direction.plant_values(nominal) == {'x.friction.negative_direction_scale': 0.7}
    # The warm-up: -30 % linearly over 600 s of machining, then held.
    assert [ramp.at(t) for t in (0.0, 300.0, 600.0, 900.0)] == pytest.approx(
        [1.0, 0.85, 0.7, 0.7])
    assert step.at(123.0) == 1.2
    # Every drift the issue names: steps both ways, a ramp, one axis, one direction.
    assert {d.scale for d in drift.DRIFTS if d.kind == 'step'} == {0.5, 0.7, 0.85, 1.2, 1.4,
                                                                   2.0}


def test_a_core_machine_takes_plant_parameters_and_refuses_bad_ones():
    m = CoreMachine()
    m.set_plant_parameters({'x.friction.negative_direction_scale': 0.5, 'seed': 7})
    assert m.loop.plant.params.x.friction.negative_direction_scale == 0.5
    assert m.loop.plant.params.seed == 7 and m.free_loop.plant.params.seed == 7
    assert m.free_loop.plant.params.friction_free
    with pytest.raises(ValueError, match='unknown parameter'):
        m.set_plant_parameters({'x.friction.bogus': 1.0})
    with pytest.raises(ValueError, match='above the maximum'):
        m.set_plant_parameters({'x.friction.negative_direction_scale': 9.0})
    assert m.loop.plant.params.x.friction.negative_direction_scale == 0.5   # unchanged


def test_per_direction_friction_scales_fc_and_fs_in_the_negative_direction_only():
    # Steady sliding far above the Stribeck velocity: the table's friction is Fc + sigma2 v.
    # The motor side adds its own Coulomb and viscous parts, the same both ways.
    plain = AxisPlantParams()
    half = dataclasses.replace(plain, friction=dataclasses.replace(
        LuGreParams(), negative_direction_scale=0.5))
    v = 0.05
    ts = 1e-3

    def settled(axis, velocity):
        return model_friction_along_N([velocity] * 200, axis, ts)[-1]
    assert settled(half, v) == settled(plain, v)
    fc = plain.friction.coulomb_N
    assert settled(plain, -v) - settled(half, -v) == pytest.approx(-0.5 * fc, rel=1e-6)


def _row(scale, detected, before_15=None, **extra):
    return dict({'scale': scale, 'detected_after_reversals': detected,
                 'reversals_before_15_percent': before_15}, **extra)


def test_detection_verdict_counts_from_where_the_drift_reached_15_percent():
    assert drift.detection_verdict(_row(0.7, {'x': 5, 'y': 4}, {'x': 0, 'y': 0}))
    assert drift.detection_verdict(_row(0.7, {'x': 11, 'y': 11}, {'x': 0, 'y': 0})) is False
    assert drift.detection_verdict(_row(0.7, None)) is False
    # A ramp that reached 15 % after 60 reversals of each axis: 65 is in time, and so is a
    # detection before it got there.
    assert drift.detection_verdict(_row(0.7, {'x': 65, 'y': 66}, {'x': 60, 'y': 60}))
    assert drift.detection_verdict(_row(0.7, {'x': 42, 'y': 41}, None))   # before 15 %
    assert drift.detection_verdict(_row(1.1, {'x': 30, 'y': 30})) is None   # below 15 %


def test_recovery_verdict_is_10_percent_or_0_3_um_with_30_percent_of_the_trials():
    def row(relearned_x, fresh_x, trials):
        peaks = {'y_tracking_error_abs_peak_um': 1.0}
        return {'fresh': dict(peaks, x_tracking_error_abs_peak_um=fresh_x),
                'after_relearning': dict(peaks, x_tracking_error_abs_peak_um=relearned_x),
                'relearning_trials': trials, 'fresh_trials': 100}
    v = drift.recovery_verdict(row(4.4, 4.0, 30))      # 10 % of 4 um = 0.4 um: at the limit
    assert v['recovered'] and v['within_trial_budget']
    assert v['recovery_excess_um'] == pytest.approx(0.0)
    v = drift.recovery_verdict(row(2.3, 2.0, 31))      # 0.3 um floor over 10 % of 2 um
    assert v['recovered'] and not v['within_trial_budget']
    v = drift.recovery_verdict(row(2.5, 2.0, 20))
    assert not v['recovered'] and v['recovery_excess_um'] == pytest.approx(0.2)


class _Scripted:
    """A machine whose circles give the J and peaks a script says (no plant at all)."""

    def __init__(self, values_um):
        self.values = list(values_um)
        self.runs = 0

    def run(self, program, mode='none', functions=None, friction_free=False):
        j, peak = self.values[min(self.runs, len(self.values) - 1)]
        self.runs += 1
        rows = [{'time_s': 1.0 + d, 'direction': d, 'reverse_acceleration_m_s2': 0.011,
                 'J_um': j, 'tracking_error_abs_peak_um': peak} for d in (+1, -1)]
        return None, {'x_per_reversal': rows, 'y_per_reversal': rows}


def test_false_alarms_are_counted_per_reversal_and_the_monitor_goes_on(monkeypatch):
    # 3 reference circles at 1 / 2 um, then a bad circle every fourth: never a majority of
    # 5 in one stream; then three more bad circles: the first stream to reach 3 of its last 5
    # (x-, the first reversal of the second of them) is one alarm, after which the monitor
    # forgets every stream's last reversals and none reaches a majority again.
    script = [(1.0, 2.0)] * 3 + [(1.0, 2.0), (1.0, 2.0), (1.0, 2.0), (3.0, 9.0)] * 2 \
        + [(3.0, 9.0)] * 3 + [(1.0, 2.0)] * 4
    machine = _Scripted([(1.0, 2.0)] + script)   # the first run is the uncompensated one
    monkeypatch.setattr(drift, 'indicators_for', lambda rec, program, tm: rec)
    monkeypatch.setattr(drift, 'reconstructed_monitoring_times_s', lambda rec: 0.2)
    machine.run = _wrap(machine.run)
    machine.set_plant_parameters = lambda values: None
    monkeypatch.setattr(drift, 'learned_pulse_functions', lambda learned, mode: None)
    out = drift.false_alarm_study(machine, LearningSettings(), None, 'pulse',
                                  reversals=4 * len(script), cells=((0.025, 1000.0),))
    assert out['reversals'] == 4 * len(script) and out['circles'] == len(script)
    assert out['false_alarms'] == 1
    assert [r.split(':')[0] for r in out['reasons']] == ['x-']


def _wrap(run):
    def wrapped(program, mode='none', functions=None, friction_free=False):
        _, ind = run(program, mode, functions, friction_free)
        return ind, None
    return wrapped


def test_the_monitor_in_the_study_is_the_supervisors():
    # One class decides in both places (the graph's supervisor and the study).
    monitor = OnlineMonitor(2e-6, MonitoringSettings())
    assert type(monitor).__module__ == 'cnc_friction.core.learning.monitor'
    assert drift.OnlineMonitor is OnlineMonitor


def test_markdown_gives_one_row_per_drift_and_the_counts():
    row = {'mode': 'pulse', 'drift': 'step x0.7', 'scale': 0.7, 'kind': 'step',
           'detected_after_reversals': {'x': 5, 'y': 4}, 'detected_in_time': True,
           'relearning_trials': 50, 'relearning_machine_time_s': 40.0,
           'relearning_trial_fraction': 0.3, 'recovered': False, 'recovery_excess_um': 0.25,
           'within_trial_budget': True}
    peaks = {'x_tracking_error_abs_peak_um': 2.6, 'y_tracking_error_abs_peak_um': 3.3}
    for key in ('before', 'after_drift', 'after_relearning', 'fresh'):
        row[key] = peaks
    study = {'goals': {'detection_limit_reversals': 10, 'recovery_fraction': 0.1,
                       'recovery_floor_um': 0.3, 'relearning_trial_fraction': 0.3},
             'monitoring': dataclasses.asdict(MonitoringSettings()), 'required_J_um': 2.0,
             'monitored_circle': {'radius_mm': 25.0, 'feed_mm_min': 1000.0},
             'drifts': [row], 'machine': 'graph',
             'false_alarms': [{'mode': 'pulse', 'false_alarms': 0, 'reversals': 1000,
                               'circles': 250, 'false_alarms_per_cell': {'a': 0, 'b': 0}}]}
    md = '\n'.join(drift.markdown(study))
    assert '| pulse | step x0.7 | 5 / 4 | yes | 2.60 / 3.30 |' in md
    assert 'no (+0.25 um)' in md and '50 (30 %)' in md
    assert 'Detected in time: 1 of 1' in md
    assert 'False alarms, pulse: 0 of 1000' in md
    assert drift.markdown({}) == []


def test_the_demo_runs_the_drift_study_beside_it_in_another_domain(tmp_path, monkeypatch):
    # The child's command line and environment, and its result read back; the child itself
    # is a stand-in that writes what cnc-friction drift would.
    import argparse
    import subprocess
    import sys

    from cnc_friction.cli import demo
    seen = {}
    real_popen = subprocess.Popen

    def popen(command, env, **kwargs):
        seen['command'], seen['domain'] = command, env['ROS_DOMAIN_ID']
        out = command[command.index('--out') + 1]
        code = ('import json, os, sys; json.dump({"drifts": [], "false_alarms": []}, '
                f'open(os.path.join({out!r}, "drift_study.json"), "w"))')
        return real_popen([sys.executable, '-c', code], env=env, **kwargs)
    monkeypatch.setattr(subprocess, 'Popen', popen)
    monkeypatch.setenv('ROS_DOMAIN_ID', '7')
    args = argparse.Namespace(out=str(tmp_path), machine='core', set=['plant.seed=3'],
                              machine_file=None)
    study = demo.DriftStudyProcess(args).result(quiet=True)
    assert seen['domain'] == '8'
    assert seen['command'][1:] == ['-m', 'cnc_friction.cli.main', 'drift', '--machine', 'core',
                                   '--out', str(tmp_path / 'drift'), '--quiet',
                                   '--set', 'plant.seed=3']
    assert study['drifts'] == [] and 'ran_in_parallel' in study
