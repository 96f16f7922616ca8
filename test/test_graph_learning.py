"""
Learning through the node graph (the learning supervisor's Figure 6).

The same functions as the core's learn_offline, refusals, cancel, kept functions across
restarts and bad files, online monitoring with relearning, and resuming from the checkpoint.

Every test has its own Context, ROS domain, namespace and $CNC_FRICTION_HOME. The learning
settings are small so that the whole file stays near a minute and a half.
"""
import dataclasses
import json
import os
import shutil
import uuid

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from cnc_friction.client.graph import bring_up, GraphClient  # noqa: E402
from cnc_friction.core.learning import Learner, LearningSettings  # noqa: E402
from cnc_friction.core.learning.checkpoint import (checkpoint_path,  # noqa: E402
                                                   LearningCheckpoint, result_from_dict,
                                                   result_to_dict, trial_from_dict,
                                                   trial_to_dict)
from cnc_friction.core.learning.session import learn_offline  # noqa: E402
from cnc_friction.core.learning.trials import (evaluate_trial,  # noqa: E402
                                               learned_pulse_functions, trial_functions,
                                               trial_program)
from cnc_friction.core.persistence import load_learned, save_learned  # noqa: E402
from cnc_friction.core.runner import MachineConfig, ServoLoop  # noqa: E402
from cnc_friction.nodes import DIAGNOSTICS_QOS, LATCHED_READER_QOS  # noqa: E402
from cnc_friction.nodes.host.kept_functions import default_functions_file  # noqa: E402
from cnc_friction.nodes.host.learning_run import learning_parameter_values  # noqa: E402
from cnc_friction.nodes.params.ros_params import pulse_function_values  # noqa: E402
from cnc_friction.reliability.harness import (circle_mm, SMALL_LEARNING,  # noqa: E402
                                              watch_learning_trials)
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
import pytest  # noqa: E402
from rclpy.task import Future  # noqa: E402
from std_msgs.msg import String  # noqa: E402

SUP = 'learning_supervisor'
# A learning's hang guard, never a timing check: lock step judges in the graph's own time, and
# a loaded 2-core machine was seen to take over 120 s for a 70-trial learning.
LEARNING_HANG_S = 900.0
SLAVE = 'slave_controller'
# A small setting with coarse duration learning and short trial motions: 70 trials of 0.64-0.7 s.
# Every motion ends within 0.1 um of its end point, far inside the slave's start tolerance,
# so the graph chains the trials as learn_offline does.
TINY = SMALL_LEARNING
# Learned with the monitor's 0.2 s monitoring time, so that its functions hold J on circles.
SMALL = LearningSettings(n1=1, n2=1, n3=1, coarse_iterations=4, fine_iterations=2,
                         learner='efficient')


# Its module fixtures are core learnings of seconds, its tests a minute each: spread them over
# the workers (test/conftest.py) rather than keep them on one.
SPREAD_OVER_WORKERS = True


@pytest.fixture(scope='module')
def tiny_reference():
    """learn_offline on a fresh core ServoLoop: what the graph must reproduce."""
    return learn_offline(TINY, ServoLoop(MachineConfig()))


@pytest.fixture(scope='module')
def small_learned():
    learned, _ = learn_offline(SMALL, ServoLoop(MachineConfig()))
    return learned


@pytest.fixture
def context(context, monkeypatch, tmp_path):
    """Conftest's context, with $CNC_FRICTION_HOME in the test's own directory."""
    monkeypatch.setenv('CNC_FRICTION_HOME', str(tmp_path / 'home'))
    return context


class Machine:
    """
    One machine's graph and a client.

    ``prepare(machine)`` runs before the bring-up (to put files where the supervisor looks
    for them).
    """

    def __init__(self, context, overrides=None, prepare=None):
        self.ns = '/t' + uuid.uuid4().hex[:10]
        if prepare is not None:
            prepare(self)
        self.graph = bring_up(self.ns, context, parameter_overrides_by_node=overrides)
        self.client = GraphClient(self.ns, context)
        self.diagnostics = []
        self.client.node.create_subscription(DiagnosticArray, '/diagnostics',
                                             self._on_diagnostics, DIAGNOSTICS_QOS)
        assert self.client.wait_for_graph(15.0), 'graph did not come up'

    def _on_diagnostics(self, msg):
        for status in msg.status:
            if status.name == f'cnc_friction {self.ns}: learning':
                self.diagnostics.append(status)

    def functions_file(self, mode='pulse'):
        return default_functions_file(self.ns, mode)

    def state(self, settle_s=0.05):
        return self.client.supervisor_state(settle_s)

    def wait_state(self, predicate, timeout_s=30.0):
        assert self.client.spin_until(lambda: predicate(self.client.supervisor_state()),
                                      timeout_s), self.state()
        return self.state(0.0)

    def wait_slave_idle(self, timeout_s=30.0):
        assert self.client.spin_until(
            lambda: self.client.state(0.0).get(SLAVE, {}).get('state') != 'EXECUTING',
            timeout_s)

    def slave_functions_values(self):
        return self.client.get_parameters(SLAVE, list(pulse_function_values(None)))

    def close(self):
        self.client.close()
        self.graph.shutdown()
        assert self.graph.error is None


@pytest.fixture
def machine(context):
    """Yield make(overrides=None, prepare=None) -> Machine; each closed after the test."""
    made = []

    def make(overrides=None, prepare=None):
        made.append(Machine(context, overrides, prepare))
        return made[-1]

    yield make
    for m in made:
        m.close()


def assert_same_functions(a, b, rel=None):
    """
    Assert equal LearnedFunctions.

    With rel, the learned points equal to that relative tolerance (the functions are built
    from them).
    """
    if rel is None:
        assert a.to_dict() == b.to_dict()
        return
    da, db = a.to_dict()['channels'], b.to_dict()['channels']
    assert da.keys() == db.keys()
    for ch in da:
        for key in ('duration_accelerations_m_s2', 'optimal_durations_s',
                    'coarse_accelerations_m_s2', 'coarse_amplitudes_m_s',
                    'optimal_accelerations_m_s2', 'optimal_amplitudes_m_s'):
            assert da[ch][key] == pytest.approx(db[ch][key], rel=rel), (ch, key)


# ------------------------------------------------------------------------- same functions

def test_graph_learning_gives_learn_offline_functions_and_survives_a_restart(
        machine, tiny_reference):
    m = machine()
    c = m.client
    c.set_parameters(SUP, learning_parameter_values(TINY))
    ok, text = c.start_learning()
    assert ok, text
    assert text.startswith('started learning')
    # Refused while learning: a second learning, a test, an evaluation, compensation changes.
    for service in ('start_learning', 'run_test', 'evaluate', 'enable_compensation',
                    'set_compensation'):
        ok2, why = c.trigger(service)
        assert not ok2 and 'learning' in why and 'is running' in why, (service, why)
    with pytest.raises(ValueError, match='is running'):
        c.set_parameters(SUP, {'learning.mode': 'position_pulse'})
    progress = []
    final = c.wait_learning(LEARNING_HANG_S, progress.append)
    assert final['state'] == 'SUCCEEDED', final
    learned = c.learned_functions()
    reference, ref_learner = tiny_reference
    # Same trials in the same order with the same results: the same LearnedFunctions.
    assert_same_functions(learned, reference)
    assert learned.trial_count == final['trial_count'] == ref_learner.trial_count
    assert final['machine_time_s'] == pytest.approx(reference.machine_time_s, abs=1e-12)
    assert final['reset_trials'] == 1   # only the first trial: then each starts where it is
    # Progress on ~/state: stages in the flowchart's order, counts rising, an expectation.
    stages = [s['stage'] for s in progress if s.get('task') == 'learning']
    order = ['interval_measurement', 'pulse_duration_learning', 'coarse_learning_stage']
    assert [st for st in dict.fromkeys(stages) if st in order] == order
    counts = [s['trial_count'] for s in progress if s.get('state') == 'EXECUTING']
    assert counts == sorted(counts) and max(counts) >= 0.9 * learned.trial_count
    assert all(s['expected_trials'] >= 1 for s in progress if s.get('state') == 'EXECUTING')
    assert any(s['best_J_um'] for s in progress)
    assert final['learned'] == {'trial_count': learned.trial_count,
                                'machine_time_s': learned.machine_time_s,
                                'learner': 'efficient', 'channels': ['x', 'y']}
    # Kept on disk with the settings and the plant's friction state; no checkpoint left.
    path = m.functions_file()
    assert final['functions_file'] == path
    kept = load_learned(path)
    assert kept.mode == 'pulse' and kept.settings['n1'] == 1
    assert kept.friction_state['x.friction.coulomb_N'] == 16.5
    assert kept.friction_state['drift.step_coulomb_scale'] == 1.0
    assert not os.path.exists(checkpoint_path(path))
    # Figure 6 "enable friction compensation": the functions are on the slave and on.
    slave = c.state()[SLAVE]
    assert slave['compensation_mode'] == 'pulse' and slave['pulse_channels'] == ['x', 'y']
    assert m.slave_functions_values() == pulse_function_values(
        learned_pulse_functions(learned))
    # The progress entry on /diagnostics.
    assert c.spin_until(lambda: any(d.message.startswith('learning') for d in m.diagnostics),
                        3.0)
    keys = {kv.key for kv in m.diagnostics[-1].values}
    assert {'trials', 'machine time (s)', 'J_r (um)', 'learning necessary'} <= keys

    # A supervisor restart loses nothing: the new one reports the same functions and can
    # enable them.
    c.set_slave_parameters({'compensation.mode': 'none'})
    m.graph.restart_node(SUP)
    state = m.wait_state(lambda s: s['state'] == 'IDLE', 15.0)   # the new supervisor
    assert state['functions_learned_at'] == kept.learned_at
    assert state['learned'] == final['learned']
    assert c.learned_functions().to_dict() == learned.to_dict()
    assert c.spin_until(lambda: c.state(0.0).get(SUP, {}).get('slave_seen'), 10.0)
    ok, text = c.enable_compensation()
    assert ok, text
    assert c.spin_until(lambda: m.graph.slave.params['compensation'].mode == 'pulse', 5.0)


def test_a_learning_after_a_test_circle_gives_learn_offline_functions(machine, tiny_reference):
    """
    Learn after a motion as the demo does (Figure 6: J on a test circle, then learn).

    The circle's reset moves the plant's initial_position_m to the circle's start; the
    learning's first trial still starts at rest at the learning's home, as on the core.
    """
    m = machine()
    c = m.client
    prior = circle_mm(5.0)
    assert min(abs(v) for v in prior.start_position_m) > 1e-3   # away from home (0, 0)
    c.run_motion(prior, mode='none')
    c.set_parameters(SUP, learning_parameter_values(TINY))
    ok, text = c.start_learning()
    assert ok, text
    final = c.wait_learning(LEARNING_HANG_S)
    assert final['state'] == 'SUCCEEDED', final
    # The core machine after the same motion: a reset puts it at rest, so the learning is the
    # fresh machine's.
    loop = ServoLoop(MachineConfig())
    loop.run(prior, 'none', reset_plant=True)
    reference, ref_learner = learn_offline(TINY, loop)
    assert reference.to_dict() == tiny_reference[0].to_dict()
    assert_same_functions(c.learned_functions(), reference)
    assert final['trial_count'] == ref_learner.trial_count
    assert final['reset_trials'] == 1


def test_a_drift_during_a_learning_is_stated_and_learning_stays_necessary(machine):
    # The friction steps while the learning runs: its functions fit neither state. The
    # learning ends as it would, says so, and learning is necessary again.
    m = machine()
    c = m.client
    c.set_parameters(SUP, learning_parameter_values(TINY))
    ok, text = c.start_learning()
    assert ok, text
    # The timeouts only guard against a hang: a loaded machine takes minutes for what an idle
    # one does in 20 s.
    m.wait_state(lambda s: s['task'] == 'learning' and s['trial_count'] >= 3, 300.0)
    c.set_plant_parameters({'drift.step_coulomb_scale': 0.7})
    final = c.wait_learning(600.0)
    assert final['state'] == 'SUCCEEDED', final
    assert 'the friction changed during the learning (drift.step_coulomb_scale 1.0 -> 0.7)' \
        in final['reason'], final['reason']
    assert final['learning_necessary'] is True
    assert final['monitoring_reasons'] and 'fit neither state' in final['monitoring_reasons'][0]


# ---------------------------------------------------------------------- refusals and cancel

def test_refusals_and_cancel_keep_the_functions_in_use(machine, tiny_reference):
    def prepare(m):
        # Functions kept from an earlier learning, in this machine's default file.
        save_learned(m.functions_file(), tiny_reference[0], TINY, {}, 'pulse',
                     learned_at='earlier')

    m = machine(prepare=prepare)
    c = m.client
    assert c.wait_for_graph(15.0)
    path = m.functions_file()
    original = open(path, 'rb').read()
    assert m.wait_state(lambda s: s.get('functions_learned_at') == 'earlier')[
        'functions_file'] == path
    # Loaded into the slave, compensation not switched on (learning.enable_on_start).
    assert c.spin_until(lambda: c.state(0.0)[SLAVE]['pulse_channels'] == ['x', 'y'], 5.0)
    assert c.state()[SLAVE]['compensation_mode'] == 'none'
    kept_values = m.slave_functions_values()

    # Inconsistent settings are refused as parameters, with the core's reasons.
    with pytest.raises(ValueError, match='a_min < a_1 < a_2 < a_max'):
        c.set_parameters(SUP, {'learning.a_1_m_s2': 0.05})
    # A corrupt file named at run time is refused; the good one stays in use.
    bad = os.path.join(os.path.dirname(path), 'bad.json')
    open(bad, 'w').write(original.decode().replace('"learner": "efficient"',
                                                   '"learner": "edited"'))
    with pytest.raises(ValueError, match='checksum'):
        c.set_parameters(SUP, {'functions_file': bad})
    assert m.state()['functions_learned_at'] == 'earlier'

    # During a test motion learning is refused.
    ok, text = c.trigger('run_test')
    assert ok, text
    ok, why = c.start_learning()
    assert not ok and 'is running' in why, why
    # With a slave fault (an emergency stop ends the test) it is refused too.
    assert c.trigger('emergency_stop')[0]
    m.wait_state(lambda s: s['task'] == 'test' and s['state'] == 'ABORTED')
    assert c.spin_until(lambda: c.state(0.0)[SLAVE].get('fault'), 5.0)
    ok, why = c.start_learning()
    assert not ok and 'fault' in why, why
    assert c.spin_until(lambda: c.trigger('reset_fault')[0], 5.0)
    assert c.spin_until(lambda: not c.state(0.0)[SLAVE].get('fault'), 5.0)
    ok, why = c.cancel_learning()
    assert not ok and 'no learning' in why

    # Cancel: stops after the current trial, the functions in use stay (file and slave).
    c.set_parameters(SUP, dict(learning_parameter_values(TINY), **{'learning.warm_start': False}))
    ok, text = c.start_learning()
    assert ok, text
    m.wait_state(lambda s: s.get('trial_count', 0) >= 2)
    ok, text = c.cancel_learning()
    assert ok and 'after the current trial' in text
    final = c.wait_learning(120.0)
    assert final['state'] == 'CANCELED', final
    assert final['trial_count'] <= 4
    assert final['functions_learned_at'] == 'earlier'
    assert open(path, 'rb').read() == original
    assert not os.path.exists(checkpoint_path(path))
    # The trials' pulses and mode on the slave were put back.
    assert c.spin_until(lambda: m.slave_functions_values() == kept_values, 5.0)
    assert c.state()[SLAVE]['compensation_mode'] == 'none'


def test_a_client_gets_the_functions_in_use_without_the_supervisors_files(
        machine, tiny_reference, tmp_path):
    # The supervisor's file lies where only the supervisor is told (its functions_file); the
    # client is given no path and the folder is gone before it asks, as on another computer.
    folder = tmp_path / 'supervisor_only'
    path = str(folder / 'learned.json')
    save_learned(path, tiny_reference[0], TINY, {'x.friction.coulomb_N': 30.0}, 'pulse',
                 learned_at='elsewhere')
    kept = load_learned(path)
    m = machine(overrides={SUP: {'functions_file': path}})
    c = m.client
    m.wait_state(lambda s: s.get('functions_learned_at') == 'elsewhere')
    shutil.rmtree(folder)
    got = c.kept_functions()
    assert got.learned.to_dict() == kept.learned.to_dict() == tiny_reference[0].to_dict()
    assert (got.mode, got.learned_at, got.settings, got.friction_state) == \
        (kept.mode, kept.learned_at, kept.settings, kept.friction_state)
    assert c.learned_functions().to_dict() == kept.learned.to_dict()
    # None in use: the service refuses with the reason, the client says None.
    c.set_parameters(SUP, {'functions_file': str(tmp_path / 'none_yet.json')})
    m.wait_state(lambda s: s.get('functions_learned_at') is None)
    ok, why = c.trigger('get_functions')
    assert not ok and 'no learned functions in use' in why
    assert c.learned_functions() is None


def test_a_corrupt_functions_file_is_refused_and_left_for_inspection(machine,
                                                                     tiny_reference):
    def prepare(m):
        path = m.functions_file()
        save_learned(path, tiny_reference[0], TINY, {}, 'pulse')
        doc = json.load(open(path))
        doc['payload']['functions']['channels']['x']['optimal_amplitudes_m_s'][0] *= 2.0
        json.dump(doc, open(path, 'w'))
        m.bad_bytes = open(path, 'rb').read()

    m = machine(prepare=prepare)
    c = m.client
    assert c.wait_for_graph(15.0)
    state = m.state()
    assert 'checksum mismatch' in state['functions_refused']
    assert 'refused' in state['reason'] and state['functions_learned_at'] is None
    assert c.learned_functions() is None
    ok, why = c.enable_compensation()
    assert not ok and 'no learned functions' in why and 'checksum' in why
    assert c.state()[SLAVE]['pulse_channels'] == []
    assert open(m.functions_file(), 'rb').read() == m.bad_bytes


# ---------------------------------------------------------------------- online monitoring

# Required J on the R = 5 mm test circles (um), see below.
JR_UM = 2.9


def test_online_monitoring_finds_learning_necessary_and_relearns(machine, small_learned):
    def prepare(m):
        save_learned(m.functions_file(), small_learned, SMALL, {}, 'pulse',
                     learned_at='offline')

    # The monitor judges over the learned Tm(a) (about 90 ms on this circle), as the
    # learning and relearning do. J_r between the learned compensation on R = 5 mm circles
    # (2.03-2.28 um) and the same after a friction step of 1.4 (3.08-3.18 um, a degradation
    # of about 45 % too); the relearned one comes back to 2.72 um, below it.
    m = machine(overrides={SUP: dict(learning_parameter_values(SMALL),
                                     **{'learning.required_J_m': JR_UM * 1e-6,
                                        'test.radius_m': 0.005})},
                prepare=prepare)
    c = m.client
    assert c.wait_for_graph(15.0)
    m.wait_state(lambda s: s.get('functions_learned_at') == 'offline')
    ok, text = c.enable_compensation()
    assert ok, text
    assert c.spin_until(lambda: c.state(0.0)[SLAVE]['compensation_mode'] == 'pulse', 5.0)
    state = c.evaluate()
    assert state['state'] == 'SUCCEEDED' and state['learning_necessary'] is False, (
        state.get('last_J_um'), state)
    assert max(state['last_J_um'].values()) < JR_UM
    # Each circle reverses each axis once in each direction: two more circles give every
    # stream its 3 reference reversals (what the learned functions reach here).
    for _ in range(2):
        ok, text = c.trigger('run_test')
        assert ok, text
        m.wait_state(lambda s: s['task'] == 'test' and s['state'] == 'SUCCEEDED')
    assert m.state(0.2)['learning_necessary'] is False

    c.set_plant_parameters({'drift.step_coulomb_scale': 1.4})
    for _ in range(3):
        ok, text = c.trigger('run_test')
        assert ok, text
        m.wait_state(lambda s: s['task'] == 'test' and s['state'] == 'SUCCEEDED')
    state = m.state(0.2)
    # Per stream 3 reversals with J > J_r (met by the references) and degraded: a majority
    # of the window of 5.
    assert state['learning_necessary'] is True, state
    assert any('J > J_r' in r or 'degraded' in r for r in state['monitoring_reasons']), state
    assert all(v > JR_UM for v in state['last_J_um'].values()), state['last_J_um']
    assert c.spin_until(lambda: m.diagnostics and m.diagnostics[-1].level ==
                        DiagnosticStatus.WARN, 3.0)
    assert 'learning is necessary' in m.diagnostics[-1].message

    # auto_relearn: relearning warm-started from the functions in use, at once (idle).
    c.set_parameters(SUP, {'learning.auto_relearn': True})
    state = m.wait_state(lambda s: s['task'] == 'learning', 5.0)
    assert state['learning_kind'] == 'relearning'
    final = c.wait_learning(LEARNING_HANG_S)
    assert final['state'] == 'SUCCEEDED', final
    assert final['learning_necessary'] is False
    assert final['functions_learned_at'] != 'offline'
    relearned = c.learned_functions()
    assert relearned.trial_count < 0.5 * small_learned.trial_count
    assert c.state()[SLAVE]['compensation_mode'] == 'pulse'
    ok, text = c.trigger('run_test')
    assert ok, text
    state = m.wait_state(lambda s: s['task'] == 'test' and s['state'] == 'SUCCEEDED')
    j = [state['indicators']['J_x_um'], state['indicators']['J_y_um']]
    assert max(j) < JR_UM, j
    assert state['learning_necessary'] is False


# ------------------------------------------------------------------------------- resume

def test_learning_resumes_from_its_checkpoint_after_a_supervisor_restart(machine):
    m = machine()
    c = m.client
    trials = []   # (learning id, trial number) of every learning motion the slave ran

    def on_slave_state(msg):
        info = json.loads(msg.data).get('program_info') or {}
        if info.get('learning_id'):
            trials.append((info['learning_id'], info['trial']))

    c.node.create_subscription(String, f'{SLAVE}/motion_state', on_slave_state,
                               LATCHED_READER_QOS)
    c.set_parameters(SUP, learning_parameter_values(TINY))
    ok, text = c.start_learning()
    assert ok, text
    m.wait_state(lambda s: s.get('trial_count', 0) >= 12, 60.0)
    path = checkpoint_path(m.functions_file())
    m.graph.restart_node(SUP, learning_parameter_values(TINY))
    lines = open(path).read().splitlines()
    told = len(lines) - 1
    assert told >= 12
    # The new supervisor: IDLE once it has seen the slave (the client still holds the old
    # one's EXECUTING state until then); the trial cut off runs to its end on the slave.
    m.wait_state(lambda s: s['state'] == 'IDLE' and s['slave_seen'], 10.0)
    m.wait_slave_idle()
    # A plant that does not answer (as a node just restarted may not, for some seconds): the
    # learning stops in its preparation, nothing run, the checkpoint kept as it was.
    m.graph.executor.remove_node(m.graph.plant)
    ok, text = c.start_learning()
    assert ok, text
    stopped = c.wait_learning(120.0, learning_id=c._learning_id)
    assert stopped['state'] == 'ABORTED' and stopped['stage'] == 'failed', stopped
    assert 'no answer from worktable_plant/get_parameters' in stopped['reason'], stopped
    assert 'resumes from there' in stopped['reason'] and stopped['trial_count'] == told
    assert open(path).read().splitlines() == lines
    m.graph.executor.add_node(m.graph.plant)
    answers = []
    assert c.spin_until(lambda: answers.append(c.start_learning()) or answers[-1][0], 10.0), \
        answers[-1]
    text = answers[-1][1]
    assert text.startswith('resumed learning') and f'{told} trials replayed' in text, text
    state = m.state()
    assert state['resumed_trials'] == told and state['trial_count'] == told
    final = c.wait_learning(LEARNING_HANG_S)
    assert final['state'] == 'SUCCEEDED', final
    learned = c.learned_functions()
    # No completed trial is repeated: the resumed learning's motions are trials told + 1 on.
    resumed_id = final['learning_id']
    numbers = sorted({n for lid, n in trials if lid == resumed_id})
    assert numbers == list(range(told + 1, final['trial_count'] + 1))
    # The same learning as without the restart except for one thing the restart does: the
    # first trial after it starts from a reset machine (the cut-off trial had run once on
    # it). On the modelled drive that one trial's other start state and noise move later
    # optima by more than a few per cent (the searches take other paths), so the known
    # answer is learn_offline with that reset replayed, bit for bit; the replay itself is
    # exact (test_checkpoint_replay_is_exact_and_checked).
    reference = learn_offline(TINY, ServoLoop(MachineConfig()), resets={told + 1})[0]
    got, want = learned.to_dict(), reference.to_dict()
    got.pop('notes'), want.pop('notes')
    assert got == want
    assert not os.path.exists(path)


# -------------------------------------------------------------------------- faults in trials

def test_a_trial_that_ends_in_a_following_error_is_reset_retried_and_never_a_valid_j(
        machine, tiny_reference):
    m = machine()
    c = m.client
    ended = watch_learning_trials(c)
    slave = m.graph.slave
    step = slave._step
    injected = []

    def step_with_a_fault(stamp, fb):
        # Trial 6, its first run: 2 mm of position error at sample 100 (beyond the 1 mm
        # following-error limit), as a stalled axis would show.
        info = slave.status.motion.get('program_info') or {}
        if info.get('trial') == 6 and slave.servo.k == 100 and not injected:
            injected.append(info['learning_id'])
            fb = (fb[0] + 2e-3,) + tuple(fb[1:])
        step(stamp, fb)

    slave._step = step_with_a_fault
    c.set_parameters(SUP, learning_parameter_values(TINY))
    ok, text = c.start_learning()
    assert ok, text
    final = c.wait_learning(LEARNING_HANG_S)
    assert final['state'] == 'SUCCEEDED', final
    assert injected
    # Trial 6 ended ABORTED, the only one; trial 7 (its retry) and the rest ran.
    aborted = sorted(n for lid, n, st, _ in ended.values() if st == 'ABORTED')
    assert aborted == [6], aborted
    assert sorted(e[1] for e in ended.values()) == list(range(1, final['trial_count'] + 1))
    assert m.graph.slave.servo.fault is None
    notes = ' '.join(final['notes'])
    assert 'trial 6 ended in a fault, reset' in notes and 'following_error' in notes, notes
    # The faulted run gave no J: the functions are learn_offline's with trial 6 told invalid
    # and trial 7 started on a machine put at rest, as the supervisor did.
    learned = c.learned_functions()
    reference = learn_offline(TINY, ServoLoop(MachineConfig()), invalid={6})[0]
    got, want = learned.to_dict(), reference.to_dict()
    assert got.pop('notes') == [notes] and want.pop('notes') == []
    assert got == want   # bit for bit


def test_an_emergency_stop_stops_learning_and_it_resumes_after_the_reset(machine, tiny_reference):
    m = machine()
    c = m.client
    ended = watch_learning_trials(c)
    c.set_parameters(SUP, learning_parameter_values(TINY))
    ok, text = c.start_learning()
    assert ok, text
    m.wait_state(lambda s: s.get('trial_count', 0) >= 10, 60.0)
    ok, text = c.trigger('emergency_stop')
    assert ok, text
    final = c.wait_learning(120.0)
    told = final['trial_count']
    assert final['state'] == 'ABORTED' and 'emergency_stop' in final['reason'], final
    assert 'resumes' in final['reason'] and f'after {told} trials' in final['reason'], final
    path = checkpoint_path(m.functions_file())
    assert len(open(path).read().splitlines()) == told + 1   # the header, then each trial
    # The functions in use stay; learning is refused until the fault is reset.
    ok, why = c.start_learning()
    assert not ok and 'fault latched' in why, why
    _, reset_text = c.trigger('reset_fault')
    assert reset_text == 'fault reset', reset_text
    answers = []
    assert c.spin_until(lambda: answers.append(c.start_learning()) or answers[-1][0], 10.0), \
        answers[-1]
    assert f'{told} trials replayed' in answers[-1][1], answers[-1]
    final = c.wait_learning(LEARNING_HANG_S)
    assert final['state'] == 'SUCCEEDED', final
    # The stopped trial runs again; no completed one does.
    numbers = sorted(n for lid, n, st, _ in ended.values() if lid == final['learning_id'])
    assert numbers == list(range(told + 1, final['trial_count'] + 1))
    # The trial cut off starts again on a machine put at rest: the core's learning with
    # the same resets gives the same functions, bit for bit.
    resets = {n for lid, n, st, reset in ended.values()
              if reset and lid == final['learning_id']}
    assert resets == {told + 1}, resets
    got = c.learned_functions().to_dict()
    assert got == learn_offline(TINY, ServoLoop(MachineConfig()), resets=resets)[0].to_dict()
    assert not os.path.exists(path)


def test_checkpoint_replay_is_exact_and_checked(tmp_path, tiny_reference):
    _, ref = tiny_reference
    path = str(tmp_path / 'learned_pulse.checkpoint.jsonl')
    cp = LearningCheckpoint(path, TINY, 'pulse', ref.channels)
    cp.start()
    for trial, result in ref.history[:20]:
        assert trial_from_dict(json.loads(json.dumps(trial_to_dict(trial)))) == trial
        assert result_from_dict(json.loads(json.dumps(result_to_dict(result)))) == result
        cp.append(trial, result)
    cp.close()
    with open(path, 'a') as f:
        f.write('{"trial": {"a": 0.1')   # a torn line: a crash mid-write
    fresh = Learner(TINY, ref.channels)
    n, _ = LearningCheckpoint(path, TINY, 'pulse', ref.channels).resume(fresh)
    assert n == 20 and fresh.trial_count == 20 and fresh.ask() == ref.history[20][0]
    # Other settings: nothing replayed, a new checkpoint.
    other = dataclasses.replace(TINY, coarse_iterations=5)
    n, why = LearningCheckpoint(path, other, 'pulse', ref.channels).resume(
        Learner(other, ref.channels))
    assert n == 0 and 'other settings' in why


def test_trial_through_core_pieces_matches_offline_first_trial(tiny_reference):
    # The supervisor's trial = the core's trial_program / trial_functions / evaluate_trial.
    _, ref = tiny_reference
    trial, result = ref.history[0]
    program = trial_program(trial, TINY, (0.0, 0.0))
    loop = ServoLoop(MachineConfig())
    loop.config.compensation.rise_time_s = TINY.rise_time_s
    record = loop.run(program, 'pulse', trial_functions(trial, 'pulse'))
    assert evaluate_trial(record, trial, program) == result


class _Server:
    """A service client whose requests are kept, in the order sent, to answer by hand."""

    srv_name = '/slave_controller/set_parameters_atomically'

    def __init__(self):
        self.sent = []

    def call_async(self, request):
        self.sent.append((request, Future()))   # answered by the test (set_result)
        return self.sent[-1][1]


def test_a_later_parameter_set_supersedes_one_still_retried():
    # The learning that lost its slave restores the slave's parameters; nothing answers, so
    # the restore is retried. A new learning sets its trial's parameters (on the restarted
    # slave): the restore is not sent again, so it cannot land after the trial's set.
    from cnc_friction.nodes.host.service_calls import ServiceCall, ServiceCalls
    server, calls, told = _Server(), ServiceCalls(), []
    restore = ServiceCall(server, 'restore', lambda r: told.append(('restore', r)),
                          lambda why: told.append(('restore failed', why)), timeout_s=3.0)
    calls.start(restore, supersede=True)
    calls.check(restore.deadline + 0.01)          # no answer: attempt 2
    assert [r for r, _ in server.sent] == ['restore', 'restore']
    trial = ServiceCall(server, 'trial', lambda r: told.append(('trial', r)),
                        lambda why: told.append(('trial failed', why)), timeout_s=3.0)
    calls.start(trial, supersede=True)
    assert told == [('restore failed', f'superseded by a later call of {server.srv_name}')]
    for _ in range(2):                            # the restore is never sent again
        calls.check(trial.deadline + 0.01)
    assert [r for r, _ in server.sent] == ['restore', 'restore', 'trial', 'trial', 'trial']
    server.sent[1][1].set_result('late')          # a late answer to the restore: ignored
    server.sent[-1][1].set_result('ok')
    assert calls.check(0.0) == [] and len(calls) == 0   # answered: nothing to renew
    assert told[1:] == [('trial', 'ok')]
    # Without supersede (a reset, a get), calls to the same server go on side by side. A
    # client is to be renewed when its last call that ended got no answer at all, once no
    # call uses it: not after a, since b (answered) ended later; after c.
    a = ServiceCall(server, 'get a', told.append, told.append, timeout_s=3.0)
    b = ServiceCall(server, 'get b', told.append, told.append, timeout_s=30.0)
    calls.start(a)
    calls.start(b)
    assert len(calls) == 2 and not a.done
    for _ in range(2):
        assert calls.check(a.deadline + 0.01) == []   # a retried; b not due yet
    assert calls.check(a.deadline + 0.01) == [] and a.silent   # a gave up; b still uses it
    c = ServiceCall(server, 'get c', told.append, told.append, timeout_s=3.0)
    calls.start(c)
    next(f for r, f in server.sent if r == 'get b').set_result('b')   # b's one attempt
    assert calls.check(0.0) == [] and len(calls) == 1   # c still in flight
    for _ in range(2):
        assert calls.check(c.deadline + 0.01) == []   # c retried
    # c gets no answer at all, and no call uses the client any more: renew it.
    assert calls.check(c.deadline + 0.01) == [server] and c.silent and len(calls) == 0
