"""
ROS 2 nodes of the emulated open CNC: thin wrappers around the core.

* ``worktable_plant``      - the amplifiers and the X-Y worktable (core ``Worktable``);
* ``slave_controller``     - the slave computer's servo loop (core ``ServoController``);
* ``learning_supervisor``  - the host computer: test runs, learning (Figure 6), monitoring;
* ``performance_monitor``  - the friction compensation performance indicators (core
  ``indicators``) on ``/diagnostics``.

This module holds what the nodes share: node names, QoS profiles, the executor and the
Jazzy ``main`` pattern. Message layouts live in ``messages.py`` (feedback, commands, JSON
states), ``programs.py``, ``tables.py`` and ``diagnostics.py``, their serialized forms in
``cdr.py``; parameter handling in ``ros_params.py``; bring-up and a synchronous client in
``graph.py``.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

PLANT = 'worktable_plant'
SLAVE = 'slave_controller'
SUPERVISOR = 'learning_supervisor'
MONITOR = 'performance_monitor'
NODE_NAMES = (PLANT, SLAVE, SUPERVISOR, MONITOR)

# Lock step exchanges one sample and one command per servo period; a lost message would
# stall it, so RELIABLE (not sensor data's best effort). Depth covers heartbeat repeats.
LOCK_STEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
# Sample blocks and reversals: every one is needed to rebuild the record; a reader may fall
# this many messages behind (100 samples a block: 100k samples) before losing data.
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
# Latched state: a late joiner gets the last state at once.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Readers of latched topics keep a few so that quick successive states are all seen.
LATCHED_READER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)
# A program is one large message; it must arrive, and only the newest matters.
PROGRAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
# /clock as rclpy's TimeSource subscribes it (best effort, depth 1).
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)

CLOCK_MODES = ('lock_step', 'real_time')
# spin_once timeout: how quickly a spin loop notices a stop request.
SPIN_PERIOD_S = 0.1


def make_executor(context=None):
    """
    Return the executor every node and the graph client use.

    rclpy 7.1.6's EventsExecutor (C++) runs lock step about 5x faster than the
    SingleThreadedExecutor here. Checked in this rclpy: subscriptions, services, clients,
    the parameter services, timers and future done-callbacks all work when it is driven by
    ``spin_once`` in a loop; its ``spin()`` did not (its timers never fired, and a spin()
    in a background thread hung a ping-pong test), so :func:`spin` loops over
    ``spin_once``. Set CNC_FRICTION_EXECUTOR=single_threaded to fall back.
    """
    if os.environ.get('CNC_FRICTION_EXECUTOR', 'events') == 'single_threaded':
        return SingleThreadedExecutor(context=context)
    from rclpy.experimental.events_executor import EventsExecutor
    return EventsExecutor(context=context)


def spin(executor, context, stop: threading.Event | None = None) -> None:
    """
    Spin until the context shuts down or ``stop`` is set (rclpy.spin over ``spin_once``).

    ``stop`` is noticed within about SPIN_PERIOD_S.
    """
    spin_once, monotonic = executor.spin_once, time.monotonic
    timeout = SPIN_PERIOD_S / 2
    while context.ok() and not (stop is not None and stop.is_set()):
        # spin_once runs one callback; context.ok() takes a lock and costs as much as a
        # lock-step callback's dispatch, so it is checked by time, not per callback.
        until = monotonic() + timeout
        while monotonic() < until:
            spin_once(timeout_sec=timeout)


def init_context(context=None, args=None, domain_id: int | None = None,
                 signal_handler_options=None) -> None:
    """
    Call ``rclpy.init``, with discovery on this computer unless the environment says otherwise.

    Two computers: README. The middleware reads ROS_AUTOMATIC_DISCOVERY_RANGE when the
    context initialises, so it is set here, not when this package is imported; every node
    and command initialises through here, so all of them agree.
    """
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rclpy.init(args=args, context=context, domain_id=domain_id,
               signal_handler_options=signal_handler_options)


@contextlib.contextmanager
def ros_context(domain_id: int | None = None, args=None, signal_handler_options=None):
    """
    Yield a fresh rclpy Context initialised by :func:`init_context`; shut down on exit.

    Its own context, not the default one: the default cannot be initialised again once shut
    down, and a command or test may open several in turn.
    """
    from rclpy.context import Context

    context = Context()
    init_context(context, args=args, domain_id=domain_id,
                 signal_handler_options=signal_handler_options)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


def machine_file_overrides(node_class, args=None) -> tuple[list, list | None]:
    """
    Return (the arguments without ``--machine-file FILE``, that node's parameter overrides).

    The machine file (core/machine_file.py) becomes this node's parameters as for the
    one-process graph (bring_up.machine_config_overrides); a bad file exits with its reason.
    """
    import sys

    argv = list(sys.argv if args is None else args)
    if '--machine-file' not in argv:
        return argv, None
    i = argv.index('--machine-file')
    if i + 1 >= len(argv) or ('--ros-args' in argv and i > argv.index('--ros-args')):
        raise SystemExit('--machine-file needs a file, before --ros-args')
    path = argv[i + 1]
    from .launch.bring_up import _overrides, machine_config_overrides, NODE_CLASSES
    from ..core import machine_file
    from ..core.runner import MachineConfig
    try:
        config = machine_file.load(path, MachineConfig())
    except ValueError as exc:
        raise SystemExit(f'--machine-file: {exc}') from None
    name = next(n for n, c in NODE_CLASSES.items() if c is node_class)
    return argv[:i] + argv[i + 2:], _overrides(machine_config_overrides(config).get(name))


def run_node(node_class, args=None) -> None:
    """Jazzy main(): init, spin, stop on Ctrl-C or external shutdown, destroy, shut down."""
    args, overrides = machine_file_overrides(node_class, args)
    init_context(args=args)
    node = None
    try:
        node = node_class(parameter_overrides=overrides) if overrides else node_class()
        executor = make_executor(node.context)
        executor.add_node(node)
        spin(executor, node.context)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
