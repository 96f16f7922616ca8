"""`cnc-friction view`: a Foxglove WebSocket client gets the servo record's values live."""
import json
import os
import queue
import struct
import subprocess
import sys
import threading
import time

from cnc_friction.cli import graph_link
from cnc_friction.core.trajectory import circle, mm_min_to_m_s
from cnc_friction.nodes import ros_context
import pytest
import websocket

SUBPROTOCOL = 'foxglove.sdk.v1'
MESSAGE_DATA = 0x01   # binary opcode: subscription id (u32), log time (u64), payload
CHANNELS = {'/x/servo', '/y/servo', '/contour', '/circle_polar', '/circle_polar_reference',
            '/circle_scene', '/reversals', '/indicators', '/learning'}


@pytest.fixture
def graph(domain_id):
    mod = graph_link.graph_module()
    if mod is None:
        pytest.skip('no graph module')
    ns = f'/test_view_{os.getpid()}'
    with ros_context(domain_id) as ctx, mod.running_graph(
            ns, ctx, 30.0, parameter_overrides_by_node={
                'worktable_plant': {'publish_clock': False}}) as (_, client):
        yield ns, client


@pytest.fixture
def view(graph, domain_id, tmp_path):
    """`cnc-friction view` in a process of its own; (port, process)."""
    ns, _ = graph
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    log = tmp_path / 'view.log'
    with open(log, 'w') as err:   # a file, not a pipe: nothing can block the view on it
        proc = subprocess.Popen([sys.executable, '-m', 'cnc_friction.cli.main', 'view',
                                 '--namespace', ns, '--port', '0', '--duration-s', '600'],
                                env=env, stderr=err)
    try:
        deadline = time.monotonic() + 60.0
        while 'ws://127.0.0.1:' not in log.read_text() and proc.poll() is None \
                and time.monotonic() < deadline:
            time.sleep(0.1)
        line = log.read_text()
        assert line.startswith('view: ws://127.0.0.1:'), line
        yield int(line.split('ws://127.0.0.1:')[1].split()[0]), proc
    finally:
        proc.terminate()
        assert proc.wait(timeout=30) == 0
        assert 'view: stopped' in log.read_text(), log.read_text()


def _advertised(ws) -> dict:
    """Topic -> channel id, from the text frames the server sends after the handshake."""
    op, data = ws.recv_data()
    assert op == websocket.ABNF.OPCODE_TEXT and json.loads(data)['op'] == 'serverInfo'
    channels = {}
    while not CHANNELS <= set(channels):
        op, data = ws.recv_data()
        assert op == websocket.ABNF.OPCODE_TEXT
        msg = json.loads(data)
        assert msg['op'] == 'advertise'
        for ch in msg['channels']:
            assert ch['encoding'] == ('protobuf' if ch['topic'] == '/circle_scene' else 'json')
            channels[ch['topic']] = ch['id']
    return channels


def test_tracking_error_channel_equals_the_servo_record(graph, view):
    ns, client = graph
    port, _ = view
    ws = websocket.create_connection(f'ws://127.0.0.1:{port}', subprotocols=[SUBPROTOCOL],
                                     timeout=60)
    try:
        assert ws.subprotocol == SUBPROTOCOL
        channels = _advertised(ws)
        ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': 7, 'channelId': channels['/x/servo']}]}))
        got = queue.Queue()

        def receive():
            try:
                while True:
                    op, data = ws.recv_data()
                    if op == websocket.ABNF.OPCODE_BINARY and data[0] == MESSAGE_DATA:
                        sub, log_time = struct.unpack_from('<IQ', data, 1)
                        got.put((sub, log_time, json.loads(data[13:])))
            except (websocket.WebSocketException, OSError):
                pass

        threading.Thread(target=receive, daemon=True).start()
        # The view's node must hear the slave's samples before a motion starts (volatile).
        topic = client.node.resolve_topic_name('slave_controller/servo_samples')
        assert client.spin_until(lambda: any(
            i.node_name.startswith('cnc_friction_view')
            for i in client.node.get_subscriptions_info_by_topic(topic)), 60.0)
        program = circle(0.005, mm_min_to_m_s(1000.0))
        # Until a first motion comes through, discovery may still be under way on the
        # slave's side; the motion after it is compared in full.
        rows, times = {}, []
        for attempt in range(1, 6):
            client.run_motion(program, mode='none')
            try:
                if got.get(timeout=10)[2]['motion_id'] == f'{client.node.get_name()}-{attempt}':
                    break
            except queue.Empty:
                pass
        record, _ = client.run_motion(program, mode='dob')
        motion_id = f'{client.node.get_name()}-{attempt + 1}'
        while len(rows) < len(record):
            sub, log_time, msg = got.get(timeout=60)
            assert sub == 7
            if msg['motion_id'] == motion_id:
                rows[msg['k']] = msg
                times.append(log_time)
    finally:
        ws.close()

    assert sorted(rows) == list(range(len(record)))
    command = record.get('x', 'position_command_m')
    feedback = record.get('x', 'position_feedback_m')
    error = record.tracking_error_m('x')
    current = record.get('x', 'current_command_A')
    for k, msg in rows.items():
        assert msg['tracking_error_um'] == error[k] * 1e6
        assert msg['position_command_um'] == command[k] * 1e6
        assert msg['position_feedback_um'] == feedback[k] * 1e6
        assert msg['current_command_A'] == current[k]
        assert msg['time_s'] == k * record.sample_period_s
    # Machine time: the samples are Ts apart on the Foxglove timeline.
    assert times == sorted(times)
    assert times[-1] - times[0] == (len(record) - 1) * round(record.sample_period_s * 1e9)


def _panels(node):
    if isinstance(node, str):
        return [node]
    return _panels(node['first']) + _panels(node['second'])


def test_layout_shows_only_what_the_view_serves():
    from cnc_friction.cli import view
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(root, 'docs', 'foxglove', 'cnc_friction_layout.json'),
              encoding='utf-8') as fh:
        layout = json.load(fh)
    config = layout['configById']
    assert sorted(_panels(layout['layout'])) == sorted(config)
    served = set(view.CHANNELS) | {view.CircleScene.TOPIC}
    assert served == CHANNELS
    fields = {topic: set(spec[1]) for topic, spec in view.CHANNELS.items()}
    for panel in config.values():
        paths = [p['value'] for p in panel.get('paths', [])]
        paths += [panel[k]['value'] for k in ('xAxisPath',) if k in panel]
        for p in paths:
            topic, _, field = p.partition('.')
            assert topic in served, p
            # Free-form channels (indicators as the monitor sends them) have no fixed fields.
            assert field in fields[topic] or not fields[topic], p
        for topic in list(panel.get('topics', {})) + [panel.get('topicPath')]:
            assert topic is None or topic in served


@pytest.mark.parametrize('argv, message', [
    (['view', '--every', '0'], '--every must be >= 1'),
    (['view', '--port', '70000'], '--port must lie in [0, 65535]'),
    (['view', '--polar-reference-um', '0'], '--polar-reference-um must be > 0'),
])
def test_bad_view_arguments_exit_2(capsys, argv, message):
    from cnc_friction.cli.main import main
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and 'usage:' in err
