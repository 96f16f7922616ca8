"""The CLI's only door to the node graph (cnc_friction.nodes.graph), guarded.

Everything here imports the graph module lazily and tolerates its absence, so the
embedded commands work on a checkout without nodes and start without rclpy.
"""
from __future__ import annotations

import importlib

from .common import CliError

GRAPH_MODULE = "cnc_friction.nodes.graph"


def graph_module():
    """cnc_friction.nodes.graph, or None when it does not exist (yet)."""
    try:
        return importlib.import_module(GRAPH_MODULE)
    except ModuleNotFoundError as exc:
        # Only a missing graph module counts as absent; a broken import inside it is a bug
        # that should surface, not silently fall back to the embedded runner.
        if exc.name and (GRAPH_MODULE.startswith(exc.name) or exc.name == "rclpy"):
            return None
        raise


def require_graph_module():
    mod = graph_module()
    if mod is None:
        raise CliError(f"no graph support here: {GRAPH_MODULE} is not available")
    return mod


def find_graph(timeout_s: float, required: bool):
    """A connected GraphClient when a running graph answers within ``timeout_s``, else None
    (or CliError when ``required``)."""
    mod = graph_module()
    if mod is None:
        if required:
            raise CliError(f"--graph: {GRAPH_MODULE} is not available; use --embedded")
        return None
    raise CliError("graph support is not wired into the CLI yet; use --embedded")


def run_motion(client, program, mode: str, functions):
    raise CliError("graph support is not wired into the CLI yet; use --embedded")


def benchmark_graph(mod, what: dict, quick: bool, realtime_s: float, progress=None) -> dict:
    return {k: {"value": None, "unit": None, "what": w, "status": "not available",
                "reason": "graph benchmark not wired yet"} for k, w in what.items()}
