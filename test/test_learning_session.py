"""
The learning session (core, no I/O): the commands it gives and what follows from each answer.

That is the policy the supervisor and learn_offline share.
"""
from cnc_friction.core.contour import window_bounds
from cnc_friction.core.learning import default_channels, Learner
from cnc_friction.core.learning.monitor import learning_necessary
from cnc_friction.core.learning.session import (Configure, Finish, learn_offline, LearningSession,
                                                MotionOutcome, ReadFrictionState, ResetFault,
                                                RunMotion, Save)
from cnc_friction.core.runner import MachineConfig, ServoLoop
from cnc_friction.reliability.harness import SMALL_LEARNING
import pytest


def _session(**kwargs):
    learner = Learner(SMALL_LEARNING, default_channels(SMALL_LEARNING.per_direction))
    told = []
    notes = []
    s = LearningSession(learner, SMALL_LEARNING, slave='slave', plant='plant', host='host',
                        on_told=lambda t, r: told.append(r), note=notes.append, **kwargs)
    return s, told, notes


def _record_of(cmd):
    loop = ServoLoop(MachineConfig())
    return loop.run(cmd.program, mode='pulse', functions=None, reset_plant=True)


def test_a_trial_is_configured_then_run_from_rest_then_from_where_it_ended():
    s, told, _ = _session()
    cmd = s.start(start_tolerance_m=1e-5)
    assert isinstance(cmd, Configure) and cmd.trial == 1 and cmd.mode == 'pulse'
    assert cmd.rise_time_s == SMALL_LEARNING.rise_time_s
    cmd = s.configured(True)
    assert isinstance(cmd, RunMotion) and cmd.reset and cmd.trial == 1
    cmd = s.motion_done(MotionOutcome.succeeded(_record_of(cmd)))
    assert len(told) == 1 and told[0].valid
    assert isinstance(cmd, Configure) and cmd.trial == 2
    cmd = s.configured(True)
    assert isinstance(cmd, RunMotion) and not cmd.reset      # ended at its end point
    assert s.reset_trials == 1


def test_refusals_faults_and_silence_each_have_their_consequence():
    s, told, notes = _session()
    s.start()
    # Refused pulses: an invalid trial, told with the slave's reason; the next from rest.
    cmd = s.configured(False, 'bad amplitude')
    assert not told[-1].valid and told[-1].reason == \
        "slave refused the trial's pulse parameters: bad amplitude"
    s.configured(True)
    # A fault the trial may cause: reset, then the trial is invalid and noted.
    cmd = s.motion_done(MotionOutcome.fault('following_error', 'too far', 'aborted: fault'))
    assert cmd == ResetFault(2, 'aborted: fault')
    cmd = s.fault_reset(True)
    assert isinstance(cmd, Configure) and not told[-1].valid
    assert told[-1].reason == 'aborted: fault (fault reset by host)'
    assert notes[-2].startswith('trial 2 ended in a fault, reset by host')
    assert notes[-2] in s.learner.notes
    assert notes[-1].startswith('trial 3 starts from a reset machine')
    cmd = s.configured(True)
    assert cmd.reset and s.reset_trials == 3        # after every failed trial: from rest
    # Another fault stops the session, resumable, the fault held.
    fin = s.motion_done(MotionOutcome.fault('emergency_stop', 'e-stop', 'aborted'))
    assert fin == Finish('ABORTED', 'trial 3 ended in a fault (emergency_stop: e-stop)',
                         resumable=True, keep_checkpoint=True, fault_latched=True)
    # Silence: stop, resumable.
    s2, _, _ = _session()
    s2.start()
    assert s2.configure_lost('no answer') == Finish(
        'ABORTED', "trial 1: slave did not answer the trial's parameters: no answer",
        resumable=True, keep_checkpoint=True)
    s3, _, _ = _session(reset_trial_faults=False)
    s3.start()
    s3.configured(True)
    assert s3.motion_done(MotionOutcome.fault('following_error', 'far', 'x')).fault_latched
    s4, _, _ = _session()
    s4.start()
    s4.configured(True)
    assert s4.motion_done(MotionOutcome.lost('no word')).reason == \
        'trial 1 could not run: no word'


def test_cancel_and_the_end():
    s, _, _ = _session()
    s.start()
    s.cancel()
    assert s.configured(True) == Finish('CANCELED', 'canceled')
    # The end: the friction state, then save; failures keep the checkpoint.
    learned, learner = learn_offline(SMALL_LEARNING, ServoLoop(MachineConfig()))
    s, _, _ = _session()
    s.learner = learner
    cmd = s._next()
    assert cmd == ReadFrictionState() and s.stage == 'saving'
    assert s.friction_state(None, 'gone') == Finish(
        'ABORTED', 'reading the friction state of plant: gone', keep_checkpoint=True)
    cmd = s.friction_state({'x.friction.coulomb_N': 1.0})
    assert isinstance(cmd, Save) and cmd.learned == learned
    assert cmd.friction_state == {'x.friction.coulomb_N': 1.0}
    assert s.saved(False, 'disk full') == Finish('ABORTED', 'learned, but disk full',
                                                 keep_checkpoint=True)
    assert s.saved(True) == Finish('SUCCEEDED')


def test_learning_necessary_and_window_bounds():
    assert learning_necessary({'x': 1.5, 'y': 0.5}, 1e-6) == (
        True, 'J > J_r: learning is necessary')
    assert learning_necessary({'x': 1.0, 'y': None}, 1e-6) == (False, 'J <= J_r')
    assert learning_necessary({'x': None, 'y': None}, 1e-6) == (
        False, 'no reversal in the test motion')
    assert window_bounds(100, 200, 1000, 'circle', 50) == (100, 300)
    assert window_bounds(900, 200, 1000, None, 50) == (900, 1000)
    assert window_bounds(30, 200, 1000, 'path', 50) == (0, 281)
    assert window_bounds(900, 200, 1000, 'path', 50) == (850, 1000)


@pytest.mark.parametrize('invalid', [(), (3,)])
def test_learn_offline_tells_the_replayed_invalid_trial(invalid):
    history = []
    learn_offline(SMALL_LEARNING, ServoLoop(MachineConfig()), invalid=invalid,
                  history=history)
    bad = [n for n, (_, r) in enumerate(history, 1) if not r.valid]
    assert bad == list(invalid)
    if invalid:
        assert history[2][1].reason == 'trial 3 replayed as invalid'
