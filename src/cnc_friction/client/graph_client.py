"""
A synchronous host-side client of one machine's graph (its own node).

Every call spins the client's executor until its answer arrives or its timeout passes
(TimeoutError).
"""
from __future__ import annotations

import collections
from collections.abc import Iterable, Mapping
import itertools
import math
import time
import uuid

from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, SetParametersAtomically
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from ..core.compensation import PulseFunctions
from ..core.learning import LearnedFunctions
from ..core.motion import ENDED, Failed, MotionProtocol, MotionTimes, Publish, SendReset, Wait
from ..core.persistence import KeptFunctions, loads_learned
from ..core.record import ServoRecord
from ..core.strict_json import null_to_nan
from ..core.trajectory import MotionProgram
from ..nodes import (LATCHED_READER_QOS, make_executor, MONITOR, NODE_NAMES, PLANT, PROGRAM_QOS,
                     SLAVE, SUPERVISOR)
from ..nodes.launch.bring_up import _context, Graph
from ..nodes.params.ros_params import mode_value, parameter, pulse_function_values
from ..nodes.protocol import cdr, messages, programs, stamps
from ..nodes.protocol.messages import EXECUTING, FINAL_STATES, LEARNING_FINAL_STATES
from ..nodes.protocol.record_stream import RecordStream

SUPERVISOR_TRIGGERS = ('run_test', 'set_compensation', 'evaluate', 'start_learning',
                       'cancel_learning', 'enable_compensation', 'get_functions')


class GraphClient:
    """A synchronous host-side client of one machine's graph (its own node; the module's)."""

    def __init__(self, namespace: str = '', context: Context | None = None,
                 name: str | None = None):
        self.context, self._owns_context = _context(context)
        self.node = Node(name or f'graph_client_{uuid.uuid4().hex[:8]}', namespace=namespace,
                         context=self.context)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        self._ids = itertools.count(1)
        node = self.node
        self._states: dict[str, dict] = {}
        self._motion: MotionProtocol | None = None    # run_motion's, while it runs
        self._stream = RecordStream(node, self._on_slave_state, self._collect)
        node.create_subscription(String, f'{MONITOR}/indicators', self._on_indicators,
                                 LATCHED_READER_QOS)
        node.create_subscription(String, f'{SUPERVISOR}/state',
                                 lambda m: self._on_latched(SUPERVISOR, m), LATCHED_READER_QOS)
        self._pub_program = node.create_publisher(JointTrajectory, f'{SLAVE}/joint_trajectory',
                                                  PROGRAM_QOS)
        self._reset = node.create_client(Trigger, f'{PLANT}/reset')
        self._set = {n: node.create_client(SetParametersAtomically,
                                           f'{n}/set_parameters_atomically')
                     for n in NODE_NAMES}
        self._get = {n: node.create_client(GetParameters, f'{n}/get_parameters')
                     for n in NODE_NAMES}
        self._triggers = {
            'get_indicators': node.create_client(Trigger, f'{MONITOR}/get_indicators'),
            'emergency_stop': node.create_client(Trigger, f'{SLAVE}/emergency_stop'),
            'reset_fault': node.create_client(Trigger, f'{SLAVE}/reset_fault'),
        }
        for service in SUPERVISOR_TRIGGERS:
            self._triggers[service] = node.create_client(Trigger, f'{SUPERVISOR}/{service}')
        self._types: dict[tuple[str, str], int] = {}
        self._supervisor_seq = 0      # counts supervisor states, for wait_learning's progress
        # (sequence number, state) of the recent supervisor states: what a trigger started is
        # read from the states that followed it, never from the reply's text.
        self._supervisor_log: collections.deque = collections.deque(maxlen=100)
        self._learning_id: str | None = None

    # -- subscriptions -------------------------------------------------------------------------
    def _on_latched(self, key: str, msg: String) -> None:
        try:
            self._states[key] = messages.read_json(msg)
        except ValueError:
            return
        if key == SUPERVISOR:
            self._supervisor_seq += 1
            self._supervisor_log.append((self._supervisor_seq, self._states[key]))

    def _started(self, since: int, task: str, field: str, timeout_s: float) -> str | None:
        """
        Return ``field`` of the first state after number ``since`` that shows ``task`` EXECUTING.

        The supervisor's state; ``task``: what a trigger just started. None if none came in time.
        """
        def found():
            return next((s.get(field) for n, s in self._supervisor_log
                         if n > since and s.get('task') == task
                         and s.get('state') == EXECUTING and s.get(field)), None)

        self.spin_until(lambda: found() is not None, timeout_s)
        return found()

    def _on_slave_state(self, state: dict, completed) -> None:
        self._states[SLAVE] = state
        if self._motion is not None:
            self._motion.slave_state_seen(time.monotonic(), state)
        self._collect(completed)

    def _collect(self, assembly) -> None:
        if assembly is not None and self._motion is not None:
            # The assembly itself: its record is rebuilt once, when the motion is done.
            self._motion.record_arrived(time.monotonic(), assembly.motion_id, assembly)

    def _on_indicators(self, msg: String) -> None:
        try:
            ind = null_to_nan(messages.read_json(msg))
        except ValueError:
            return
        self._states[MONITOR] = ind
        if self._motion is not None:
            self._motion.indicators_arrived(time.monotonic(), str(ind.get('motion_id')), ind)

    # -- spinning ------------------------------------------------------------------------------
    def spin_until(self, predicate, timeout_s: float) -> bool:
        """Spin until ``predicate()`` is true (True) or ``timeout_s`` passes (False)."""
        end = time.monotonic() + timeout_s
        while not predicate():
            left = end - time.monotonic()
            if left <= 0.0 or not self.context.ok():
                return False
            self.executor.spin_once(timeout_sec=min(left, 0.05))
        return True

    def _call(self, client, request, timeout_s: float):
        if not self.spin_until(client.service_is_ready, timeout_s):
            raise TimeoutError(f'service {client.srv_name} is not available')
        future = client.call_async(request)
        if not self.spin_until(future.done, timeout_s):
            raise TimeoutError(f'no answer from {client.srv_name} within {timeout_s} s')
        return future.result()

    def _fq(self, topic: str) -> str:
        return self.node.resolve_topic_name(topic)

    # -- graph ---------------------------------------------------------------------------------
    def wait_for_graph(self, timeout_s: float = 10.0, nodes: Iterable[str] = NODE_NAMES) -> bool:
        """
        Return True once the named nodes are up and connected.

        Services, topics, latched states; the supervisor has seen the slave.
        """
        nodes = set(nodes)
        samples_topic = self._fq(f'{SLAVE}/servo_samples')
        namespace = self.node.get_namespace()

        def ready() -> bool:
            present = {n for n, ns in self.node.get_node_names_and_namespaces()
                       if ns == namespace}
            if not nodes <= present:
                return False
            if PLANT in nodes and not (self._reset.service_is_ready()
                                       and self._set[PLANT].service_is_ready()):
                return False
            if SLAVE in nodes:
                state = self._states.get(SLAVE, {})
                seen = state.get('connections', {})
                readers = 1 + (MONITOR in nodes)   # the slave sees us (and the monitor)
                writers = 1 + (SUPERVISOR in nodes)
                if not (self._set[SLAVE].service_is_ready()
                        and self._pub_program.get_subscription_count() > 0
                        and self.node.count_publishers(samples_topic) > 0
                        and seen.get('servo_samples_readers', 0) >= readers
                        and seen.get('reversals_readers', 0) >= readers
                        and seen.get('program_writers', 0) >= writers):
                    return False
            # The monitor listens to the slave's samples beside us.
            if MONITOR in nodes and not (self._triggers['get_indicators'].service_is_ready()
                                         and self.node.count_subscribers(samples_topic) >= 2):
                return False
            if SUPERVISOR in nodes:
                # The supervisor's own view: discovery between two processes may lag ours.
                state = self._states.get(SUPERVISOR, {})
                peers = state.get('peers_ready', {})
                if not (self._triggers['run_test'].service_is_ready() and state.get('slave_seen')
                        and all(peers.get(n) for n in (PLANT, SLAVE) if n in nodes)):
                    return False
            return True

        return self.spin_until(ready, timeout_s)

    def state(self, settle_s: float = 0.05) -> dict:
        """
        Return the latest latched states: node name -> JSON object.

        Slave motion state, supervisor state, monitor's last indicators.
        """
        self.spin_until(lambda: False, settle_s)
        return {k: dict(v) for k, v in self._states.items()}

    # -- parameters ----------------------------------------------------------------------------
    def get_parameters(self, node: str, names: Iterable[str], timeout_s: float = 5.0) -> dict:
        names = list(names)
        response = self._call(self._get[node], GetParameters.Request(names=names), timeout_s)
        out = {}
        for name, value in zip(names, response.values):
            self._types[(node, name)] = value.type
            out[name] = (None if value.type == ParameterType.PARAMETER_NOT_SET
                         else parameter_value_to_python(value))
        return out

    def set_parameters(self, node: str, values: Mapping, timeout_s: float = 5.0) -> None:
        """
        Set parameters of ``node`` atomically; ValueError with the node's reason if refused.

        Ints for double parameters are sent as doubles (the types are asked once).
        """
        values = dict(values)
        unknown = [n for n in values if (node, n) not in self._types]
        if unknown:
            self.get_parameters(node, unknown, timeout_s)
        request = SetParametersAtomically.Request(parameters=[
            parameter(n, v, self._types.get((node, n))).to_parameter_msg()
            for n, v in values.items()])
        result = self._call(self._set[node], request, timeout_s).result
        if not result.successful:
            raise ValueError(f'{node} refused the parameters: {result.reason}')

    def set_plant_parameters(self, values: Mapping, timeout_s: float = 5.0) -> None:
        self.set_parameters(PLANT, values, timeout_s)

    def set_slave_parameters(self, values: Mapping, timeout_s: float = 5.0) -> None:
        self.set_parameters(SLAVE, values, timeout_s)

    def set_compensation(self, mode: str | None = None, functions: PulseFunctions | None = None,
                         timeout_s: float = 5.0) -> None:
        """
        Set mode and/or pulse functions on the slave in one atomic set.

        Functions replace all channels; channels they lack are emptied.
        """
        values = {}
        if functions is not None:
            values.update(pulse_function_values(functions))
        if mode is not None:
            values.update(mode_value(mode))
        if values:
            self.set_slave_parameters(values, timeout_s)

    # -- the machine ---------------------------------------------------------------------------
    def reset_plant(self, position_m=None, timeout_s: float = 5.0) -> int:
        """
        Axes at rest (at ``position_m`` if given), noise re-seeded.

        Returns the stamp a program should start at: the new sample's in lock step, 0 (the
        next sample) in real time, where the plant does not wait for the program.
        """
        if position_m is not None:
            self.set_plant_parameters({'initial_position_m': [float(v) for v in position_m]},
                                      timeout_s)
        response = self._call(self._reset, Trigger.Request(), timeout_s)
        if not response.success:
            raise RuntimeError(response.message)
        return messages.start_stamp_after_reset(response.message)

    def run_motion(self, program: MotionProgram, mode: str | None = None,
                   functions: PulseFunctions | None = None, reset: bool = True,
                   timeout_s: float | None = None, contour: str | None = None
                   ) -> tuple[ServoRecord, dict]:
        """
        Execute ``program`` on the machine.

        Returns (record from the sample blocks, the monitor's indicators).

        mode / functions: set on the slave first (None: leave as they are); reset: put the
        plant at rest at the program's start with the noise re-seeded, so the motion repeats
        the core runner's ``run_motion`` exactly; contour: override of the monitor's choice
        ("circle", "path", "axis"). The steps, limits and outcome are core.motion's
        MotionProtocol's, driven here by spinning. Raises RuntimeError when the slave ends
        the motion otherwise than SUCCEEDED (or the plant refuses the reset) and TimeoutError
        when a limit passes (timeout_s, default 60 s + 20 x the program's duration; the
        slave not taking the program or going silent; the results not arriving).
        """
        motion_id = f'{self.node.get_name()}-{next(self._ids)}'
        motion = MotionProtocol(motion_id, program.duration_s, program.start_position_m,
                                reset=reset, want_record=True, want_indicators=True,
                                timeout_s=timeout_s, slave=SLAVE, plant=PLANT, monitor=MONITOR)
        action = motion.start(time.monotonic())
        left = lambda: max(0.1, motion.deadline - time.monotonic())  # noqa: E731
        self.set_compensation(mode, functions, min(10.0, left()))
        info = programs.program_info(program, motion_id)
        # The slave clears its controller states too, as the core runner does after a reset.
        info['reset'] = bool(reset)
        if contour is not None:
            info['contour'] = contour
        message = None

        def publish(stamp_ns: int) -> None:
            nonlocal message
            if message is None:
                # Serialized: as a message object the program costs more than the motion.
                message = cdr.program_to_trajectory_cdr(program, info, stamp_ns)
            self._pub_program.publish(message)

        done = self._drive(motion, action, publish, lambda: min(10.0, left()))
        return done.record.record(), done.indicators

    def send_program(self, msg: JointTrajectory | bytes, motion_id: str,
                     timeout_s: float = 10.0) -> None:
        """
        Publish a program until the slave reports the motion, without waiting for its end.

        The program is a JointTrajectory, or its serialized bytes, whose descriptor names
        ``motion_id``. A program sent before the slave has discovered this publisher is lost
        (volatile QoS), and a repeat is harmless (the slave recognises the motion id).
        TimeoutError when the slave does not listen or take it within ``timeout_s``.
        """
        # The protocol's sending step alone: resent until taken, timeout_s the only limit.
        times = MotionTimes(sends=math.ceil(timeout_s / MotionTimes.resend_s) + 1)
        motion = MotionProtocol(motion_id, 0.0, reset=False, timeout_s=timeout_s, times=times,
                                slave=SLAVE, plant=PLANT, monitor=MONITOR)
        self._drive(motion, motion.start(time.monotonic()),
                    lambda stamp_ns: self._pub_program.publish(msg), lambda: timeout_s,
                    taken=True)

    def _drive(self, motion: MotionProtocol, action, publish, reset_timeout_s,
               taken: bool = False):
        """
        Carry out the protocol's actions, spinning, until its Done (taken: the slave's report).

        Failed raises RuntimeError when the slave ended the motion, else TimeoutError; a
        refused reset, the plant's RuntimeError (no retry here).
        """
        if not self.spin_until(lambda: self._pub_program.get_subscription_count() > 0,
                               max(0.1, motion.deadline - time.monotonic())):
            raise TimeoutError(f'{SLAVE} is not listening on joint_trajectory')
        self._motion = motion      # the subscriptions tell it what they hear
        try:
            while not (taken and motion.taken):
                if isinstance(action, SendReset):
                    stamp_ns = self.reset_plant(action.position_m, reset_timeout_s())
                    action = motion.reset_answered(time.monotonic(), stamp_ns)
                elif isinstance(action, Publish):
                    publish(action.stamp_ns)
                    action = motion.tick(time.monotonic())
                elif isinstance(action, Wait):
                    if not self.context.ok():
                        raise TimeoutError(f'motion {motion.motion_id}: the context is shut down')
                    wait_s = min(action.until - time.monotonic(), 0.05)
                    self.executor.spin_once(timeout_sec=max(0.0, wait_s))
                    action = motion.tick(time.monotonic())
                elif isinstance(action, Failed):
                    if action.cancel:
                        self.cancel_motion()
                    error = RuntimeError if action.kind == ENDED else TimeoutError
                    raise error(f'motion {motion.motion_id}: {action.reason}')
                else:
                    return action
        finally:
            self._motion = None

    def cancel_motion(self) -> None:
        """Stop the running motion (an empty trajectory: the slave aborts it)."""
        self._pub_program.publish(JointTrajectory(joint_names=stamps.JOINT_NAMES))
        self.spin_until(lambda: False, 0.05)

    # -- supervisor -------------------------------------------------------------------------------
    def trigger(self, service: str, timeout_s: float = 5.0) -> tuple[bool, str]:
        """
        Call a Trigger service.

        "run_test", "set_compensation", "evaluate", "start_learning", "cancel_learning",
        "enable_compensation", "get_functions" (supervisor), "get_indicators" (monitor),
        "emergency_stop", "reset_fault" (slave).
        """
        response = self._call(self._triggers[service], Trigger.Request(), timeout_s)
        return response.success, response.message

    def supervisor_state(self, settle_s: float = 0.0) -> dict:
        self.spin_until(lambda: False, settle_s)
        return dict(self._states.get(SUPERVISOR, {}))

    def start_learning(self, timeout_s: float = 5.0) -> tuple[bool, str]:
        """
        Call ~/start_learning: (started, message).

        The message names the learning id wait_learning waits for. Settings: the supervisor's
        learning.* parameters.
        """
        since = self._supervisor_seq
        ok, text = self.trigger('start_learning', timeout_s)
        if ok:
            self._learning_id = self._started(since, 'learning', 'learning_id', timeout_s)
        return ok, text

    def cancel_learning(self, timeout_s: float = 5.0) -> tuple[bool, str]:
        """~/cancel_learning: the learning stops after its current trial (CANCELED)."""
        return self.trigger('cancel_learning', timeout_s)

    def enable_compensation(self, timeout_s: float = 5.0) -> tuple[bool, str]:
        """~/enable_compensation: the learned functions and the learning mode to the slave."""
        return self.trigger('enable_compensation', timeout_s)

    def wait_learning(self, timeout_s: float = 3600.0, on_progress=None,
                      learning_id: str | None = None) -> dict:
        """
        Wait until a learning ends; return its final supervisor state.

        The final state: SUCCEEDED, ABORTED or CANCELED. learning_id: default the one this client
        started last, else the one the state shows. on_progress(state) is called with every new
        state meanwhile. TimeoutError when timeout_s passes.
        """
        wanted = learning_id or self._learning_id
        seen = -1

        def finished() -> bool:
            nonlocal seen, wanted
            state = self._states.get(SUPERVISOR, {})
            if wanted is None and state.get('task') == 'learning':
                wanted = state.get('learning_id')
            if on_progress is not None and self._supervisor_seq != seen:
                seen = self._supervisor_seq
                if state:
                    on_progress(dict(state))
            return (wanted is not None and state.get('learning_id') == wanted
                    and state.get('task') == 'learning'
                    and state.get('state') in LEARNING_FINAL_STATES)

        if not self.spin_until(finished, timeout_s):
            raise TimeoutError(f"learning {wanted or '(none seen)'} did not end within "
                               f'{timeout_s} s')
        return dict(self._states[SUPERVISOR])

    def kept_functions(self, timeout_s: float = 5.0) -> KeptFunctions | None:
        """
        Return the functions the supervisor has in use, with their mode and date (None: none).

        Asked over ``~/get_functions``, never read from a file: the supervisor may run on
        another computer. The answer is checked as a file is (checksum, version, axes).
        """
        response = self._call(self._triggers['get_functions'], Trigger.Request(), timeout_s)
        if not response.success:
            return None   # none in use (the message says why, e.g. a refused file)
        return loads_learned(response.message, path=f'{SUPERVISOR}/get_functions')

    def learned_functions(self, timeout_s: float = 5.0) -> LearnedFunctions | None:
        """Return the LearnedFunctions the supervisor has in use (None: none; kept_functions)."""
        kept = self.kept_functions(timeout_s)
        return None if kept is None else kept.learned

    def evaluate(self, wait: bool = True, timeout_s: float = 300.0) -> dict:
        """
        Call ~/evaluate: the test motion, J against J_r.

        With wait, the final state (``learning_necessary``, ``last_J_um``, ``indicators``);
        RuntimeError when refused.
        """
        end = time.monotonic() + timeout_s
        since = self._supervisor_seq
        ok, text = self.trigger('evaluate', timeout_s)
        if not ok:
            raise RuntimeError(f'evaluate refused: {text}')
        motion_id = self._started(since, 'evaluate', 'motion_id',
                                  max(0.0, end - time.monotonic()))
        if motion_id is None:
            raise TimeoutError(f'no state of the evaluation from {SUPERVISOR}')
        if not wait:
            return self.supervisor_state()

        def done() -> bool:
            s = self._states.get(SUPERVISOR, {})
            return (s.get('motion_id') == motion_id and s.get('task') == 'evaluate'
                    and s.get('state') in FINAL_STATES)

        if not self.spin_until(done, max(0.0, end - time.monotonic())):
            raise TimeoutError(f'evaluate {motion_id} did not end within {timeout_s} s')
        return dict(self._states[SUPERVISOR])

    def close(self) -> None:
        try:
            self.executor.remove_node(self.node)
        except Exception:
            pass
        self.node.destroy_node()
        Graph._shutdown_executor(self.executor)
        if self._owns_context:
            rclpy.try_shutdown(context=self.context)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
