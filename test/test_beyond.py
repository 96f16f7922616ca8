"""The beyond-the-paper verdicts (experiments/beyond.py) on hand-made results."""
from cnc_friction.experiments.beyond import beyond_summary, cell_checks, markdown
from cnc_friction.experiments.paper_results import CircleRuns, PaperResults, SCurveRuns
import pytest

KEYS = ('contour_error_peak_um', 'tracking_error_abs_peak_um', 'tracking_error_rms_um',
        'tracking_error_abs_mean_um')


def _modes(**per_mode):
    return {mode: {f'x_{k}': v for k, v in zip(KEYS, values)}
            | {f'y_{k}': v for k, v in zip(KEYS, values)}
            for mode, values in per_mode.items()}


def test_a_cell_within_the_floor_reduced_and_better():
    modes = _modes(none=(10.0, 10.0, 5.0, 4.0), friction_free=(0.8, 0.8, 0.3, 0.25),
                   feedforward=(1.3, 1.4, 0.6, 0.5), pulse=(3.0, 3.0, 1.2, 1.0),
                   dob=(6.0, 6.0, 3.0, 2.5), dob_paper=(8.0, 8.0, 4.0, 3.0),
                   friction_model_bound=(1.9, 2.0, 0.7, 0.6))
    row = cell_checks('F1000', 'x', KEYS, modes)
    assert row['peak_above_floor_um'] == pytest.approx(0.6)       # 1.4 - 0.8, the larger
    assert row['bound_peak_above_floor_um'] == pytest.approx(1.2)
    assert row['min_reduction'] == pytest.approx(0.86)            # 1 - 1.4 / 10
    assert row['within_floor'] and row['reduced_85']
    assert row['better_than'] == {'pulse': True, 'dob': True, 'dob_paper': True}


def test_the_verdicts_say_no_where_they_must():
    modes = _modes(none=(10.0, 10.0, 5.0, 4.0), friction_free=(0.8, 0.8, 0.3, 0.25),
                   feedforward=(1.9, 1.0, 0.6, 0.5), pulse=(3.0, 0.9, 1.2, 1.0))
    row = cell_checks('F500', 'y', KEYS, modes)
    assert row['peak_above_floor_um'] == pytest.approx(1.1)
    assert not row['within_floor']
    assert row['min_reduction'] == pytest.approx(0.81) and not row['reduced_85']
    assert row['better_than'] == {'pulse': False}   # its abs peak is below the feed-forward's


def test_summary_counts_and_renders():
    good = _modes(none=(10.0, 10.0, 5.0, 4.0), friction_free=(0.8, 0.8, 0.3, 0.25),
                  feedforward=(1.0, 1.0, 0.4, 0.3), pulse=(3.0, 3.0, 1.2, 1.0))
    results = PaperResults(circle=[CircleRuns.of(0.025, 1000.0, good)],
                           s_curve=[SCurveRuns.of('S1', good)])
    s = beyond_summary(results)
    assert s['cell_count'] == 3 and s['within_floor_count'] == 3
    assert s['reduced_85_count'] == 3 and s['better_than_count']['pulse'] == 3
    assert s['floor_reduced_85_count'] == 3
    text = '\n'.join(markdown(s))
    assert 'Beyond the paper' in text and '| F1000 | x |' in text and '| S1 | x |' in text


def test_the_floor_s_own_reduction_and_what_85_percent_allows():
    # none 8 um, floor 1.1 um: removing the friction reduces the peak by 86 %; 85 % asks
    # the peak <= 1.2 um, i.e. within 0.1 um of the floor.
    modes = _modes(none=(8.0, 8.0, 4.0, 3.0), friction_free=(1.1, 1.1, 0.4, 0.3),
                   feedforward=(2.0, 2.0, 0.8, 0.7))
    row = cell_checks('F500', 'y', KEYS, modes)
    assert row['floor_min_reduction'] == pytest.approx(1.0 - 1.1 / 8.0)   # 0.8625, the peaks
    assert row['reduction_allows_above_floor_um'] == pytest.approx(0.15 * 8.0 - 1.1)
    s = beyond_summary(PaperResults(circle=[CircleRuns.of(0.025, 500.0, modes)]))
    why = s['cells'][0]['why']
    assert '85 % asks the peaks within 0.10 um of the floor' in why
    assert 'reduces them by 86 %' in why
    assert '| 75 % / 86 % |' in '\n'.join(markdown(s))     # 1 - 2 / 8 against 1 - 1.1 / 8
