"""
Bad input refused: corrupted motion programs, refused parameters, services in the wrong state.

Each input must be refused with a reason and change nothing (the plant's state and sample
counter, every parameter of the node, or what the row names). Rows for docs/reliability.md.
"""
from __future__ import annotations

import math
import uuid

from .harness import (base_program, circle_mm, core_record, corrupt_trajectory, plant_state,
                      PROGRAM_CORRUPTIONS, records_equal, TappedGraph)
from ..nodes import MONITOR, PLANT, SLAVE, SUPERVISOR


def _raw_set(m: TappedGraph, node: str, parameters) -> tuple[bool, str]:
    from rcl_interfaces.srv import SetParametersAtomically
    client = m.client.node.create_client(SetParametersAtomically,
                                         f'{node}/set_parameters_atomically')
    try:
        request = SetParametersAtomically.Request(
            parameters=[p.to_parameter_msg() for p in parameters])
        result = m.client._call(client, request, 5.0).result
    finally:
        m.client.node.destroy_client(client)
    return result.successful, result.reason


def _snapshot(m: TappedGraph, node: str) -> dict:
    params = m.graph.nodes[node].get_parameters_by_prefix('')
    names = sorted(params)
    values = m.client.get_parameters(node, names)
    return {k: (list(v) if isinstance(v, (list, tuple)) else v) for k, v in values.items()}


def bad_parameter_cases():
    """(node, description, [rclpy Parameter]) - every one must be refused."""
    from rclpy.parameter import Parameter
    P, DA = Parameter, Parameter.Type.DOUBLE_ARRAY

    def pulse(ch, a_acc, a_amp, d_acc, d_dur):
        return [P(f'pulse.{ch}.amplitude.points_acceleration_m_s2', DA, a_acc),
                P(f'pulse.{ch}.amplitude.points_amplitude', DA, a_amp),
                P(f'pulse.{ch}.duration.points_acceleration_m_s2', DA, d_acc),
                P(f'pulse.{ch}.duration.points_duration', DA, d_dur)]

    return [
        (SLAVE, 'gain out of range (1e6)', [P('gains.x.position.p', value=1.0e6)]),
        (SLAVE, 'gain NaN', [P('gains.x.position.p', value=math.nan)]),
        (SLAVE, 'gain of the wrong type (string)', [P('gains.x.position.p', value='fast')]),
        (SLAVE, 'gain of the wrong type (integer)', [P('gains.x.position.p', value=80)]),
        (SLAVE, 'unknown compensation mode', [P('compensation.mode', value='magic')]),
        (SLAVE, 'a good gain with an unknown mode (atomic)',
         [P('gains.x.position.p', value=80.0), P('compensation.mode', value='magic')]),
        (SLAVE, 'read-only servo period', [P('sample_period_s', value=0.002)]),
        (SLAVE, 'read-only nominal plant', [P('nominal.x.table_mass_kg', value=30.0)]),
        (SLAVE, 'following-error limit inf', [P('safety.following_error_limit_m',
                                                value=math.inf)]),
        (SLAVE, 'pulse arrays of different lengths',
         pulse('x', [0.01, 0.1], [0.002], [0.01], [0.02])),
        (SLAVE, 'pulse amplitude NaN', pulse('y', [0.01], [math.nan], [0.01], [0.02])),
        (SLAVE, "two of a channel's four arrays",
         pulse('x_pos', [0.01], [0.002], [], [])),
        (SLAVE, 'pulse durations not increasing in acceleration',
         pulse('x_neg', [0.01], [0.002], [0.1, 0.01], [0.02, 0.01])),
        (SLAVE, 'pulse acceleration <= 0 on a log-scale GRNN',
         pulse('y_pos', [0.0, 0.1], [0.002, 0.003], [0.01], [0.02])),
        (SLAVE, 'block size 0', [P('block_size', value=0)]),
        (PLANT, 'initial position outside the stroke', [P('initial_position_m', DA, [0.5, 0.0])]),
        (PLANT, 'initial position NaN', [P('initial_position_m', DA, [math.nan, 0.0])]),
        (PLANT, 'initial position of 3 values', [P('initial_position_m', DA, [0.0, 0.0, 0.0])]),
        (PLANT, 'negative friction', [P('x.friction.coulomb_N', value=-1.0)]),
        (PLANT, 'read-only substeps', [P('substeps', value=8)]),
        (PLANT, 'read-only clock mode', [P('clock_mode', value='real_time')]),
        (PLANT, 'command timeout inf', [P('command_timeout_s', value=math.inf)]),
        (SUPERVISOR, 'unknown test motion', [P('test.motion', value='spiral')]),
        (SUPERVISOR, 'circle radius 0', [P('test.radius_m', value=0.0)]),
        (SUPERVISOR, 'a_min > a_1 (inconsistent learning settings)',
         [P('learning.a_min_m_s2', value=0.5)]),
        (SUPERVISOR, 'a_min > a_max, all four anchors at once',
         [P('learning.a_min_m_s2', value=0.2), P('learning.a_1_m_s2', value=0.15),
          P('learning.a_2_m_s2', value=0.1), P('learning.a_max_m_s2', value=0.05)]),
        (SUPERVISOR, 'monitoring time shorter than the shortest pulse',
         [P('learning.rise_time_s', value=0.01), P('learning.monitoring_time_s', value=0.015)]),
        (SUPERVISOR, 'unknown learning mode', [P('learning.mode', value='dob')]),
        (MONITOR, 'negative monitoring time', [P('monitoring_time_s', value=-1.0)]),
        (SUPERVISOR, 'J_r NaN', [P('learning.required_J_m', value=math.nan)]),
        (MONITOR, 'undeclared parameter', [P('no.such.parameter', value=1.0)]),
    ]


def run_bad_parameters(m: TappedGraph) -> list[dict]:
    rows = []
    for node, what, parameters in bad_parameter_cases():
        if any(not m.graph.nodes[node].has_parameter(p.name) for p in parameters) and \
                what != 'undeclared parameter':
            rows.append({'where': node, 'input': what, 'refused': None,
                         'reason': 'parameters not declared (skipped)', 'unchanged': None})
            continue
        before = _snapshot(m, node)
        ok, reason = _raw_set(m, node, parameters)
        rows.append({'where': node, 'input': what, 'refused': not ok, 'reason': reason,
                     'unchanged': _snapshot(m, node) == before})
    return rows


def run_bad_programs(m: TappedGraph) -> list[dict]:
    import re
    rows = []
    program = base_program()
    for kind, expected in PROGRAM_CORRUPTIONS.items():
        stamp = m.client.reset_plant(program.start_position_m)
        m.client.spin_until(lambda: m.graph.slave._sample is not None
                            and m.graph.slave._sample[0] == stamp, 5.0)
        before = plant_state(m.graph.plant)
        mid = f'{kind}-{uuid.uuid4().hex[:6]}'
        m.tap.send(corrupt_trajectory(m.tap.trajectory(program, mid, stamp), kind), mid)
        final = m.tap.wait_final(mid, 5.0)
        m.client.spin_until(lambda: False, 0.02)
        rows.append({'where': SLAVE + '/joint_trajectory', 'input': kind.replace('_', ' '),
                     'refused': final['state'] == 'ABORTED'
                     and bool(re.search(expected, final['reason'])),
                     'reason': final['reason'], 'unchanged': plant_state(m.graph.plant) == before})
    same = records_equal(m.client.run_motion(program, 'none')[0], core_record(program))[0]
    rows.append({'where': SLAVE, 'input': 'a good program after them', 'refused': None,
                 'reason': f"ran; record = the core runner's bit for bit: {same}",
                 'unchanged': same})
    return rows


def run_wrong_states(m: TappedGraph) -> list[dict]:
    """Services called when they must refuse (a fresh graph: no motion yet)."""
    c, rows = m.client, []

    def trig(service, what):
        ok, text = c.trigger(service)
        rows.append({'where': service, 'input': what, 'refused': not ok, 'reason': text,
                     'unchanged': None})

    trig('get_indicators', 'before any motion')
    c.set_parameters(SUPERVISOR, {'set_compensation.mode': 'pulse'})
    trig('set_compensation', 'mode pulse, the slave has no pulse functions')
    rows[-1]['unchanged'] = m.graph.slave.params['compensation'].mode == 'none'
    c.set_parameters(SUPERVISOR, {'set_compensation.mode': 'none'})
    trig('enable_compensation', 'nothing learned')
    trig('cancel_learning', 'no learning running')
    c.set_parameters(SUPERVISOR, {'test.radius_m': 0.005, 'test.feed_mm_min': 1000.0})
    ok, text = c.trigger('run_test')
    for service in ('run_test', 'set_compensation', 'start_learning', 'evaluate'):
        trig(service, 'while ~/run_test runs')
    c.spin_until(lambda: c.state(0.0).get(SUPERVISOR, {}).get('state')
                 in ('SUCCEEDED', 'ABORTED'), 30.0)
    program = circle_mm()
    stamp = c.reset_plant(program.start_position_m)
    m.tap.send(m.tap.trajectory(program, 'running', stamp), 'running')
    state = m.tap.send(m.tap.trajectory(base_program(), 'intruder', 0), 'intruder')
    m.tap.wait_final('running')
    same = records_equal(m.tap.wait_record('running'), core_record(program))[0]
    rows.append({'where': SLAVE + '/joint_trajectory', 'input': 'a program while another runs',
                 'refused': state['state'] == 'ABORTED', 'reason': state.get('reason', ''),
                 'unchanged': same})
    stamp = c.reset_plant(program.start_position_m)
    c.reset_plant(program.start_position_m)
    m.tap.send(m.tap.trajectory(program, 'late', stamp), 'late')
    final = m.tap.wait_final('late', 5.0)
    rows.append({'where': SLAVE + '/joint_trajectory', 'input': 'a start sample that has passed',
                 'refused': final['state'] == 'ABORTED', 'reason': final['reason'],
                 'unchanged': None})
    # A fault latched by an e-stop during a motion (its stop held for 1 s of machine time).
    c.set_slave_parameters({'safety.stop_hold_s': 1.0})
    long = circle_mm(25.0)
    stamp = c.reset_plant(long.start_position_m)
    m.tap.send(m.tap.trajectory(long, 'stopped', stamp), 'stopped')
    c.trigger('emergency_stop')
    trig('reset_fault', 'while the controlled stop runs')
    m.tap.wait_final('stopped', 30.0)
    c.spin_until(lambda: (m.graph.supervisor._slave_state or {}).get('fault'), 5.0)
    trig('start_learning', 'with a fault latched')
    m.reset_fault()
    c.set_slave_parameters({'safety.stop_hold_s': 0.05})
    return rows


def run_refusals() -> dict:
    m = TappedGraph()
    try:
        return {'services': run_wrong_states(m), 'programs': run_bad_programs(m),
                'parameters': run_bad_parameters(m)}
    finally:
        m.close()
