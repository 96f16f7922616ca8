"""
Bring-up of the node graph in one process: the four nodes on one executor.

They are spun by a background thread (``bring_up``; ``Graph`` restarts a node and shuts
them down).
"""
from __future__ import annotations

import atexit
from collections.abc import Iterable, Mapping
import threading
import weakref

import rclpy
from rclpy.context import Context

from .. import init_context, make_executor, MONITOR, PLANT, SLAVE, spin, SUPERVISOR
from ..learning_supervisor import LearningSupervisor
from ..params.ros_params import parameter
from ..params.slave_params import controller_parameter_name, nominal_field, NOMINAL_PREFIX
from ..performance_monitor import PerformanceMonitor
from ..slave_controller import SlaveController
from ..worktable_plant import WorktablePlant
from ...core import params
from ...core.runner import MachineConfig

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


_LIVE_GRAPHS: 'weakref.WeakSet[Graph]' = weakref.WeakSet()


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
        self._thread = threading.Thread(target=self._spin, name='cnc_friction_graph',
                                        daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            spin(self.executor, self.context, self._stop)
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
        """
        Destroy one node and start a new one of the same class and arguments; return the new node.

        A node restart, e.g. of the supervisor in the middle of a learning.

        The graph stops spinning meanwhile. The executor stays: the EventsExecutor queues
        the events of messages that arrive while it does not spin, a new one would never
        hear of them (lock step would then lag one sample behind for good).
        """
        if name not in self.nodes:
            raise ValueError(f'unknown node {name!r}; the graph has {sorted(self.nodes)}')
        self._stop.set()
        self._thread.join(timeout=5.0)
        old = self.nodes[name]
        try:
            self.executor.remove_node(old)
        except Exception:
            pass
        old.destroy_node()
        kwargs = dict(self._node_kwargs.get(name, {'context': self.context}))
        if parameter_overrides is not None:
            kwargs['parameter_overrides'] = _overrides(parameter_overrides)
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


def _overrides(values: Mapping | None) -> list:
    return [parameter(name, value) for name, value in (values or {}).items()]


def machine_config_overrides(config: MachineConfig) -> dict[str, dict]:
    """
    Return the node parameters that make the graph the machine ``config`` describes.

    Only what differs from the default MachineConfig (the nodes' own defaults): plant.* go
    to the plant and, for the axes, to the slave's nominal model too (the core runner's
    controller knows the plant it drives, as the observer tuning rule assumes);
    controller.* and compensation.* go to the slave under their ROS names.
    """
    out: dict[str, dict] = {}
    for name, value in params.differences(config, MachineConfig()).items():
        group, _, rest = name.partition('.')
        if group == 'plant':
            out.setdefault(PLANT, {})[rest] = value
            if nominal_field(rest):
                out.setdefault(SLAVE, {})[NOMINAL_PREFIX + rest] = value
        elif group == 'controller':
            out.setdefault(SLAVE, {})[controller_parameter_name(rest)] = value
        else:
            out.setdefault(SLAVE, {})[f'{group}.{rest}'] = value
    return out


def bring_up(namespace: str = '', context: Context | None = None,
             parameter_overrides_by_node: Mapping[str, Mapping] | None = None,
             params_files: Iterable[str] | None = None,
             clock_mode: str = 'lock_step') -> Graph:
    """
    Start plant, slave, supervisor and monitor in this process under ``namespace``.

    parameter_overrides_by_node: node name -> {parameter: value} (doubles as floats);
    params_files: ROS parameter YAML files given to every node (config/*.yaml);
    clock_mode: the plant's (and the slave's, for its stale-feedback check), unless the
    overrides set it.
    """
    context, owns = _context(context)
    overrides = {name: dict(v) for name, v in (parameter_overrides_by_node or {}).items()}
    unknown = set(overrides) - set(NODE_CLASSES)
    if unknown:
        raise ValueError(f'unknown nodes {sorted(unknown)}; expected {list(NODE_CLASSES)}')
    overrides.setdefault(PLANT, {}).setdefault('clock_mode', clock_mode)
    overrides.setdefault(SLAVE, {}).setdefault('clock_mode', overrides[PLANT]['clock_mode'])
    cli_args = None
    files = list(params_files or [])
    if files:
        cli_args = ['--ros-args'] + [a for f in files for a in ('--params-file', str(f))]
    executor = make_executor(context)
    nodes = {}
    kwargs = {}
    try:
        for name, cls in NODE_CLASSES.items():
            kwargs[name] = {'context': context, 'namespace': namespace,
                            'parameter_overrides': _overrides(overrides.get(name)),
                            'cli_args': cli_args}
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
