"""
The main job end to end on its quick variant: the report's files, keys and figures.

It runs on the core machine (`--machine core`); that the node graph gives the same numbers
as the core is tested motion by motion (test_graph.py) and for learning
(test_graph_learning.py).
"""
import json

from cnc_friction.cli.main import main
import matplotlib.image as mpimg
import numpy as np

INDICATORS = ['x_contour_error_peak_um', 'x_tracking_error_abs_peak_um',
              'x_tracking_error_rms_um', 'x_tracking_error_abs_mean_um',
              'y_contour_error_peak_um', 'y_tracking_error_abs_peak_um',
              'y_tracking_error_rms_um', 'y_tracking_error_abs_mean_um', 'J_x_um', 'J_y_um']
# --quick runs every mode but the slow-fall pulse and the feed-forward with the observer (a
# learning each), and the friction-model reference beside the feed-forward.
MODES = ['none', 'dob_paper', 'dob', 'pulse', 'position_pulse', 'feedforward', 'friction_free',
         'friction_model_bound']


def test_demo_quick_report_end_to_end(tmp_path, capfd):
    out = tmp_path / 'out'
    assert main(['demo', '--quick', '--machine', 'core', '--out', str(out)]) == 0
    printed = capfd.readouterr()
    assert 'paper WTFC' in printed.out and 'red. %' in printed.out
    assert '[' in printed.err and 'circle_F1000 pulse' in printed.err   # progress
    report = json.loads((out / 'report.json').read_text())
    for entry in report['circle'] + report['s_curve']:
        assert set(entry['modes']) == set(MODES)
        for mode in MODES:
            for key in INDICATORS:
                assert key in entry['modes'][mode]
    assert [c['feed_mm_min'] for c in report['circle']] == [1000.0, 3000.0]
    for key in ('learner', 'trials', 'machine_time_s', 'wall_time_s'):
        assert key in report['learning']
    tv = report['time_varying']
    for key in ('before', 'after_step', 'after_relearning', 'relearn_trials'):
        assert key in tv
    # The learned pulse must beat no compensation clearly, in every cell of the quick run,
    # and the learned feed-forward the pulse.
    for c in report['circle']:
        for k in INDICATORS[:8]:
            assert c['modes']['pulse'][k] < 0.5 * c['modes']['none'][k]
            assert c['modes']['feedforward'][k] < c['modes']['pulse'][k]
    beyond = report['beyond']
    assert beyond['mode'] == 'feedforward' and beyond['cell_count'] == 5
    assert 'Beyond the paper' in (out / 'report.md').read_text()
    md = (out / 'report.md').read_text()
    assert 'Table 3' in md
    pngs = sorted(out.glob('*.png'))
    assert len(pngs) >= 6
    for p in pngs:
        assert p.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
        img = mpimg.imread(str(p))
        assert img.shape[0] > 200 and float(np.var(img[..., :3])) > 1e-3
