"""
The four nodes as separate processes, driven from this process by a GraphClient.

Their console scripts, as `ros2 run` would start them; the same numbers as the core.

The processes run on their own ROS domain with discovery kept on localhost, under a unique
namespace, and are always stopped at the end.
"""
import os
from pathlib import Path
import uuid

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from cnc_friction.client.graph import GraphClient  # noqa: E402
from cnc_friction.core import indicators as core_indicators  # noqa: E402
from cnc_friction.core import trajectory  # noqa: E402
from cnc_friction.core.compensation import PulseFunctions  # noqa: E402
from cnc_friction.core.runner import MachineConfig, run_motion  # noqa: E402
from cnc_friction.nodes import NODE_NAMES, ros_context  # noqa: E402
from cnc_friction.nodes.launch.processes import (process_env, process_log,  # noqa: E402
                                                 start_node_process, stop_processes)
import pytest  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
CIRCLE = trajectory.circle(0.005, trajectory.mm_min_to_m_s(1000.0))
START_TIMEOUT_S = 45.0


def core_indicators_of(mode, functions=None):
    record = run_motion(CIRCLE, MachineConfig(), mode, functions)
    return record, core_indicators.motion_indicators(
        record, 0.2, 'circle', CIRCLE.metadata['center_m'], CIRCLE.metadata['radius_m'])


@pytest.fixture
def processes(tmp_path, domain_id):
    domain = domain_id
    namespace = '/p' + uuid.uuid4().hex[:10]
    env = process_env(domain)
    procs = {}
    try:
        for name in NODE_NAMES:
            procs[name] = start_node_process(name, namespace, env, str(tmp_path / f'{name}.log'))
        yield domain, namespace, procs, tmp_path
    finally:
        stop_processes(procs.values())


def _logs(procs, logs) -> str:
    out = []
    for name, proc in procs.items():
        status = 'running' if proc.poll() is None else f'exited {proc.poll()}'
        out.append(f'--- {name} ({status})\n{process_log(proc)}')
    return '\n'.join(out)


def test_nodes_as_processes_give_the_core_numbers(processes):
    domain, namespace, procs, logs = processes
    with ros_context(domain) as ctx:
        client = GraphClient(namespace, ctx)
        try:
            _run(client, procs)
        except Exception as exc:
            raise AssertionError(f'{exc}\nnode logs:\n{_logs(procs, logs)}') from exc
        finally:
            client.close()


def _run(client, procs):
    assert client.wait_for_graph(START_TIMEOUT_S), 'graph did not come up'
    functions = PulseFunctions.constant(0.002, 0.02)
    rates = {}
    for mode, fns in (('none', None), ('pulse', functions)):
        record, ind = client.run_motion(CIRCLE, mode=mode, functions=fns)
        core_record, core_ind = core_indicators_of(mode, fns)
        for name, column in core_record.columns.items():
            assert (record.columns[name] == column).all(), name
        assert record.reversals == core_record.reversals
        for key, value in core_ind.items():
            if not key.endswith('per_reversal'):
                assert ind[key] == pytest.approx(value, abs=1e-9, nan_ok=True), key
        rates[mode] = client.state()['slave_controller']['samples_per_s']
    print(f'\nlock-step servo rate across processes: {rates}')

    # The supervisor's chain (parameters, reset, program, monitor) across processes.
    client.set_parameters('learning_supervisor', {'test.radius_m': 0.005,
                                                  'test.feed_mm_min': 1000.0})
    client.set_compensation('none')
    ok, text = client.trigger('run_test')
    assert ok, text
    assert client.spin_until(lambda: client.state(0.0).get('learning_supervisor', {})
                             .get('state') in ('SUCCEEDED', 'ABORTED'), 30.0)
    state = client.state()['learning_supervisor']
    assert state['state'] == 'SUCCEEDED', state
    _, core_none = core_indicators_of('none')
    for key, value in state['indicators'].items():
        assert value == pytest.approx(core_none[key], abs=1e-9), key
    for name, proc in procs.items():
        assert proc.poll() is None, f'{name} exited'
