"""
The motion protocol (core, no I/O): scripted events and the actions they must give.

That is the one timeout rule and end-of-motion rule the graph client and the supervisor's
motion runner share.
"""
import math

from cnc_friction.core.motion import (Done, ENDED, Failed, LOST, motion_timeout_s,
                                      MotionProtocol, MotionTimes, Publish, SendReset, TIMEOUT,
                                      Wait)

ID = 'm-1'
DURATION_S = 2.0      # the rule's deadline: 60 + 20 x 2 = 100 s after the start
TIMES = MotionTimes(resend_s=1.0, sends=3, silent_s=5.0, result_s=30.0, reset_retry_s=1.0,
                    reset_retry_every_s=0.25)


def _motion(**kwargs):
    kwargs.setdefault('want_record', True)
    kwargs.setdefault('want_indicators', True)
    return MotionProtocol(ID, DURATION_S, (0.01, -0.02), times=TIMES, slave='slave',
                          plant='plant', monitor='monitor', **kwargs)


def _state(state, motion_id=ID, **fields):
    return {'motion_id': motion_id, 'state': state, **fields}


def test_the_deadline_is_60_s_plus_20_times_the_duration():
    assert motion_timeout_s(2.0) == 100.0
    m = _motion()
    m.start(10.0)
    assert m.deadline == 110.0
    assert _motion(timeout_s=7.0).timeout_s == 7.0


def test_a_normal_motion():
    m = _motion()
    assert m.start(0.0) == SendReset((0.01, -0.02))
    assert m.tick(0.5) == Wait(100.0)            # the reset in flight: only the deadline
    assert m.reset_answered(0.6, 1234) == Publish(1234, 1)
    assert m.tick(1.0) == Wait(1.6)              # the resend is due 1 s after the send
    # Other motions' states and results are not ours.
    assert m.slave_state_seen(1.1, _state('EXECUTING', 'other')) == Wait(1.6)
    assert m.indicators_arrived(1.1, 'other', {'J': 0}) == Wait(1.6)
    assert m.slave_state_seen(1.2, _state('EXECUTING', samples_done=3)) == Wait(6.2)
    assert m.taken and m.phase == 'executing'
    assert m.slave_state_seen(3.0, _state('EXECUTING')) == Wait(8.0)   # heard: silence anew
    assert m.record_arrived(3.1, ID, 'record') == Wait(8.0)  # before the final state: kept
    assert m.slave_state_seen(3.2, _state('SUCCEEDED')) == Wait(100.0)  # indicators missing
    done = m.indicators_arrived(4.0, ID, {'J_x_um': 1.0})
    assert done == Done(_state('SUCCEEDED'), 'record', {'J_x_um': 1.0})
    assert m.tick(500.0) is done and m.phase == 'done'   # over: it stays so


def test_without_a_reset_the_program_starts_at_the_next_sample():
    m = _motion(reset=False)
    assert m.start(0.0) == Publish(0, 1)


def test_a_program_lost_is_published_again_then_the_slave_is_gone():
    m = _motion()
    m.start(0.0)
    assert m.reset_answered(0.0, 7) == Publish(7, 1)
    assert m.tick(0.999) == Wait(1.0)
    assert m.tick(1.0) == Publish(7, 2)          # lost: the same program again
    assert m.tick(1.5) == Wait(2.0)
    assert m.slave_state_seen(1.8, _state('EXECUTING')) == Wait(6.8)   # taken
    assert m.tick(2.5) == Wait(6.8)              # no resend once taken
    # Never taken: TIMES.sends in all, then lost one resend interval after the last.
    m = _motion(reset=False)
    m.start(0.0)
    assert [m.tick(t) for t in (1.0, 2.0)] == [Publish(0, 2), Publish(0, 3)]
    failed = m.tick(3.0)
    assert failed == Failed('timed out waiting for slave to take the program', LOST)
    assert failed.lost and not m.taken


def test_an_abort_fails_with_the_slaves_reason():
    m = _motion(reset=False)
    m.start(0.0)
    m.slave_state_seen(0.5, _state('EXECUTING'))
    aborted = _state('ABORTED', reason='fault latched: emergency_stop', fault={'code': 'x'})
    failed = m.slave_state_seen(1.0, aborted)
    assert failed == Failed('slave: fault latched: emergency_stop', ENDED, False, aborted)
    assert not failed.lost and m.phase == 'failed'
    # Its results, coming late, change nothing.
    assert m.record_arrived(1.1, ID, 'record') is failed
    # Another final state than SUCCEEDED fails likewise, named.
    m = _motion(reset=False)
    m.start(0.0)
    assert m.slave_state_seen(0.5, _state('CANCELED', reason='why')).reason == \
        'slave ended it CANCELED: why'


def test_a_silent_slave_times_out_at_exactly_its_limit():
    m = _motion(reset=False)
    m.start(0.0)
    assert m.slave_state_seen(2.0, _state('EXECUTING')) == Wait(7.0)
    assert m.tick(math.nextafter(7.0, 0.0)) == Wait(7.0)
    failed = m.tick(7.0)
    assert failed.kind == LOST and not failed.cancel
    assert failed.reason.startswith('no word from slave for 5.0 s during the motion')


def test_the_deadline_stops_a_motion_still_running():
    m = _motion(reset=False, timeout_s=10.0)
    m.start(0.0)
    for t in range(1, 10):
        assert isinstance(m.slave_state_seen(float(t), _state('EXECUTING')), Wait)
    assert m.tick(math.nextafter(10.0, 0.0)) == Wait(10.0)
    failed = m.tick(10.0)
    assert failed == Failed('timed out waiting for slave to finish the motion', TIMEOUT,
                            True, _state('EXECUTING'))


def test_a_record_missing_after_succeeded_times_out():
    m = _motion(reset=False, want_indicators=False)
    m.start(0.0)
    m.slave_state_seen(0.5, _state('EXECUTING'))
    # After SUCCEEDED: result_s, or what is left of the deadline if that is longer.
    assert m.slave_state_seen(95.0, _state('SUCCEEDED')) == Wait(125.0)
    assert m.indicators_arrived(96.0, ID, {'J': 1}) == Wait(125.0)   # not wanted
    assert m.tick(124.9) == Wait(125.0)
    failed = m.tick(125.0)
    assert failed == Failed('timed out waiting for the record', TIMEOUT, False,
                            _state('SUCCEEDED'))
    assert not failed.lost
    m = _motion(reset=False)
    m.start(0.0)
    m.slave_state_seen(1.0, _state('SUCCEEDED'))
    assert m.tick(100.0).reason == 'timed out waiting for the record and monitor indicators'


def test_a_reset_refused_is_asked_again_while_it_may_pass():
    m = _motion()
    m.start(0.0)
    assert m.reset_refused(0.1, 'running ghost', retry=True) == Wait(0.35)
    assert m.tick(0.2) == Wait(0.35)
    assert m.tick(0.35) == SendReset(None)       # again; the position is set already
    assert m.reset_refused(0.4, 'running ghost', retry=True) == Wait(0.65)
    m.tick(0.7)
    assert m.reset_answered(0.8, 5) == Publish(5, 1)
    # Past reset_retry_s from the first refusal, or one that cannot pass: failed, lost.
    m = _motion()
    m.start(0.0)
    m.reset_refused(0.0, 'running ghost', retry=True)
    m.tick(0.3)
    failed = m.reset_refused(1.0, 'running ghost', retry=True)
    assert failed == Failed('plant reset failed: running ghost', LOST)
    m = _motion()
    m.start(0.0)
    assert m.reset_refused(0.0, 'no', retry=False).lost
    assert m.refusals == 1


def test_a_call_the_driver_could_not_make_is_lost():
    m = _motion()
    m.start(0.0)
    assert m.lost(1.0, 'positioning: no answer') == Failed('positioning: no answer', LOST)
