"""
Learning survives killed processes.

The four nodes run as separate processes (their console scripts, as `ros2 run` starts them); the
supervisor is killed with SIGKILL mid-learning and restarted, then the plant, then the slave
controller; each time the learning resumes from its checkpoint, repeats no completed trial,
and ends with the functions the core's learning with the same resets gives.

The scenario is experiments.learning_faults.learning_through_killed_processes
(scripts/reliability runs it too); this test judges what it reports.
"""
import os

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from cnc_friction.reliability.learning_faults import (  # noqa: E402
    learning_through_killed_processes)


def test_learning_resumes_after_the_supervisor_the_plant_and_the_slave_are_killed(
        tmp_path, domain_id):
    o = learning_through_killed_processes(str(tmp_path), domain_id)
    t1, t2 = o['kept_at_supervisor_kill'], o['kept_at_plant_kill']
    assert t1 >= 12 and t2 >= t1 + 12, (t1, t2)
    assert o['resume_after_supervisor'].startswith('resumed learning')
    assert f'{t1} trials replayed' in o['resume_after_supervisor'], o
    # The plant's death: a stale-feedback fault on the slave, the learning stopped with a
    # clear, resumable state; every trial it accepted is in the checkpoint.
    stopped = o['after_plant_kill']
    assert stopped['state'] == 'ABORTED' and stopped['trial_count'] == t2, stopped
    assert 'stale_feedback' in stopped['reason'] and 'resumes' in stopped['reason'], stopped
    assert o['reset_fault']
    # (A start while the new plant does not answer the supervisor yet stops in its
    # preparation and is made again: restarted_preparations. test_graph_learning makes a
    # plant deaf on purpose.)
    assert all('no answer from' in r and 'resumes' in r
               for r in o.get('restarted_preparations', [])), o['restarted_preparations']
    assert f'{t2} trials replayed' in o['resume_after_plant'], o
    # The slave's death: no answer from it, the learning stopped, resumable.
    t3 = o['kept_at_slave_kill']
    stopped = o['after_slave_kill']
    assert stopped['state'] == 'ABORTED' and stopped['trial_count'] == t3 >= t2 + 12, stopped
    assert 'slave_controller' in stopped['reason'] and 'resumes' in stopped['reason'], stopped
    assert f'{t3} trials replayed' in o['resume_after_slave'], o
    assert o['final']['state'] == 'SUCCEEDED', o['final']
    assert not o['checkpoint_left']
    # No completed trial ran twice: each learning takes up where the last one stopped (the
    # trial cut off runs again, from a reset machine) and runs nothing beyond the trial cut
    # off. (The slave states of the last trials before a kill may not all reach this
    # client - a reader keeps the last 10 - so the checkpoint counts them.)
    ids = o['learning_ids']
    starts = [1, t1 + 1, t2 + 1, t3 + 1]
    ends = starts[1:] + [o['final']['trial_count'] + 1]
    for lid, start, end in zip(ids, starts, ends):
        ran = [n for n, _, _ in o['trials'][lid]]
        assert min(ran) == start and max(ran) <= end, (lid, start, end, min(ran), max(ran))
    done = {n for n, state, _ in o['trials'][ids[-1]] if state == 'SUCCEEDED'}
    assert set(range(starts[-1], ends[-1])) <= done
    assert o['resets'] == [1, t1 + 1, t2 + 1, t3 + 1]
    # Invalid trials are possible only where a kill cut a record (the trial before one).
    assert set(o['invalid']) <= {t1, t2, t3}, o['invalid']
    assert o['same_as_core'], {k: o.get(k) for k in (
        'final', 'resets', 'invalid', 'told_trials', 'core_trials', 'first_difference')}
