"""
Benchmark figures (b), bare middleware: rclpy ping-pong in one process and across two.

The ROS environment of the benchmark (a domain of its own, discovery on this host), the
executors compared, and the echo server the two-process ping-pong starts as
``python -m cnc_friction.cli.benchmark --echo-server``. rclpy is imported only when a figure
is measured. The CLI is cli.benchmark.
"""
from __future__ import annotations

import os
import subprocess
import sys
import time


def _ros_env(domain_id: int | None) -> int:
    """
    Keep the benchmark's ROS traffic on this host and in a domain of its own.

    It then neither meets other graphs (their /clock, /diagnostics) nor disturbs them. Set
    in the environment, so every context and every child process gets it. Returns the
    domain.
    """
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if domain_id is None:
        # 1..100: valid for every RMW's port mapping; the pid spreads parallel runs.
        domain_id = 1 + os.getpid() % 100
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    return domain_id


def _make_executor(name: str, context):
    if name == 'events':
        from rclpy.experimental.events_executor import EventsExecutor
        return EventsExecutor(context=context)
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=context)


def _graph_executor_name() -> str | None:
    """Return 'single' or 'events': the executor the nodes use (nodes.make_executor), if any."""
    try:
        from .. import nodes
    except ImportError:
        return None
    make = getattr(nodes, 'make_executor', None)
    if make is None:
        return None
    # Built once on a throwaway context: the choice may depend on the environment.
    with nodes.ros_context() as ctx:
        ex = make(ctx)
        name = type(ex).__name__
        ex.shutdown()
    return 'events' if 'Events' in name else 'single'


def _qos():
    from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
    return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)


def _topics(tag: str) -> tuple[str, str]:
    base = f'/cnc_friction_benchmark_{os.getpid()}_{tag}'
    return base + '/ping', base + '/pong'


def _echo_node(context, ping_topic: str, pong_topic: str):
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    node = Node('benchmark_pong', context=context)
    pub = node.create_publisher(JointState, pong_topic, _qos())
    node.create_subscription(JointState, ping_topic, pub.publish, _qos())
    return node


def _ping(context, executor, ping_topic: str, pong_topic: str, duration_s: float,
          warmup: int = 200, discovery_timeout_s: float = 10.0) -> dict:
    """Round trips per second from this side; the echo side runs elsewhere."""
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    node = Node('benchmark_ping', context=context)
    pub = node.create_publisher(JointState, ping_topic, _qos())
    state = {'n': 0, 't_start': None, 't_end': None, 'stop': False, 'last': time.monotonic()}
    msg = JointState()
    msg.name = ['x', 'y']
    msg.position = [0.0, 0.0]
    msg.velocity = [0.0, 0.0]
    msg.effort = [0.0, 0.0]

    def on_pong(m):
        state['n'] += 1
        state['last'] = time.monotonic()
        if state['n'] == warmup:
            state['t_start'] = time.perf_counter()
        if state['t_start'] is not None and time.perf_counter() - state['t_start'] >= duration_s:
            state['t_end'] = time.perf_counter()
            state['stop'] = True
            return
        pub.publish(m)

    node.create_subscription(JointState, pong_topic, on_pong, _qos())
    executor.add_node(node)
    deadline = time.monotonic() + discovery_timeout_s
    # Both directions must be matched before the first message, or it may be dropped.
    while pub.get_subscription_count() < 1 or node.count_publishers(pong_topic) < 1:
        executor.spin_once(timeout_sec=0.05)
        if time.monotonic() > deadline:
            executor.remove_node(node)
            node.destroy_node()
            raise RuntimeError('ping-pong peers did not discover each other')
    time.sleep(0.2)  # let the reverse match settle too
    pub.publish(msg)
    state['last'] = time.monotonic()
    while not state['stop']:
        executor.spin_once(timeout_sec=0.1)
        if time.monotonic() - state['last'] > 1.0:   # a lost message: start the ball again
            state['last'] = time.monotonic()
            pub.publish(msg)
    executor.remove_node(node)
    node.destroy_node()
    trips = state['n'] - warmup
    elapsed = state['t_end'] - state['t_start']
    return {'round_trips_per_s': trips / elapsed, 'round_trips': trips, 'elapsed_s': elapsed}


def ping_pong_same_process(executor_name: str, duration_s: float) -> dict:
    from ..nodes import ros_context

    with ros_context() as ctx:
        ex = _make_executor(executor_name, ctx)
        ping_topic, pong_topic = _topics(f'same_{executor_name}')
        echo = _echo_node(ctx, ping_topic, pong_topic)
        ex.add_node(echo)
        res = _ping(ctx, ex, ping_topic, pong_topic, duration_s)
        ex.remove_node(echo)
        echo.destroy_node()
        ex.shutdown()
        return res


def ping_pong_two_processes(executor_name: str, duration_s: float) -> dict:
    from ..nodes import ros_context

    ping_topic, pong_topic = _topics(f'two_{executor_name}')
    child = subprocess.Popen([sys.executable, '-m', 'cnc_friction.cli.benchmark', '--echo-server',
                              ping_topic, pong_topic, executor_name],
                             stdin=subprocess.PIPE, env=dict(os.environ))
    try:
        with ros_context() as ctx:
            ex = _make_executor(executor_name, ctx)
            res = _ping(ctx, ex, ping_topic, pong_topic, duration_s, discovery_timeout_s=20.0)
            ex.shutdown()
            return res
    finally:
        try:
            child.stdin.close()   # the echo server exits when its stdin closes
            child.wait(timeout=10)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()


def _echo_server(ping_topic: str, pong_topic: str, executor_name: str) -> int:
    """Child side of the two-process ping-pong; runs until stdin closes."""
    import threading

    from ..nodes import ros_context

    with ros_context() as ctx:
        ex = _make_executor(executor_name, ctx)
        node = _echo_node(ctx, ping_topic, pong_topic)
        ex.add_node(node)
        done = threading.Event()

        def watch_stdin():
            sys.stdin.read()
            done.set()

        threading.Thread(target=watch_stdin, daemon=True).start()
        try:
            while not done.is_set() and ctx.ok():
                ex.spin_once(timeout_sec=0.1)
        finally:
            ex.remove_node(node)
            node.destroy_node()
    return 0
