"""Bring-up of the node graph in one process, and a synchronous client for it.

    graph = bring_up(namespace="/cnc1")            # four nodes, one executor, one thread
    with GraphClient("/cnc1") as client:
        client.wait_for_graph(10.0)
        record, ind = client.run_motion(circle(0.005, mm_min_to_m_s(1000)), mode="none")
    graph.shutdown()

    with running_graph("/cnc1") as (graph, client):   # the same, ready, closed on exit
        ...

The client works the same against nodes started as separate processes (scripts/*). It has
its own node and executor and spins only inside its calls, so it can be used from any
thread that owns it; every call has a timeout and raises TimeoutError when it passes.
"""
from __future__ import annotations

import atexit
import collections
import contextlib
import itertools
import threading
import time
import uuid
import weakref
from collections.abc import Iterable, Mapping

import rclpy
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, SetParametersAtomically
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from ..core.compensation import PulseFunctions
from ..core.learning import LearnedFunctions
from ..core.persistence import PersistenceError, load_learned
from ..core.record import ServoRecord
from ..core.strict_json import null_to_nan
from ..core.trajectory import MotionProgram
from . import (LATCHED_READER_QOS, MONITOR, NODE_NAMES, PLANT, PROGRAM_QOS, PROGRAM_RESEND_S,
               SLAVE, SUPERVISOR, init_context, make_executor, spin_until)
from . import messages
from .learning_supervisor import LearningSupervisor
from .messages import ABORTED, EXECUTING, FINAL_STATES, LEARNING_FINAL_STATES, SUCCEEDED
from .performance_monitor import PerformanceMonitor
from .record_stream import RecordStream
from .ros_params import parameter, pulse_function_values
from .slave_controller import SlaveController
from .worktable_plant import WorktablePlant

SUPERVISOR_TRIGGERS = ("run_test", "set_compensation", "evaluate", "start_learning",
                       "cancel_learning", "enable_compensation")

NODE_CLASSES = {PLANT: WorktablePlant, SLAVE: SlaveController, SUPERVISOR: LearningSupervisor,
                MONITOR: PerformanceMonitor}


def _context(context: Context | None) -> tuple[Context, bool]:
    """(context, whether we initialised it and so must shut it down)."""
    if context is None:
        context = rclpy.get_default_context()
    if context.ok():
        return context, False
    init_context(context)
    return context, True


_LIVE_GRAPHS: "weakref.WeakSet[Graph]" = weakref.WeakSet()


@atexit.register
def _shutdown_live_graphs() -> None:
    # A graph thread still inside the C++ executor at interpreter exit aborts the process.
    for graph in list(_LIVE_GRAPHS):
        graph.shutdown()


class Graph:
    """The four nodes on one executor, spun by a background thread."""

    def __init__(self, nodes: dict, executor, context: Context, owns_context: bool,
                 node_kwargs: dict | None = None):
        self.nodes = nodes
        self.executor = executor
        self.context = context
        self._owns_context = owns_context
        self._node_kwargs = dict(node_kwargs or {})
        self.error: BaseException | None = None
        self._start_thread()
        _LIVE_GRAPHS.add(self)

    def _start_thread(self) -> None:
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="cnc_friction_graph",
                                        daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            spin_until(self.executor, self.context, self._stop)
        except rclpy.executors.ExternalShutdownException:
            pass
        except BaseException as exc:   # kept for the owner; a dead graph must not hang it
            self.error = exc

    @property
    def plant(self) -> WorktablePlant:
        return self.nodes[PLANT]

    @property
    def slave(self) -> SlaveController:
        return self.nodes[SLAVE]

    @property
    def supervisor(self) -> LearningSupervisor:
        return self.nodes[SUPERVISOR]

    @property
    def monitor(self) -> PerformanceMonitor:
        return self.nodes[MONITOR]

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def shutdown(self) -> None:
        """Stop spinning, destroy the nodes; shut the context down if bring_up made it."""
        if not self.nodes:
            return
        _LIVE_GRAPHS.discard(self)
        self._stop.set()
        self._thread.join(timeout=5.0)
        for node in self.nodes.values():
            try:
                self.executor.remove_node(node)
            except Exception:
                pass
            node.destroy_node()
        self.nodes = {}
        self._shutdown_executor(self.executor)
        if self._owns_context:
            rclpy.try_shutdown(context=self.context)

    def restart_node(self, name: str, parameter_overrides: Mapping | None = None):
        """Destroy one node and start a new one of the same class and arguments (a node
        restart, e.g. of the supervisor in the middle of a learning); returns the new node.

        The graph stops spinning meanwhile. The executor stays: the EventsExecutor queues
        the events of messages that arrive while it does not spin, a new one would never
        hear of them (lock step would then lag one sample behind for good)."""
        if name not in self.nodes:
            raise ValueError(f"unknown node {name!r}; the graph has {sorted(self.nodes)}")
        self._stop.set()
        self._thread.join(timeout=5.0)
        old = self.nodes[name]
        try:
            self.executor.remove_node(old)
        except Exception:
            pass
        old.destroy_node()
        kwargs = dict(self._node_kwargs.get(name, {"context": self.context}))
        if parameter_overrides is not None:
            kwargs["parameter_overrides"] = _overrides(parameter_overrides)
        self.nodes[name] = NODE_CLASSES[name](**kwargs)
        self.executor.add_node(self.nodes[name])
        self._start_thread()
        return self.nodes[name]

    @staticmethod
    def _shutdown_executor(executor) -> None:
        # Releases the executor's hold on the node handles, so a node of the same name can
        # be created again in this context.
        try:
            executor.shutdown()
        except Exception:
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.shutdown()


def _keep_last(table: dict, n: int = 50) -> None:
    # The client also sees other hosts' motions; keep only the recent ones.
    while len(table) > n:
        del table[next(iter(table))]


def _overrides(values: Mapping | None) -> list:
    return [parameter(name, value) for name, value in (values or {}).items()]


def bring_up(namespace: str = "", context: Context | None = None,
             parameter_overrides_by_node: Mapping[str, Mapping] | None = None,
             params_files: Iterable[str] | None = None,
             clock_mode: str = "lock_step") -> Graph:
    """Start plant, slave, supervisor and monitor in this process under ``namespace``.

    parameter_overrides_by_node: node name -> {parameter: value} (doubles as floats);
    params_files: ROS parameter YAML files given to every node (config/*.yaml);
    clock_mode: the plant's (and the slave's, for its stale-feedback check), unless the
    overrides set it.
    """
    context, owns = _context(context)
    overrides = {name: dict(v) for name, v in (parameter_overrides_by_node or {}).items()}
    unknown = set(overrides) - set(NODE_CLASSES)
    if unknown:
        raise ValueError(f"unknown nodes {sorted(unknown)}; expected {list(NODE_CLASSES)}")
    overrides.setdefault(PLANT, {}).setdefault("clock_mode", clock_mode)
    overrides.setdefault(SLAVE, {}).setdefault("clock_mode", overrides[PLANT]["clock_mode"])
    cli_args = None
    files = list(params_files or [])
    if files:
        cli_args = ["--ros-args"] + [a for f in files for a in ("--params-file", str(f))]
    executor = make_executor(context)
    nodes = {}
    kwargs = {}
    try:
        for name, cls in NODE_CLASSES.items():
            kwargs[name] = dict(context=context, namespace=namespace,
                                parameter_overrides=_overrides(overrides.get(name)),
                                cli_args=cli_args)
            node = cls(**kwargs[name])
            nodes[name] = node
            executor.add_node(node)
    except BaseException:
        for node in nodes.values():
            node.destroy_node()
        if owns:
            rclpy.try_shutdown(context=context)
        raise
    return Graph(nodes, executor, context, owns, kwargs)


@contextlib.contextmanager
def running_graph(namespace: str = "", context: Context | None = None,
                  timeout_s: float = 20.0, **bring_up_kwargs):
    """``bring_up`` and a ``GraphClient`` on it, ready (``wait_for_graph``); both closed on
    exit. Yields (graph, client); TimeoutError when the graph does not come up in time."""
    graph = bring_up(namespace, context, **bring_up_kwargs)
    try:
        client = GraphClient(namespace, context)
        try:
            if not client.wait_for_graph(timeout_s):
                raise TimeoutError(f"the graph in {namespace or '/'} did not come up within "
                                   f"{timeout_s:g} s")
            yield graph, client
        finally:
            client.close()
    finally:
        graph.shutdown()


class GraphClient:
    """A synchronous host-side client of one machine's graph (its own node).

    Methods spin the client's executor until their answer arrives or the timeout passes.
    """

    def __init__(self, namespace: str = "", context: Context | None = None,
                 name: str | None = None):
        self.context, self._owns_context = _context(context)
        self.node = Node(name or f"graph_client_{uuid.uuid4().hex[:8]}", namespace=namespace,
                         context=self.context)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        self._ids = itertools.count(1)
        node = self.node
        self._states: dict[str, dict] = {}
        self._slave_states: dict[str, dict] = {}      # motion id -> latest state
        self._indicators: dict[str, dict] = {}        # motion id -> monitor's indicators
        self._records: dict[str, messages.MotionAssembly] = {}
        self._stream = RecordStream(node, self._on_slave_state, self._collect)
        node.create_subscription(String, f"{MONITOR}/indicators", self._on_indicators,
                                 LATCHED_READER_QOS)
        node.create_subscription(String, f"{SUPERVISOR}/state",
                                 lambda m: self._on_latched(SUPERVISOR, m), LATCHED_READER_QOS)
        self._pub_program = node.create_publisher(JointTrajectory, f"{SLAVE}/joint_trajectory",
                                                  PROGRAM_QOS)
        self._reset = node.create_client(Trigger, f"{PLANT}/reset")
        self._set = {n: node.create_client(SetParametersAtomically,
                                           f"{n}/set_parameters_atomically")
                     for n in NODE_NAMES}
        self._get = {n: node.create_client(GetParameters, f"{n}/get_parameters")
                     for n in NODE_NAMES}
        self._triggers = {
            "get_indicators": node.create_client(Trigger, f"{MONITOR}/get_indicators"),
            "emergency_stop": node.create_client(Trigger, f"{SLAVE}/emergency_stop"),
            "reset_fault": node.create_client(Trigger, f"{SLAVE}/reset_fault"),
        }
        for service in SUPERVISOR_TRIGGERS:
            self._triggers[service] = node.create_client(Trigger, f"{SUPERVISOR}/{service}")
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
        """``field`` of the first supervisor state after number ``since`` that shows
        ``task`` EXECUTING (the task a trigger just started), None if none came in time."""
        def found():
            return next((s.get(field) for n, s in self._supervisor_log
                         if n > since and s.get("task") == task
                         and s.get("state") == EXECUTING and s.get(field)), None)

        self.spin_until(lambda: found() is not None, timeout_s)
        return found()

    def _on_slave_state(self, state: dict, completed) -> None:
        self._states[SLAVE] = state
        self._slave_states[str(state.get("motion_id"))] = state
        _keep_last(self._slave_states)
        self._collect(completed)

    def _collect(self, assembly) -> None:
        if assembly is not None:
            self._records[assembly.motion_id] = assembly
            _keep_last(self._records)

    def _on_indicators(self, msg: String) -> None:
        try:
            ind = null_to_nan(messages.read_json(msg))
        except ValueError:
            return
        self._states[MONITOR] = ind
        self._indicators[str(ind.get("motion_id"))] = ind
        _keep_last(self._indicators)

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
            raise TimeoutError(f"service {client.srv_name} is not available")
        future = client.call_async(request)
        if not self.spin_until(future.done, timeout_s):
            raise TimeoutError(f"no answer from {client.srv_name} within {timeout_s} s")
        return future.result()

    def _fq(self, topic: str) -> str:
        return self.node.resolve_topic_name(topic)

    # -- graph ---------------------------------------------------------------------------------
    def wait_for_graph(self, timeout_s: float = 10.0, nodes: Iterable[str] = NODE_NAMES) -> bool:
        """True once the named nodes are up and connected (services, topics, latched states;
        the supervisor has seen the slave)."""
        nodes = set(nodes)
        samples_topic = self._fq(f"{SLAVE}/servo_samples")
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
                seen = state.get("connections", {})
                readers = 1 + (MONITOR in nodes)   # the slave sees us (and the monitor)
                writers = 1 + (SUPERVISOR in nodes)
                if not (self._set[SLAVE].service_is_ready()
                        and self._pub_program.get_subscription_count() > 0
                        and self.node.count_publishers(samples_topic) > 0
                        and seen.get("servo_samples_readers", 0) >= readers
                        and seen.get("reversals_readers", 0) >= readers
                        and seen.get("program_writers", 0) >= writers):
                    return False
            # The monitor listens to the slave's samples beside us.
            if MONITOR in nodes and not (self._triggers["get_indicators"].service_is_ready()
                                         and self.node.count_subscribers(samples_topic) >= 2):
                return False
            if SUPERVISOR in nodes and not (self._triggers["run_test"].service_is_ready() and
                                            self._states.get(SUPERVISOR, {}).get("slave_seen")):
                return False
            return True

        return self.spin_until(ready, timeout_s)

    def state(self, settle_s: float = 0.05) -> dict:
        """The latest latched states: node name -> JSON object (slave motion state,
        supervisor state, monitor's last indicators)."""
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
        """Set parameters of ``node`` atomically; ValueError with the node's reason if refused.

        Ints for double parameters are sent as doubles (the types are asked once)."""
        values = dict(values)
        unknown = [n for n in values if (node, n) not in self._types]
        if unknown:
            self.get_parameters(node, unknown, timeout_s)
        request = SetParametersAtomically.Request(parameters=[
            parameter(n, v, self._types.get((node, n))).to_parameter_msg()
            for n, v in values.items()])
        result = self._call(self._set[node], request, timeout_s).result
        if not result.successful:
            raise ValueError(f"{node} refused the parameters: {result.reason}")

    def set_plant_parameters(self, values: Mapping, timeout_s: float = 5.0) -> None:
        self.set_parameters(PLANT, values, timeout_s)

    def set_slave_parameters(self, values: Mapping, timeout_s: float = 5.0) -> None:
        self.set_parameters(SLAVE, values, timeout_s)

    def set_compensation(self, mode: str | None = None, functions: PulseFunctions | None = None,
                         timeout_s: float = 5.0) -> None:
        """Mode and/or pulse functions on the slave in one atomic set (functions replace all
        channels; channels they lack are emptied)."""
        values = {}
        if functions is not None:
            values.update(pulse_function_values(functions))
        if mode is not None:
            values["compensation.mode"] = mode
        if values:
            self.set_slave_parameters(values, timeout_s)

    # -- the machine ---------------------------------------------------------------------------
    def reset_plant(self, position_m=None, timeout_s: float = 5.0) -> int:
        """Axes at rest (at ``position_m`` if given), noise re-seeded.

        Returns the stamp a program should start at: the new sample's in lock step, 0 (the
        next sample) in real time, where the plant does not wait for the program."""
        if position_m is not None:
            self.set_plant_parameters({"initial_position_m": [float(v) for v in position_m]},
                                      timeout_s)
        response = self._call(self._reset, Trigger.Request(), timeout_s)
        if not response.success:
            raise RuntimeError(response.message)
        return messages.start_stamp_after_reset(response.message)

    def run_motion(self, program: MotionProgram, mode: str | None = None,
                   functions: PulseFunctions | None = None, reset: bool = True,
                   timeout_s: float | None = None, contour: str | None = None
                   ) -> tuple[ServoRecord, dict]:
        """Execute ``program`` on the machine; (record from the sample blocks, the monitor's
        indicators).

        mode / functions: set on the slave first (None: leave as they are); reset: put the
        plant at rest at the program's start with the noise re-seeded, so the motion repeats
        the core runner's ``run_motion`` exactly; contour: override of the monitor's choice
        ("circle", "path", "axis"). Raises RuntimeError when the slave aborts the motion and
        TimeoutError when ``timeout_s`` (default 60 s + 20 x the program's duration) passes.
        """
        if timeout_s is None:
            timeout_s = 60.0 + 20.0 * program.duration_s
        end = time.monotonic() + timeout_s
        left = lambda: max(0.1, end - time.monotonic())  # noqa: E731
        self.set_compensation(mode, functions, min(10.0, left()))
        stamp_ns = 0
        if reset:
            stamp_ns = self.reset_plant(program.start_position_m, min(10.0, left()))
        motion_id = f"{self.node.get_name()}-{next(self._ids)}"
        info = messages.program_info(program, motion_id)
        # The slave clears its controller states too, as the core runner does after a reset.
        info["reset"] = bool(reset)
        if contour is not None:
            info["contour"] = contour
        # Serialized: as a message object the program costs more than the motion.
        self.send_program(messages.program_to_trajectory_cdr(program, info, stamp_ns),
                          motion_id, min(10.0, left()))

        def final() -> bool:
            s = self._slave_states.get(motion_id)
            return s is not None and s.get("state") in FINAL_STATES

        if not self.spin_until(final, left()):
            raise TimeoutError(f"motion {motion_id} did not finish within {timeout_s} s")
        state = self._slave_states[motion_id]
        if state["state"] == ABORTED:
            raise RuntimeError(f"motion {motion_id} aborted: {state.get('reason', '')}")
        if state["state"] != SUCCEEDED:
            raise RuntimeError(f"motion {motion_id} ended {state['state']}: "
                               f"{state.get('reason', '')}")
        if not self.spin_until(lambda: motion_id in self._records and
                               motion_id in self._indicators, left()):
            missing = "the sample blocks" if motion_id not in self._records else \
                "the monitor's indicators"
            raise TimeoutError(f"motion {motion_id}: {missing} did not arrive")
        record = self._records.pop(motion_id).record()
        self._slave_states.pop(motion_id, None)
        return record, self._indicators.pop(motion_id)

    def send_program(self, msg: JointTrajectory | bytes, motion_id: str,
                     timeout_s: float = 10.0) -> None:
        """Publish a program (a JointTrajectory, or its serialized bytes, whose descriptor
        names ``motion_id``) until the slave reports the motion, without waiting for its end:
        a program sent before the slave has discovered this publisher is lost (volatile QoS),
        and a repeat is harmless (the slave recognises the motion id). TimeoutError when the
        slave does not listen or take it within ``timeout_s``."""
        end = time.monotonic() + timeout_s
        if not self.spin_until(lambda: self._pub_program.get_subscription_count() > 0,
                               timeout_s):
            raise TimeoutError(f"{SLAVE} is not listening on joint_trajectory")
        while True:
            self._pub_program.publish(msg)
            if self.spin_until(lambda: motion_id in self._slave_states,
                               min(PROGRAM_RESEND_S, max(0.0, end - time.monotonic()))):
                return
            if time.monotonic() >= end:
                raise TimeoutError(f"{SLAVE} did not take program {motion_id}")

    def cancel_motion(self) -> None:
        """Stop the running motion (an empty trajectory: the slave aborts it)."""
        self._pub_program.publish(JointTrajectory(joint_names=messages.JOINT_NAMES))
        self.spin_until(lambda: False, 0.05)

    # -- supervisor --------------------------------------------------------------------------------
    def trigger(self, service: str, timeout_s: float = 5.0) -> tuple[bool, str]:
        """Call a Trigger service: "run_test", "set_compensation", "evaluate",
        "start_learning", "cancel_learning", "enable_compensation" (supervisor),
        "get_indicators" (monitor), "emergency_stop", "reset_fault" (slave)."""
        response = self._call(self._triggers[service], Trigger.Request(), timeout_s)
        return response.success, response.message

    def supervisor_state(self, settle_s: float = 0.0) -> dict:
        self.spin_until(lambda: False, settle_s)
        return dict(self._states.get(SUPERVISOR, {}))

    def start_learning(self, timeout_s: float = 5.0) -> tuple[bool, str]:
        """~/start_learning: (started, message); the message names the learning id
        wait_learning waits for. Settings: the supervisor's learning.* parameters."""
        since = self._supervisor_seq
        ok, text = self.trigger("start_learning", timeout_s)
        if ok:
            self._learning_id = self._started(since, "learning", "learning_id", timeout_s)
        return ok, text

    def cancel_learning(self, timeout_s: float = 5.0) -> tuple[bool, str]:
        """~/cancel_learning: the learning stops after its current trial (CANCELED)."""
        return self.trigger("cancel_learning", timeout_s)

    def enable_compensation(self, timeout_s: float = 5.0) -> tuple[bool, str]:
        """~/enable_compensation: the learned functions and the learning mode to the slave."""
        return self.trigger("enable_compensation", timeout_s)

    def wait_learning(self, timeout_s: float = 3600.0, on_progress=None,
                      learning_id: str | None = None) -> dict:
        """Wait until a learning ends; its final supervisor state (SUCCEEDED, ABORTED or
        CANCELED). learning_id: default the one this client started last, else the one
        the state shows. on_progress(state) is called with every new state meanwhile.
        TimeoutError when timeout_s passes."""
        wanted = learning_id or self._learning_id
        seen = -1

        def finished() -> bool:
            nonlocal seen, wanted
            state = self._states.get(SUPERVISOR, {})
            if wanted is None and state.get("task") == "learning":
                wanted = state.get("learning_id")
            if on_progress is not None and self._supervisor_seq != seen:
                seen = self._supervisor_seq
                if state:
                    on_progress(dict(state))
            return (wanted is not None and state.get("learning_id") == wanted
                    and state.get("task") == "learning"
                    and state.get("state") in LEARNING_FINAL_STATES)

        if not self.spin_until(finished, timeout_s):
            raise TimeoutError(f"learning {wanted or '(none seen)'} did not end within "
                               f"{timeout_s} s")
        return dict(self._states[SUPERVISOR])

    def learned_functions(self, timeout_s: float = 5.0) -> LearnedFunctions | None:
        """The functions the supervisor has in use (None: none), read from the file its
        state names; a file that changed since (another learned_at) is an error."""
        if not self.spin_until(lambda: SUPERVISOR in self._states, timeout_s):
            raise TimeoutError(f"no state from {SUPERVISOR}")
        state = self._states[SUPERVISOR]
        if not state.get("functions_learned_at"):
            return None
        kept = load_learned(state["functions_file"])
        if kept.learned_at != state["functions_learned_at"]:
            raise PersistenceError(f"{state['functions_file']} was learned at "
                                   f"{kept.learned_at}, the supervisor uses functions learned "
                                   f"at {state['functions_learned_at']}")
        return kept.learned

    def evaluate(self, wait: bool = True, timeout_s: float = 300.0) -> dict:
        """~/evaluate: the test motion, J against J_r. With wait, the final state
        (``learning_necessary``, ``last_J_um``, ``indicators``); RuntimeError when refused."""
        end = time.monotonic() + timeout_s
        since = self._supervisor_seq
        ok, text = self.trigger("evaluate", timeout_s)
        if not ok:
            raise RuntimeError(f"evaluate refused: {text}")
        motion_id = self._started(since, "evaluate", "motion_id",
                                  max(0.0, end - time.monotonic()))
        if motion_id is None:
            raise TimeoutError(f"no state of the evaluation from {SUPERVISOR}")
        if not wait:
            return self.supervisor_state()

        def done() -> bool:
            s = self._states.get(SUPERVISOR, {})
            return (s.get("motion_id") == motion_id and s.get("task") == "evaluate"
                    and s.get("state") in FINAL_STATES)

        if not self.spin_until(done, max(0.0, end - time.monotonic())):
            raise TimeoutError(f"evaluate {motion_id} did not end within {timeout_s} s")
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


# ------------------------------------------------------------------------ configuration files

_BUILT_IN_PARAMETERS = ("use_sim_time", "start_type_description_service")
_CONFIG_HEADERS = {
    PLANT: ["The worktable plant: core WorktableParams (the dataclass's dotted names) and the",
            "node's own settings. Read-only entries are structural: settable here, at start-up."],
    SLAVE: ["The slave controller: core ControllerParams (axis gains under gains.),",
            "CompensationParams (compensation.), the nominal plant model (nominal., read-only)",
            "and the pulse functions (pulse.<channel>.amplitude.* / .duration.*; empty arrays:",
            "no function for that channel; channels x, y for both directions, x_pos / x_neg /",
            "y_pos / y_neg for one new direction of motion)."],
    SUPERVISOR: ["The learning supervisor: the test motion ~/run_test and ~/evaluate run, the",
                 "mode ~/set_compensation pushes to the slave, the learning settings (core",
                 "LearningSettings under learning.) and the learning's own switches, and",
                 "functions_file (empty: $CNC_FRICTION_HOME or ~/.cnc_friction, then",
                 "<namespace or default>/learned_<learning.mode>.json)."],
    MONITOR: ["The performance monitor: monitoring time and required performance J_r."],
}


def default_parameters(node_name: str, context: Context | None = None) -> dict:
    """Parameter name -> (default value, descriptor) of a node, in declaration order."""
    context, owns = _context(context if context is not None else Context())
    node = NODE_CLASSES[node_name](context=context)
    try:
        out = {}
        for name, param in node._parameters.items():   # declaration order, for the file
            if name in _BUILT_IN_PARAMETERS:
                continue
            value = param.value
            out[name] = (list(value) if isinstance(value, (list, tuple, bytes)) or
                         hasattr(value, "typecode") else value, node.describe_parameter(name))
        return out
    finally:
        node.destroy_node()
        if owns:
            rclpy.try_shutdown(context=context)


def _yaml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = repr(value)   # shortest exact form: the file round-trips bit for bit
        mantissa, e, exponent = text.partition("e")
        if e and "." not in mantissa:
            text = f"{mantissa}.0e{exponent}"   # "1e-07" would not read as a double
        return text
    if isinstance(value, str):
        return f'"{value}"'   # quoted: "y", "none" and "on" are not booleans or null
    if value is None or isinstance(value, list):
        return "[" + ", ".join(_yaml_value(v) for v in (value or [])) + "]"
    raise TypeError(f"no YAML form for {value!r}")


def config_yaml(node_name: str) -> str:
    """The text of config/<node>.yaml: every parameter at its default, described."""
    lines = [f"# {line}" for line in _CONFIG_HEADERS[node_name]]
    lines += ["# Generated: python -m cnc_friction.nodes.graph --write-config config",
              "# '/**/' matches the node in any namespace (-r __ns:=/cnc1).",
              f"/**/{node_name}:", "  ros__parameters:"]
    for name, (value, desc) in default_parameters(node_name).items():
        note = " [read-only]" if desc.read_only else ""
        lines.append(f"    {name}: {_yaml_value(value)}  # {desc.description}{note}")
    return "\n".join(lines) + "\n"


def write_config(directory: str) -> list[str]:
    import os
    paths = []
    for name in NODE_NAMES:
        path = os.path.join(directory, f"{name}.yaml")
        with open(path, "w", encoding="utf-8") as f:
            f.write(config_yaml(name))
        paths.append(path)
    return paths


if __name__ == "__main__":
    import argparse
    parser = argparse.ArgumentParser(description="Write config/*.yaml from the nodes' defaults.")
    parser.add_argument("--write-config", metavar="DIR", required=True)
    for p in write_config(parser.parse_args().write_config):
        print(p)
