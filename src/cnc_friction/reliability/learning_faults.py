"""
Faults during learning: a fault in a trial, an emergency stop, node processes killed.

Each scenario runs the small learning (testing.SMALL_LEARNING) through the graph and
compares the learned functions with the core's learning given the same interruptions.
``learning_through_killed_processes`` starts the four nodes as processes of their own
(nodes.processes) and reports what happened for its caller to judge
(test/test_learning_processes.py, and learning_processes_killed for docs/reliability.md).
"""
from __future__ import annotations

import json
import os
import threading
import time
import uuid

from .faults import fault_row
from .harness import SMALL_LEARNING, TappedGraph, until_accepted, watch_learning_trials
from ..core.learning.session import learn_offline
from ..core.runner import MachineConfig, ServoLoop
from ..nodes import init_context, PLANT, SLAVE, SUPERVISOR
from ..nodes.launch.processes import process_env, process_log, start_node_process, stop_process


def _small_learning_values() -> dict:
    from ..nodes.learning_supervisor import learning_parameter_values
    return learning_parameter_values(SMALL_LEARNING)


def _reference_learning(**interruptions):
    return learn_offline(SMALL_LEARNING, ServoLoop(MachineConfig()), **interruptions)[0]


def _start_learning(client, timeout_s: float = 30.0) -> str:
    ok, text = until_accepted(client, client.start_learning, timeout_s)
    if not ok:
        raise RuntimeError(f'start_learning refused: {text}')
    return text


def learning_fault_in_a_trial() -> dict:
    m = TappedGraph(domain_id=110 + os.getpid() % 10)
    try:
        ended = watch_learning_trials(m.client)
        slave = m.graph.slave
        step, injected = slave._step, []

        def faulty(stamp, fb):
            info = slave.status.motion.get('program_info') or {}
            if info.get('trial') == 6 and slave.servo.k == 100 and not injected:
                injected.append(True)
                fb = (fb[0] + 2e-3,) + tuple(fb[1:])
            step(stamp, fb)

        slave._step = faulty
        m.client.set_parameters('learning_supervisor', _small_learning_values())
        _start_learning(m.client)
        final = m.client.wait_learning(300.0)
        aborted = sorted(n for _, n, st, _ in ended.values() if st == 'ABORTED')
        same = (final['state'] == 'SUCCEEDED' and {**m.client.learned_functions().to_dict(),
                                                   'notes': []}
                == {**_reference_learning(invalid={6}).to_dict(), 'notes': []})
    finally:
        m.close()
    return fault_row('following error in a learning trial',
                     '2 mm of position feedback error at sample 100 of trial 6',
                     "the trial's fault stops the axes, is reset by the supervisor, the trial is "
                     'invalid (retried), the learning goes on',
                     f"trials ABORTED: {aborted}; learning {final['state']} after "
                     f"{final['trial_count']} trials; functions = the core's learning with "
                     f'trial 6 invalid, bit for bit: {same}', aborted == [6] and same)


def learning_emergency_stop() -> dict:
    m = TappedGraph(domain_id=112 + os.getpid() % 10)
    try:
        ended = watch_learning_trials(m.client)
        m.client.set_parameters('learning_supervisor', _small_learning_values())
        _start_learning(m.client)
        m.client.spin_until(lambda: m.client.supervisor_state().get('trial_count', 0) >= 10,
                            60.0)
        m.client.trigger('emergency_stop')
        stopped = m.client.wait_learning(30.0)
        told = stopped['trial_count']
        refused, why = m.client.start_learning()
        m.reset_fault()
        text = _start_learning(m.client)
        final = m.client.wait_learning(300.0)
        resets = {n for lid, n, st, r in ended.values() if r and lid == final['learning_id']}
        again = sorted(n for lid, n, st, _ in ended.values() if lid == final['learning_id'])
        same = (final['state'] == 'SUCCEEDED' and m.client.learned_functions().to_dict()
                == _reference_learning(resets=resets).to_dict())
    finally:
        m.close()
    ok = (stopped['state'] == 'ABORTED' and not refused and f'{told} trials replayed' in text
          and again[0] == told + 1 and same)
    return fault_row('emergency stop during learning', '~/emergency_stop after 10 trials',
                     'the learning stops (ABORTED, checkpoint kept); refused while latched; after '
                     '~/reset_fault it resumes without repeating a completed trial',
                     f"{stopped['state']}: {stopped['reason'][:160]}...; start while latched: "
                     f'{why}; resumed: {text[:60]}...; first trial run again: {again[0]}; '
                     f"functions = the core's learning with the same resets, bit for bit: {same}",
                     ok)


def _checkpoint_lines(path: str) -> list[dict]:
    """
    Return the told trials in a checkpoint, after its header line.

    A line cut by a kill is not one.
    """
    with open(path, encoding='utf-8') as f:
        lines = [ln for ln in f.read().split('\n')[1:] if ln.strip()]
    trials = []
    for line in lines:
        try:
            trials.append(json.loads(line))
        except ValueError:
            break
    return trials


def _checkpoint_trials(path: str) -> tuple[int, set[int]]:
    """(trials in a checkpoint, the numbers of those with an invalid result)."""
    trials = _checkpoint_lines(path)
    return len(trials), {i + 1 for i, t in enumerate(trials) if not t['result']['valid']}


def first_difference(told: list[dict], history: list) -> dict | None:
    """
    Return the first trial where the graph's told trials and the core's history differ.

    The graph's told trials are checkpoint lines, the core's history (trial, result) pairs;
    the difference shows both sides as checkpoint lines. None when one is a prefix of the
    other.
    """
    from ..core.learning.checkpoint import result_to_dict, trial_to_dict
    for n, (line, (trial, result)) in enumerate(zip(told, history), start=1):
        core = json.loads(json.dumps({'trial': trial_to_dict(trial),
                                      'result': result_to_dict(result)}))
        if line != core:
            return {'trial': n, 'graph': line, 'core': core}
    return None


def _follow_checkpoint(path: str, told: list, stop: threading.Event) -> None:
    """Keep in ``told`` the longest run of trials the checkpoint at ``path`` has held."""
    while not stop.wait(0.05):
        try:
            lines = _checkpoint_lines(path)
        except (OSError, ValueError, KeyError):
            continue
        if len(lines) > len(told):
            told[:] = lines


def learning_through_killed_processes(work_dir: str, domain_id: int | None = None,
                                      kill_delays_s: tuple = (0.0, 0.0, 0.0)) -> dict:
    """
    Run the four nodes as processes (console scripts) and kill them one at a time mid-learning.

    SIGKILL to the supervisor mid-learning and a new one resumes; then SIGKILL to the
    plant: the learning stops with a clear state, a new plant, ~/reset_fault, and it
    resumes; then the same kill with the slave. A start while a restarted node does not
    answer the supervisor yet stops in its preparation and is made again
    (``restarted_preparations``). What happened, for the caller to judge: the trials kept
    at each kill, the answers, which trials ran in which learning, and whether the
    functions equal the core's learning with the same resets (if not, the first trial that
    differs). kill_delays_s: waits (supervisor, plant, slave) after the 12 trials before
    each kill, to land the kills in other phases of a trial.
    """
    import signal

    import rclpy
    from rclpy.context import Context

    from ..client.graph import GraphClient
    from ..core.learning.checkpoint import checkpoint_path
    from ..nodes import NODE_NAMES
    from ..nodes.learning_supervisor import default_functions_file
    domain = domain_id if domain_id is not None else 20 + os.getpid() % 40
    ns = '/k' + uuid.uuid4().hex[:10]
    home = os.path.join(work_dir, 'home')
    env = process_env(domain, udp_only=True, CNC_FRICTION_HOME=home)
    # A dead plant is seen within 3 s (5 s by default); a loaded machine can stall a live
    # one for a second.
    parameters = {SLAVE: {'lock_step_feedback_timeout_s': 3.0}}
    procs, runs, out = {}, {}, {}

    def start(name):
        runs[name] = runs.get(name, 0) + 1
        procs[name] = start_node_process(name, ns, env, os.path.join(
            work_dir, f'{name}.{runs[name]}.log'), parameters.get(name))

    def kill(name):
        delay = dict(zip((SUPERVISOR, PLANT, SLAVE), kill_delays_s))[name]
        if delay > 0:
            client.spin_until(lambda: False, delay)   # states keep coming in meanwhile
        stop_process(procs[name], signal.SIGKILL)

    def plant_answers() -> bool:
        try:
            client.get_parameters(PLANT, ['clock_mode'], timeout_s=1.0)
            return True
        except TimeoutError:
            return False

    ctx = Context()
    init_context(ctx, domain_id=domain)
    client = GraphClient(ns, ctx)
    stop_tail = threading.Event()
    old_home = os.environ.get('CNC_FRICTION_HOME')
    os.environ['CNC_FRICTION_HOME'] = home   # this process reads the same files
    try:
        ended = watch_learning_trials(client)
        for name in NODE_NAMES:
            start(name)
        if not client.wait_for_graph(90.0):
            raise RuntimeError('the processes did not come up')
        path = checkpoint_path(default_functions_file(ns, 'pulse'))
        # Every told trial, for a learning that does not end as the core's: the checkpoint
        # only grows (a resume rewrites the same lines) until the learning's end removes it.
        told: list[dict] = []
        tail = threading.Thread(target=_follow_checkpoint, args=(path, told, stop_tail),
                                daemon=True)
        tail.start()

        def state():
            return client.supervisor_state(0.0)

        def wait(predicate, timeout_s, what, learning_id=None):
            """Until predicate(); a learning (learning_id) that ends meanwhile fails at once."""
            def done():
                s = state()
                if (learning_id is not None and s.get('learning_id') == learning_id
                        and s.get('state') in ('ABORTED', 'CANCELED', 'SUCCEEDED')):
                    return True
                return predicate()
            if not client.spin_until(done, timeout_s) or not predicate():
                raise TimeoutError(f'waited {timeout_s:g} s for {what}; the supervisor: '
                                   f'{json.dumps(state())[:1500]}\nnode logs:\n'
                                   + '\n'.join(f'--- {p.log_path}\n{process_log(p, 600)}'
                                               for p in procs.values()))

        def resume(timeout_s: float) -> str:
            """
            ~/start_learning until a learning gets past its preparation; the answer.

            A node just restarted may not answer the supervisor for some seconds (DDS
            discovery; the dead node's endpoints stay matched until its lease ends), and a
            learning started then stops in its preparation ("no answer from ..."), nothing
            run, the checkpoint kept: the user's remedy, starting it again, is applied here.
            """
            deadline = time.monotonic() + timeout_s
            while True:
                text = _start_learning(client, max(1.0, deadline - time.monotonic()))
                lid = client._learning_id
                wait(lambda: state().get('learning_id') == lid
                     and state().get('stage') not in ('preparing', ''),
                     max(1.0, deadline - time.monotonic()), f'learning {lid} to start')
                s = state()
                if not (s.get('state') == 'ABORTED' and s.get('stage') == 'failed'
                        and 'no answer from' in s.get('reason', '')
                        and time.monotonic() < deadline):
                    return text
                out.setdefault('restarted_preparations', []).append(s['reason'])

        # The supervisor is killed mid-learning; a new one resumes from the checkpoint.
        client.set_parameters(SUPERVISOR, _small_learning_values())
        resume(60.0)
        ids = [client._learning_id]
        wait(lambda: state().get('trial_count', 0) >= 12, 120.0, '12 trials', ids[0])
        kill(SUPERVISOR)
        told1, _ = _checkpoint_trials(path)
        out['kept_at_supervisor_kill'] = told1
        start(SUPERVISOR)
        wait(lambda: state().get('learning_id') != ids[0] and state().get('slave_seen')
             and state().get('peers_ready', {}).get(PLANT)
             and state().get('state') == 'IDLE', 60.0, 'the new supervisor')
        client.set_parameters(SUPERVISOR, _small_learning_values(), timeout_s=30.0)
        out['resume_after_supervisor'] = resume(60.0)
        ids.append(client._learning_id)

        def kill_mid_learning(name: str, after: int, key: str) -> set[int]:
            """12 more trials, SIGKILL to ``name``: the learning must stop by itself."""
            wait(lambda: state().get('trial_count', 0) >= after + 12, 120.0, '12 more trials',
                 ids[-1])
            kill(name)
            stopped = client.wait_learning(60.0, learning_id=ids[-1])
            out[f'after_{key}_kill'] = {k: stopped.get(k)
                                        for k in ('state', 'reason', 'trial_count')}
            out[f'kept_at_{key}_kill'], invalid = _checkpoint_trials(path)
            return invalid

        # The plant is killed mid-learning: stale feedback on the slave, the learning stops.
        kill_mid_learning(PLANT, told1, 'plant')
        start(PLANT)
        out['reset_fault'] = until_accepted(client, lambda: client.trigger('reset_fault', 2.0),
                                            60.0)[0]
        # The dead plant's services stay matched until its DDS lease runs out.
        client.spin_until(plant_answers, 60.0)
        out['resume_after_plant'] = resume(60.0)
        ids.append(client._learning_id)
        # The slave is killed mid-learning: no answer from it, the learning stops. Invalid
        # trials (a record cut off by the dying slave is one) are replayed as such below.
        invalid = kill_mid_learning(SLAVE, out['kept_at_plant_kill'], 'slave')
        out['invalid'] = sorted(invalid)
        start(SLAVE)
        wait(lambda: client.state(0.0).get(SLAVE, {}).get('state') == 'IDLE', 60.0,
             'the new slave')
        out['resume_after_slave'] = resume(60.0)
        final = client.wait_learning(300.0)
        ids.append(final['learning_id'])
        out['final'] = {k: final.get(k) for k in ('state', 'reason', 'trial_count')}
        out['checkpoint_left'] = os.path.exists(path)
        out['trials'] = {lid: sorted({(n, st, r) for i, n, st, r in ended.values() if i == lid})
                         for lid in ids}
        out['learning_ids'] = ids
        resets = {n for i, n, st, r in ended.values() if r}
        out['resets'] = sorted(resets)
        history: list = []
        reference = _reference_learning(resets=resets, invalid=invalid, history=history)
        out['same_as_core'] = (final['state'] == 'SUCCEEDED' and
                               client.learned_functions().to_dict() == reference.to_dict())
        if not out['same_as_core']:
            out['told_trials'], out['core_trials'] = len(told), len(history)
            out['first_difference'] = first_difference(told, history)
    finally:
        stop_tail.set()
        if old_home is None:
            os.environ.pop('CNC_FRICTION_HOME', None)
        else:
            os.environ['CNC_FRICTION_HOME'] = old_home
        client.close()
        rclpy.try_shutdown(context=ctx)
        for proc in procs.values():
            stop_process(proc)
    return out


def learning_processes_killed() -> dict:
    import tempfile
    with tempfile.TemporaryDirectory(prefix='cnc_friction_kill_') as work:
        o = learning_through_killed_processes(work)
    t1, t2, t3 = o['kept_at_supervisor_kill'], o['kept_at_plant_kill'], o['kept_at_slave_kill']
    ok = (f'{t1} trials replayed' in o['resume_after_supervisor']
          and o['after_plant_kill']['state'] == 'ABORTED'
          and 'stale_feedback' in o['after_plant_kill']['reason']
          and f'{t2} trials replayed' in o['resume_after_plant']
          and o['after_slave_kill']['state'] == 'ABORTED'
          and f'{t3} trials replayed' in o['resume_after_slave']
          and o['final']['state'] == 'SUCCEEDED' and o['same_as_core']
          and o['resets'] == [1, t1 + 1, t2 + 1, t3 + 1])
    return fault_row('processes killed during learning', 'SIGKILL to the learning_supervisor '
                     'process after 12 trials, a new one; then to the worktable_plant process, a '
                     'new one; then to the slave_controller process, a new one',
                     'resume from the checkpoint each time (a start while a node does not '
                     'answer stops in its preparation, nothing run, and the next start '
                     'resumes), no completed trial repeated, nothing '
                     'accepted lost',
                     f'supervisor killed with {t1} trials kept, a new one resumed; plant killed: '
                     f"learning {o['after_plant_kill']['state']} "
                     f"({o['after_plant_kill']['reason'][:70]}...), {t2} trials kept; starts "
                     f"stopped in preparation: {len(o.get('restarted_preparations', []))}; "
                     'slave killed: '
                     f"learning {o['after_slave_kill']['state']} "
                     f"({o['after_slave_kill']['reason'][:70]}...), {t3} trials kept; each "
                     f"resumed; {o['final']['state']} after {o['final']['trial_count']} trials; "
                     f"resets at trials {o['resets']}, invalid {o['invalid']}; functions = the "
                     f"core's learning with those, bit for bit: {o['same_as_core']}", ok)
