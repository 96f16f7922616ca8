"""The paper experiments' typed results (experiments/paper_results.py) and their one serialiser."""
from cnc_friction.experiments.paper_results import (BEYOND_MODE, CircleRuns, DECAYING_MODE,
                                                    PaperResults, SCurveRuns, SHAPED_MODE,
                                                    TimeVarying)
import pytest

# The sections paper.py, the demo and the report wrote into report.json before the results
# were typed (a full run; a quick one leaves out controls and the pulse options' summaries,
# and the demo adds its studies only on a full run).
OLD_KEYS = {'settings', 'versions', 'reconstructions', 'flow', 'learning', 'circle', 's_curve',
            'off_grid_circle', 'controls', 'time_varying', 'time_varying_feedforward',
            'beyond', 'beyond_shaped_pulse', 'beyond_decaying_pulse', 'dob_bandwidth_sweep',
            'noise_seeds', 'drift_study', 'iso230_4_circular_test'}
CIRCLE_KEYS = {'radius_mm', 'feed_mm_min', 'reverse_acceleration_mm_s2', 'modes'}
S_CURVE_KEYS = {'name', 'axis', 'acceleration_mm_s2', 'velocity_mm_s', 'distance_mm', 'modes'}
TIME_VARYING_KEYS = {'before', 'after_step', 'after_step_none', 'after_relearning', 'mode',
                     'relearn_trials', 'first_trials', 'relearn_machine_time_s',
                     'relearn_wall_time_s', 'detected_after_reversals', 'step',
                     'functions_after_relearning', 'j_trace'}


def _modes():
    return {'none': {'x_contour_error_peak_um': 13.0, 'J_x_um': 4.0},
            'pulse': {'x_contour_error_peak_um': 2.0, 'J_x_um': None}}


def _time_varying(mode):
    return TimeVarying(
        before={'J_x_um': 1.0}, after_step={'J_x_um': 3.0}, after_step_none={'J_x_um': 9.0},
        after_relearning={'J_x_um': 1.1}, mode=mode, relearn_trials=12, first_trials=57,
        relearn_machine_time_s=30.5, relearn_wall_time_s=9.0, detected_after_reversals=None,
        step={'step_coulomb_scale': 1.4}, functions_after_relearning={'channels': {}},
        j_trace=[{'index': 0, 'J_x_um': 1.0, 'J_y_um': None, 'event': 'friction step'}])


def _full() -> PaperResults:
    return PaperResults(
        settings={'quick': False, 'learning': {'learner': 'efficient'}}, versions={'x': '1'},
        reconstructions=['a', 'b'],
        flow={'J_before_um': 4.2, 'J_r_um': 2.0, 'learning_necessary': True},
        learning={'trials': 57, BEYOND_MODE: {'trials': 40}},
        circle=[CircleRuns.of(0.025, f, _modes()) for f in (500.0, 1000.0)],
        s_curve=[SCurveRuns.of('S2', _modes())],
        off_grid_circle=[CircleRuns.of(0.010, 1500.0, _modes())],
        controls={'summary': {}}, time_varying=_time_varying('pulse'),
        time_varying_of={BEYOND_MODE: _time_varying(BEYOND_MODE)},
        beyond={m: {'mode': m, 'cells': []} for m in (BEYOND_MODE, SHAPED_MODE, DECAYING_MODE)},
        dob_bandwidth_sweep={'g_rad_s': [1.0]}, noise_seeds={'rows': []},
        drift_study={'drifts': []}, iso230_4_circular_test={'rows': []})


def test_round_trip():
    x = _full()
    assert PaperResults.from_dict(x.to_dict()) == x
    assert PaperResults.from_dict(PaperResults().to_dict()) == PaperResults()


def test_to_dict_has_exactly_the_old_keys():
    d = _full().to_dict()
    assert set(d) == OLD_KEYS
    assert all(set(c) == CIRCLE_KEYS for c in d['circle'] + d['off_grid_circle'])
    assert set(d['s_curve'][0]) == S_CURVE_KEYS
    assert d['beyond']['mode'] == BEYOND_MODE and d['beyond_shaped_pulse']['mode'] == SHAPED_MODE
    assert d['time_varying_feedforward']['mode'] == BEYOND_MODE
    assert set(d['time_varying']) == set(d['time_varying_feedforward']) == TIME_VARYING_KEYS
    assert d['time_varying']['detected_after_reversals'] is None   # kept: not detected
    # the values as paper.py wrote them
    assert d['circle'][1] == {'radius_mm': 25.0, 'feed_mm_min': 1000.0,
                              'reverse_acceleration_mm_s2': (1000.0 / 60.0) ** 2 / 25.0,
                              'modes': _modes()}
    assert d['s_curve'][0] == {'name': 'S2', 'axis': 'x', 'acceleration_mm_s2': 20.0,
                               'velocity_mm_s': 20.0, 'distance_mm': 30.0, 'modes': _modes()}
    assert d['off_grid_circle'][0]['radius_mm'] == 10.0


def test_a_quick_run_keeps_what_it_has_and_nothing_else():
    # A quick run has no off-grid circles (an empty list, kept) and no controls (left out).
    quick = PaperResults(settings={'quick': True}, circle=[CircleRuns.of(0.025, 1000.0, {})],
                         off_grid_circle=[])
    assert quick.to_dict() == {'settings': {'quick': True}, 'off_grid_circle': [],
                               'circle': [{'radius_mm': 25.0, 'feed_mm_min': 1000.0,
                                           'reverse_acceleration_mm_s2':
                                               (1000.0 / 60.0) ** 2 / 25.0, 'modes': {}}]}
    assert PaperResults().to_dict() == {}


def test_from_dict_reads_report_json_and_refuses_strangers():
    d = _full().to_dict()
    # report.json's own additions are the report's, made anew each time
    assert PaperResults.from_dict({**d, 'comparisons': {}, 'report_files': []}) == _full()
    with pytest.raises(KeyError, match='circles'):
        PaperResults.from_dict({'circles': []})
    with pytest.raises(TypeError):
        PaperResults.from_dict({'circle': [{'feed_mm_min': 500.0, 'modes': {}}]})
