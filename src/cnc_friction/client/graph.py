"""
Bring-up of the node graph in one process, and a synchronous client for it.

The names a user needs, from bring_up.py (the nodes on one executor), graph_client.py (the
client) and config_files.py (config/*.yaml from the nodes' defaults).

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

import contextlib

from rclpy.context import Context

from .graph_client import GraphClient, SUPERVISOR_TRIGGERS  # noqa: F401
from ..nodes.launch.bring_up import (bring_up, Graph, machine_config_overrides,  # noqa: F401
                                     NODE_CLASSES)
from ..nodes.launch.config_files import (config_yaml, default_parameters, main,  # noqa: F401
                                         write_config)


@contextlib.contextmanager
def running_graph(namespace: str = '', context: Context | None = None,
                  timeout_s: float = 20.0, **bring_up_kwargs):
    """
    Run ``bring_up`` and a ``GraphClient`` on it, ready (``wait_for_graph``).

    Both are closed on exit. Yields (graph, client); TimeoutError when the graph does not come
    up in time.
    """
    graph = bring_up(namespace, context, **bring_up_kwargs)
    try:
        client = GraphClient(namespace, context)
        try:
            if not client.wait_for_graph(timeout_s):
                raise TimeoutError(f"the graph in {namespace or '/'} did not come up within "
                                   f'{timeout_s:g} s')
            yield graph, client
        finally:
            client.close()
    finally:
        graph.shutdown()


if __name__ == '__main__':
    main()
