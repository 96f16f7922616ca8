"""Learning progress, one dataclass from the learner to the CLI (core LearningProgress)."""
import dataclasses
import io
import math

from cnc_friction.cli.learn_cmd import _progress_bar, _progress_sink
from cnc_friction.cli.progress import PERCENT, StageProgress
from cnc_friction.core.learning import channel_key, LearningProgress
from cnc_friction.core.learning.progress import KEYS
from cnc_friction.nodes.host.supervisor_state import NAMES, SupervisorFields
import pytest

P = LearningProgress(stage='coarse_learning_stage', reverse_acceleration_m_s2=0.04,
                     trial_count=61, machine_time_s=123.25,
                     best_J_m={('x', 1): 1.3e-6, ('x', -1): math.nan, 'y': 2.5e-6},
                     fraction_done=0.42, notes=tuple(f'note {i}' for i in range(7)),
                     expected_trials=145, reset_trials=2)


def old_progress_fields(progress, stage, expected_trials, reset_trials) -> dict:
    """Return the state's fields as learning_run._progress_fields wrote them (9be1bac)."""
    a = progress.reverse_acceleration_m_s2

    def um(v):
        return None if v is None or not math.isfinite(v) else v * 1e6
    return {'stage': stage, 'reverse_acceleration_m_s2': a if math.isfinite(a) else None,
            'trial_count': progress.trial_count, 'expected_trials': int(expected_trials),
            'fraction_done': progress.fraction_done,
            'best_J_um': {channel_key(ch): um(v) for ch, v in progress.best_J_m.items()},
            'machine_time_s': progress.machine_time_s, 'reset_trials': reset_trials,
            'notes': list(progress.notes[-5:])}


def test_to_dict_is_the_supervisors_old_fields_in_order():
    supervisor = dataclasses.replace(P, notes=P.notes[-5:])   # the supervisor keeps five
    assert list(supervisor.to_dict().items()) == list(
        old_progress_fields(P, P.stage, 145, 2).items())
    finished = dataclasses.replace(P, reverse_acceleration_m_s2=math.nan, stage='finished')
    assert finished.to_dict()['reverse_acceleration_m_s2'] is None
    assert tuple(P.to_dict()) == KEYS


def test_before_any_learning_it_is_the_initial_state_and_its_fields_are_the_states():
    initial = SupervisorFields.initial(2e-6).to_dict()
    assert LearningProgress().to_dict() == {k: initial[k] for k in KEYS if k in initial}
    assert 'reset_trials' not in LearningProgress().to_dict()   # not told: not written
    assert set(KEYS) <= set(NAMES)
    p = LearningProgress.from_dict(initial)                     # the whole state, or less
    assert math.isnan(p.fraction_done) and math.isnan(p.reverse_acceleration_m_s2)
    assert (p.stage, p.trial_count, p.expected_trials, p.reset_trials) == ('', 0, None, None)
    assert LearningProgress.from_dict({}).to_dict() == LearningProgress().to_dict()


def test_from_dict_reads_back_what_to_dict_wrote():
    back = LearningProgress.from_dict(P.to_dict())
    assert dataclasses.replace(back, best_J_m={}) == dataclasses.replace(P, best_J_m={})
    assert set(back.best_J_m) == set(P.best_J_m)
    for ch, v in P.best_J_m.items():
        assert back.best_J_m[ch] == pytest.approx(v, rel=1e-15, nan_ok=True)


def test_the_cli_prints_the_core_and_the_graph_learning_alike():
    core, graph = io.StringIO(), io.StringIO()
    show_core = _progress_bar(StageProgress(stream=core, bar_format=PERCENT))
    show_graph = _progress_sink(StageProgress(stream=graph, bar_format=PERCENT))
    show_core(P)
    show_graph(P.to_dict())
    assert core.getvalue().split('  ', 1)[1] == graph.getvalue().split('  ', 1)[1]
    assert core.getvalue().rstrip().endswith('coarse_learning_stage a = 40 mm/s^2  trial 61')
