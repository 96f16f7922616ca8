"""
The CLI's only door to the node graph (cnc_friction.client.graph), guarded.

Everything here imports the graph module lazily and tolerates its absence, so the
embedded commands work on a checkout without nodes and start without rclpy.
"""
from __future__ import annotations

import importlib
import os
import time

from .common import CliError, eprint, machine_config

GRAPH_MODULE = 'cnc_friction.client.graph'
NODE_EXECUTABLES = ('worktable_plant', 'slave_controller', 'learning_supervisor',
                    'performance_monitor')
# Auto-detection only looks for the slave's node this long before running embedded, so a
# plain `run` without a graph stays quick; --graph waits the full --graph-timeout-s.
PRESENCE_CHECK_S = 1.0


def graph_module():
    """cnc_friction.client.graph, or None when it does not exist (yet)."""
    try:
        return importlib.import_module(GRAPH_MODULE)
    except ModuleNotFoundError as exc:
        # Only a missing graph module (or ROS) counts as absent; a broken import inside it
        # is a bug that should surface, not silently fall back to the embedded runner.
        if exc.name and (GRAPH_MODULE.startswith(exc.name) or exc.name.split('.')[0] in (
                'rclpy', 'rcl_interfaces', 'std_srvs', 'std_msgs', 'trajectory_msgs',
                'sensor_msgs', 'diagnostic_msgs', 'rosgraph_msgs')):
            return None
        raise


def require_graph_module():
    mod = graph_module()
    if mod is None:
        raise CliError(f'no graph support here: {GRAPH_MODULE} (or rclpy) is not available')
    return mod


def _namespace(ns: str) -> str:
    if not ns:
        return ''
    return ns if ns.startswith('/') else '/' + ns


def find_graph(timeout_s: float, required: bool, namespace: str = ''):
    """
    Return a connected GraphClient when a running graph answers, else None.

    When ``required``, CliError instead of None. Without ``required`` only a short presence
    check is made first.
    """
    mod = graph_module()
    if mod is None:
        if required:
            raise CliError(f'--graph: {GRAPH_MODULE} (or rclpy) is not available; '
                           'use --embedded')
        return None
    ns = _namespace(namespace)
    # A context of our own, shut down in close(): rclpy's default context cannot be
    # initialised again once shut down, so repeated calls in one process need fresh ones.
    ctx = new_context(None)
    try:
        client = mod.GraphClient(ns, context=ctx)
    except BaseException:
        _shutdown(ctx)
        raise
    client._cli_context = ctx
    try:
        if not required:
            slave = getattr(mod, 'SLAVE', 'slave_controller')
            want_ns = client.node.get_namespace()
            seen = client.spin_until(lambda: any(
                n == slave and s == want_ns
                for n, s in client.node.get_node_names_and_namespaces()),
                min(PRESENCE_CHECK_S, timeout_s))
            if not seen:
                close(client)
                return None
        if not client.wait_for_graph(timeout_s):
            close(client)
            if required:
                raise CliError(f"no running graph found in namespace '{ns or '/'}' within "
                               f'{timeout_s:g} s (start one with `cnc-friction up`)')
            return None
    except BaseException:
        try:
            close(client)
        except Exception:
            pass
        raise
    return client


def close(client) -> None:
    """Close a client from find_graph, and its context."""
    if client is None:
        return
    try:
        client.close()
    finally:
        _shutdown(getattr(client, '_cli_context', None))


def new_context(domain_id: int | None):
    """Return a fresh, initialised rclpy Context (nodes.init_context)."""
    from rclpy.context import Context

    from ..nodes import init_context
    ctx = Context()
    init_context(ctx, domain_id=domain_id)
    return ctx


def _shutdown(ctx) -> None:
    if ctx is not None:
        import rclpy
        rclpy.try_shutdown(context=ctx)


def run_motion(client, program, mode: str, functions):
    """(ServoRecord, the monitor's indicators) of ``program`` on the graph."""
    try:
        return client.run_motion(program, mode=mode, functions=functions)
    except (TimeoutError, RuntimeError) as exc:
        raise CliError(f'graph: {exc}') from None
    except ValueError as exc:   # the slave refused the mode or the pulse parameters
        raise CliError(f'graph: {exc}', 2) from None


def set_mode(client, mode: str) -> str:
    try:
        client.set_compensation(mode=mode)
        got = client.get_parameters('slave_controller', ['compensation.mode'])
    except (TimeoutError, RuntimeError) as exc:
        raise CliError(f'graph: {exc}') from None
    except ValueError as exc:
        raise CliError(f'graph: {exc}', 2) from None
    return f"compensation mode on slave_controller: {got.get('compensation.mode')}"


# Parameters worth showing in `state`, per node.
STATE_PARAMETERS = {
    'worktable_plant': ['clock_mode', 'seed', 'friction_free'],
    'slave_controller': ['compensation.mode'],
    'performance_monitor': ['monitoring_time_s'],
    'learning_supervisor': ['learning.required_J_m'],
}


def state(client) -> dict:
    """Nodes seen, a few parameters, and the latched states of the graph."""
    ns = client.node.get_namespace()
    present = sorted(n for n, s in client.node.get_node_names_and_namespaces() if s == ns)
    out = {'namespace': ns, 'nodes': present, 'parameters': {}, 'states': {}}
    for node, names in STATE_PARAMETERS.items():
        if node not in present:
            continue
        values = {}
        for name in names:   # one at a time: a name the node lacks must not hide the rest
            try:
                values.update(client.get_parameters(node, [name], timeout_s=3.0))
            except (TimeoutError, RuntimeError) as exc:
                values[name] = f'error: {exc}'
        out['parameters'][node] = values
    try:
        out['states'] = client.state(settle_s=0.3)
    except (TimeoutError, RuntimeError) as exc:
        out['states'] = {'error': str(exc)}
    return out


# ----------------------------------------------------------------------------------- up

def up_in_process(mod, args) -> int:
    """All four nodes in this process, spun by the graph's thread, until Ctrl-C."""
    clock_mode = 'real_time' if args.realtime else 'lock_step'
    files = [args.params_file] if args.params_file else None
    overrides = machine_file_parameters(args)
    try:
        graph = mod.bring_up(namespace=_namespace(args.namespace), params_files=files,
                             clock_mode=clock_mode, parameter_overrides_by_node=overrides)
    except ValueError as exc:
        raise CliError(f'up: {exc}', 2) from None
    eprint(f'up: graph running in this process ({clock_mode}, namespace '
           f"'{_namespace(args.namespace) or '/'}'); Ctrl-C stops it")
    try:
        while graph.alive:
            time.sleep(0.2)
        if graph.error is not None:
            raise CliError(f'the graph stopped: {graph.error!r}')
        # rclpy's own SIGINT handler shut the context down: that is Ctrl-C too.
        eprint('up: stopping')
        return 0
    except KeyboardInterrupt:
        eprint('up: stopping')
        return 0
    finally:
        graph.shutdown()


def machine_file_parameters(args) -> dict | None:
    """Return the node parameters of ``--machine-file`` (as bring_up takes them), or None."""
    if not getattr(args, 'machine_file', None):
        return None
    from ..nodes.launch.bring_up import machine_config_overrides
    return machine_config_overrides(machine_config(machine_file=args.machine_file))


def start_node_processes(namespace: str = '', params_file: str | None = None,
                         realtime: bool = False, env=None, quiet: bool = False,
                         node_parameters: dict | None = None) -> list:
    """(name, process) of the four nodes, one process each (nodes.processes)."""
    from ..nodes.launch.processes import start_node_process

    procs = []
    for name in NODE_EXECUTABLES:
        ros_args = ['--params-file', params_file] if params_file else []
        parameters = {'clock_mode': 'real_time'} if realtime and name == 'worktable_plant' \
            else None
        if node_parameters and node_parameters.get(name):
            parameters = {**node_parameters[name], **(parameters or {})}
        if not quiet:
            eprint(f'up: starting {name}')
        try:
            procs.append((name, start_node_process(
                name, _namespace(namespace), env, os.devnull if quiet else None, parameters,
                ros_args)))
        except OSError as exc:
            stop_node_processes(procs)
            raise CliError(f'cannot start {name}: {exc}') from None
    return procs


def stop_node_processes(procs: list, timeout_s: float = 5.0) -> None:
    """SIGINT (the nodes' clean shutdown), then kill what is left after ``timeout_s``."""
    from ..nodes.launch.processes import stop_processes

    stop_processes([p for _, p in procs], timeout_s=timeout_s)


def up_processes(args) -> int:
    procs = start_node_processes(args.namespace, args.params_file, args.realtime,
                                 node_parameters=machine_file_parameters(args))
    eprint('up: graph running in separate processes; Ctrl-C stops it')
    try:
        while True:
            for name, p in procs:
                rc = p.poll()
                if rc is not None:
                    time.sleep(0.5)   # a Ctrl-C reaches the nodes too: let ours arrive
                    raise CliError(f'node {name} exited with code {rc}')
            time.sleep(0.5)
    except KeyboardInterrupt:
        eprint('up: stopping')
        return 0
    finally:
        stop_node_processes(procs)
