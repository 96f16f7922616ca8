"""Learned functions survive on disk and a damaged file is refused."""
import os

from cnc_friction.core.duration_function import DurationFunction
from cnc_friction.core.grnn import GRNN
from cnc_friction.core.learning import LearningSettings
from cnc_friction.core.learning.types import ChannelFunctions, LearnedFunctions
from cnc_friction.core.persistence import (dumps_kept, load_learned, loads_learned,
                                           PersistenceError, save_learned)
import pytest


def _learned(axes=('x', 'y')):
    ch = {}
    for a in axes:
        ch[a] = ChannelFunctions(
            duration_function=DurationFunction([0.002, 0.12], [0.09, 0.02]),
            amplitude_function=GRNN([0.002, 0.01, 0.12], [4e-4, 7e-4, 1.7e-3], smoothing=0.1),
            interval_accelerations_m_s2=(0.002, 0.12), transition_times_s=(0.1, float('nan')),
            duration_accelerations_m_s2=(0.002, 0.12), optimal_durations_s=(0.09, 0.02),
            duration_J_D_m=(1e-6, 2e-6), duration_amplitudes_m_s=(4e-4, 1.7e-3),
            coarse_accelerations_m_s2=(0.002, 0.12), coarse_amplitudes_m_s=(4e-4, 1.7e-3),
            coarse_J_m=(1e-6, 1e-6), optimal_accelerations_m_s2=(0.002, 0.01, 0.12),
            optimal_amplitudes_m_s=(4e-4, 7e-4, 1.7e-3), optimal_J_m=(1e-6, float('nan'), 1e-6))
    return LearnedFunctions(ch, 0.002, 'efficient', 159, 174.9)


def test_round_trip(tmp_path):
    p = str(tmp_path / 'learned.json')
    save_learned(p, _learned(), LearningSettings(), {'x.friction.coulomb_N': 33.0},
                 learned_at='2026-12-13T12:00:00+00:00')
    kept = load_learned(p)
    assert kept.mode == 'pulse' and kept.learned_at.startswith('2026-12-13')
    assert kept.friction_state == {'x.friction.coulomb_N': 33.0}
    assert kept.settings['learner'] == 'efficient'   # the default learner
    a = kept.learned.channels['x'].amplitude_function
    assert a(0.01) == pytest.approx(_learned().channels['x'].amplitude_function(0.01))
    assert kept.learned.trial_count == 159
    # no temporary file left behind
    assert os.listdir(tmp_path) == ['learned.json']


@pytest.mark.parametrize('damage, reason', [
    (lambda t: t[: len(t) // 2], 'not valid JSON'),
    (lambda t: t.replace('"trial_count": 159', '"trial_count": 160'), 'checksum mismatch'),
    (lambda t: t.replace('"version": 1', '"version": 7'), 'file version'),
    (lambda t: t.replace('cnc_friction.learned_functions', 'something.else'),
     'not a cnc_friction'),
])
def test_damaged_files_refused_with_reason(tmp_path, damage, reason):
    p = tmp_path / 'learned.json'
    save_learned(str(p), _learned(), LearningSettings(), {})
    p.write_text(damage(p.read_text()))
    with pytest.raises(PersistenceError, match=reason):
        load_learned(str(p))


def test_other_axis_set_refused(tmp_path):
    p = str(tmp_path / 'learned.json')
    save_learned(p, _learned(axes=('x',)), LearningSettings(), {})
    with pytest.raises(PersistenceError, match='axes'):
        load_learned(p)


def test_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    p = str(tmp_path / 'learned.json')
    save_learned(p, _learned(), LearningSettings(), {}, learned_at='first')
    import cnc_friction.core.persistence as persistence

    def boom(*a, **k):
        raise OSError('disk full')
    monkeypatch.setattr(persistence.os, 'replace', boom)
    with pytest.raises(OSError):
        save_learned(p, _learned(), LearningSettings(), {}, learned_at='second')
    assert load_learned(p).learned_at == 'first'
    assert sorted(os.listdir(tmp_path)) == ['learned.json']


def test_missing_file_is_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_learned(str(tmp_path / 'none.json'))


def test_the_text_of_kept_functions_reads_back_as_the_file(tmp_path):
    # What ~/get_functions sends: the file's own document, checked as the file is.
    p = str(tmp_path / 'learned.json')
    save_learned(p, _learned(), LearningSettings(), {'x.friction.coulomb_N': 33.0},
                 learned_at='2026-12-13T12:00:00+00:00')
    kept = load_learned(p)
    text = dumps_kept(kept)
    assert text == open(p).read()
    again = loads_learned(text, path='wire')
    assert (again.mode, again.learned_at, again.settings, again.friction_state) == \
        (kept.mode, kept.learned_at, kept.settings, kept.friction_state)
    assert dumps_kept(again) == text and again.path == 'wire'
    with pytest.raises(PersistenceError, match='wire: checksum mismatch'):
        loads_learned(text.replace('"trial_count": 159', '"trial_count": 160'), path='wire')
