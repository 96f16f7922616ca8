"""The supervisor's ~/state typed (SupervisorFields): the JSON on the wire is the old dict's."""
import copy

from cnc_friction.nodes.host.supervisor_state import LATE, NAMES, SupervisorFields
from cnc_friction.nodes.protocol.messages import to_json
import pytest

J_R_M = 2e-6


def old_initial_state(required_J_m: float) -> dict:
    """Return the dict the state was before it was typed (supervisor_state.py at 9be1bac)."""
    return {'state': 'IDLE', 'task': '', 'test': '', 'motion_id': '', 'program': '',
            'reason': '', 'slave_seen': False, 'peers_ready': {}, 'stage': '',
            'learning_id': '', 'learning_kind': '', 'learning_mode': '',
            'learner': '', 'reverse_acceleration_m_s2': None, 'trial_count': 0,
            'expected_trials': None, 'fraction_done': None, 'best_J_um': {},
            'machine_time_s': 0.0, 'resumed_trials': 0, 'notes': [],
            'learning_necessary': False, 'last_J_um': {'x': None, 'y': None},
            'monitoring': {}, 'monitoring_reasons': [],
            'J_r_um': required_J_m * 1e6,
            'functions_file': '', 'functions_mode': None,
            'functions_learned_at': None, 'learned': None,
            'functions_refused': '', 'compensation_mode': None}


def test_initial_to_dict_is_the_old_literal_in_order():
    new = SupervisorFields.initial(J_R_M).to_dict()
    assert list(new.items()) == list(old_initial_state(J_R_M).items())
    assert to_json(new) == to_json(old_initial_state(J_R_M))


# What the node's parts write, in the order they write it (the kwargs as they pass them).
STARTUP = [{'functions_file': '/tmp/learned_pulse.json', 'functions_mode': None,
            'functions_learned_at': None, 'learned': None, 'monitoring_time_anchors': None,
            'functions_refused': ''}, {}]
PROGRESS = {'stage': 'interval_measurement', 'reverse_acceleration_m_s2': 0.002,
            'trial_count': 0, 'expected_trials': 80, 'fraction_done': 0.0, 'best_J_um': {},
            'machine_time_s': 0.0, 'reset_trials': 0, 'notes': []}
LEARNING = [{'state': 'EXECUTING', 'task': 'learning', 'reason': '', 'learning_id': 'l1',
             'learning_kind': 'learning', 'learning_mode': 'pulse', 'learner': 'efficient',
             'resumed_trials': 0, 'indicators': None, 'test': '', 'motion_id': '',
             'program': '', **PROGRESS},
            {'test': 'learning trial 1', 'motion_id': 'm1', 'program': 'sinusoid',
             'samples_done': 0, 'samples_total': 1200},
            {'samples_done': 600, 'samples_total': 1200},
            {**PROGRESS, 'trial_count': 1, 'fraction_done': 0.0125, 'best_J_um': {'x': 1.5}},
            {'state': 'SUCCEEDED', 'task': 'learning', 'reason': '', **PROGRESS,
             'stage': 'finished', 'fraction_done': 1.0, 'notes': ['a note'],
             'learning_necessary': False, 'last_J_um': {'x': None, 'y': None}}]
MOTION = [{'test': 'test circle', 'motion_id': 'm0', 'program': 'circle', 'samples_done': 0,
           'samples_total': 9400, 'state': 'EXECUTING', 'task': 'test', 'reason': '',
           'indicators': None, 'stage': ''},
          {'state': 'SUCCEEDED', 'task': 'test', 'reason': '', 'indicators': {'J_x_um': 1.2}},
          {'last_J_um': {'x': 1.2, 'y': None}, 'learning_necessary': False, 'monitoring': {},
           'monitoring_reasons': []},
          {'slave_seen': True, 'compensation_mode': 'pulse'}, {'peers_ready': {'x': True}}]


@pytest.mark.parametrize('writes', [STARTUP + LEARNING + MOTION, STARTUP + MOTION + LEARNING],
                         ids=['learning first', 'motion first'])
def test_every_write_gives_the_old_json(writes):
    # The old state was a dict updated with every write: its keys kept their first order.
    old, new = old_initial_state(J_R_M), SupervisorFields.initial(J_R_M)
    for values in writes:
        old.update(copy.deepcopy(values))
        new.update(**copy.deepcopy(values))
        assert to_json(new.to_dict()) == to_json(old)
        assert list(new.to_dict()) == list(old)
    # And back: from_dict gives the same object, in the same order.
    assert list(SupervisorFields.from_dict(old).to_dict().items()) == list(old.items())


def test_late_fields_are_absent_until_written_and_names_are_checked():
    f = SupervisorFields.initial(J_R_M)
    assert not set(LATE) & set(f.to_dict())
    assert set(NAMES) - set(LATE) == set(f.to_dict())
    f.update(indicators=None)
    assert list(f.to_dict())[-1] == 'indicators' and f.to_dict()['indicators'] is None
    with pytest.raises(KeyError, match='no_such_field'):
        f.update(no_such_field=1)
    with pytest.raises(ValueError, match='no_such_field'):
        SupervisorFields.from_dict({'no_such_field': 1})
