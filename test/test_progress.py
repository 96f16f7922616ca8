"""Progress through tqdm: a live bar on a terminal, one line per stage otherwise."""
import io

from cnc_friction.cli.demo import ProgressBar
from cnc_friction.cli.learn_cmd import _progress_sink
from cnc_friction.cli.progress import PERCENT, StageProgress


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_one_line_per_stage_off_a_terminal():
    out = io.StringIO()
    p = StageProgress(stream=out)
    p.update(10, 20, 'circle_F1000 pulse', elapsed_s=5.3)
    p.update(10, 20, 'circle_F1000 pulse', elapsed_s=6.0)   # the same stage: no new line
    p.update(20, 20, 'report', elapsed_s=65.0)
    p.close()
    assert out.getvalue() == ('[###############...............] 10/20 00:05  circle_F1000 pulse\n'
                              '[##############################] 20/20 01:05  report\n')


def test_learning_state_lines_off_a_terminal():
    out = io.StringIO()
    show = _progress_sink(StageProgress(stream=out, bar_format=PERCENT))
    for frac, stage, a, n in ((0.0, 'interval_measurement', 0.002, 0),
                              (0.02, 'interval_measurement', 0.01, 1),
                              (0.42, 'coarse_learning_stage', 0.04, 60)):
        show({'fraction_done': frac, 'stage': stage, 'reverse_acceleration_m_s2': a,
              'trial_count': n})
    lines = out.getvalue().splitlines()
    assert len(lines) == 2
    assert lines[0].startswith('[..............................]   0 % ')
    assert lines[0].endswith('  interval_measurement a = 2 mm/s^2  trial 0')
    assert lines[1].startswith('[############..................]  42 % ')
    assert lines[1].endswith('  coarse_learning_stage a = 40 mm/s^2  trial 60')


def test_live_bar_on_a_terminal():
    out = Terminal()
    p = StageProgress(stream=out)
    for done in range(1, 5):
        p.update(done, 4, f'stage {done}')
    p.close()
    text = out.getvalue()
    assert '\r' in text and text.endswith('\n')
    last = text.rstrip('\n').split('\r')[-1]
    assert last.startswith('[##############################] 4/4 ')
    assert last.rstrip().endswith('stage 4')


def test_quiet_prints_nothing_and_demo_skips_trial_lines(capsys):
    p = StageProgress(quiet=True, stream=Terminal())
    p.update(1, 2, 'x')
    assert p.stream.getvalue() == ''
    bar = ProgressBar(quiet=False)   # stderr is captured: not a terminal
    bar(1, 3, 'learning: trial 5', 1.0)
    bar(2, 3, 'circle_F500 none', 2.0)
    bar.close()
    assert capsys.readouterr().err == ('[####################..........] 2/3 00:02  '
                                       'circle_F500 none\n')
