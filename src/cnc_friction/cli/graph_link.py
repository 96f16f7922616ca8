"""The CLI's only door to the node graph (cnc_friction.nodes.graph), guarded.

Everything here imports the graph module lazily and tolerates its absence, so the
embedded commands work on a checkout without nodes and start without rclpy.
"""
from __future__ import annotations

import importlib
import os
import signal
import statistics
import subprocess
import sys
import threading
import time

from .common import CliError, eprint

GRAPH_MODULE = "cnc_friction.nodes.graph"
NODE_EXECUTABLES = ("worktable_plant", "slave_controller", "learning_supervisor",
                    "performance_monitor")
# Auto-detection only looks for the slave's node this long before running embedded, so a
# plain `run` without a graph stays quick; --graph waits the full --graph-timeout-s.
PRESENCE_CHECK_S = 1.0


def graph_module():
    """cnc_friction.nodes.graph, or None when it does not exist (yet)."""
    try:
        return importlib.import_module(GRAPH_MODULE)
    except ModuleNotFoundError as exc:
        # Only a missing graph module (or ROS) counts as absent; a broken import inside it
        # is a bug that should surface, not silently fall back to the embedded runner.
        if exc.name and (GRAPH_MODULE.startswith(exc.name) or exc.name.split(".")[0] in (
                "rclpy", "rcl_interfaces", "std_srvs", "std_msgs", "trajectory_msgs",
                "sensor_msgs", "diagnostic_msgs", "rosgraph_msgs")):
            return None
        raise


def require_graph_module():
    mod = graph_module()
    if mod is None:
        raise CliError(f"no graph support here: {GRAPH_MODULE} (or rclpy) is not available")
    return mod


def _namespace(ns: str) -> str:
    if not ns:
        return ""
    return ns if ns.startswith("/") else "/" + ns


def find_graph(timeout_s: float, required: bool, namespace: str = ""):
    """A connected GraphClient when a running graph answers, else None (or CliError when
    ``required``). Without ``required`` only a short presence check is made first."""
    mod = graph_module()
    if mod is None:
        if required:
            raise CliError(f"--graph: {GRAPH_MODULE} (or rclpy) is not available; "
                           "use --embedded")
        return None
    ns = _namespace(namespace)
    # A context of our own, shut down in close(): rclpy's default context cannot be
    # initialised again once shut down, so repeated calls in one process need fresh ones.
    ctx = _context(None)
    try:
        client = mod.GraphClient(ns, context=ctx)
    except BaseException:
        _shutdown(ctx)
        raise
    client._cli_context = ctx
    try:
        if not required:
            slave = getattr(mod, "SLAVE", "slave_controller")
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
                               f"{timeout_s:g} s (start one with `cnc-friction up`)")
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
        _shutdown(getattr(client, "_cli_context", None))


def _shutdown(ctx) -> None:
    if ctx is not None:
        import rclpy
        rclpy.try_shutdown(context=ctx)


def run_motion(client, program, mode: str, functions):
    """(ServoRecord, the monitor's indicators) of ``program`` on the graph."""
    try:
        return client.run_motion(program, mode=mode, functions=functions)
    except (TimeoutError, RuntimeError) as exc:
        raise CliError(f"graph: {exc}") from None
    except ValueError as exc:   # the slave refused the mode or the pulse parameters
        raise CliError(f"graph: {exc}", 2) from None


def set_mode(client, mode: str) -> str:
    try:
        client.set_compensation(mode=mode)
        got = client.get_parameters("slave_controller", ["compensation.mode"])
    except (TimeoutError, RuntimeError) as exc:
        raise CliError(f"graph: {exc}") from None
    except ValueError as exc:
        raise CliError(f"graph: {exc}", 2) from None
    return f"compensation mode on slave_controller: {got.get('compensation.mode')}"


# Parameters worth showing in `state`, per node.
STATE_PARAMETERS = {
    "worktable_plant": ["clock_mode", "seed", "friction_free"],
    "slave_controller": ["compensation.mode"],
    "performance_monitor": ["monitoring_time_s"],
    "learning_supervisor": ["learning.required_J_m"],
}


def state(client) -> dict:
    """Nodes seen, a few parameters, and the latched states of the graph."""
    ns = client.node.get_namespace()
    present = sorted(n for n, s in client.node.get_node_names_and_namespaces() if s == ns)
    out = {"namespace": ns, "nodes": present, "parameters": {}, "states": {}}
    for node, names in STATE_PARAMETERS.items():
        if node not in present:
            continue
        values = {}
        for name in names:   # one at a time: a name the node lacks must not hide the rest
            try:
                values.update(client.get_parameters(node, [name], timeout_s=3.0))
            except (TimeoutError, RuntimeError) as exc:
                values[name] = f"error: {exc}"
        out["parameters"][node] = values
    try:
        out["states"] = client.state(settle_s=0.3)
    except (TimeoutError, RuntimeError) as exc:
        out["states"] = {"error": str(exc)}
    return out


# ----------------------------------------------------------------------------------- up

def up_in_process(mod, args) -> int:
    """All four nodes in this process, spun by the graph's thread, until Ctrl-C."""
    clock_mode = "real_time" if args.realtime else "lock_step"
    files = [args.params_file] if args.params_file else None
    try:
        graph = mod.bring_up(namespace=_namespace(args.namespace), params_files=files,
                             clock_mode=clock_mode)
    except ValueError as exc:
        raise CliError(f"up: {exc}", 2) from None
    eprint(f"up: graph running in this process ({clock_mode}, namespace "
           f"'{_namespace(args.namespace) or '/'}'); Ctrl-C stops it")
    try:
        while graph.alive:
            time.sleep(0.2)
        if graph.error is not None:
            raise CliError(f"the graph stopped: {graph.error!r}")
        # rclpy's own SIGINT handler shut the context down: that is Ctrl-C too.
        eprint("up: stopping")
        return 0
    except KeyboardInterrupt:
        eprint("up: stopping")
        return 0
    finally:
        graph.shutdown()


def node_command(name: str) -> list:
    """How to start node ``name`` in its own process: the console script installed next to
    this Python (pip: bin/, colcon: lib/cnc_friction/), else ``python -m``."""
    import shutil

    bindir = os.path.dirname(sys.executable)
    for d in (bindir, os.path.join(os.path.dirname(bindir), "lib", "cnc_friction")):
        exe = os.path.join(d, name)
        if os.access(exe, os.X_OK):
            return [exe]
    found = shutil.which(name)
    return [found] if found else [sys.executable, "-m", f"cnc_friction.nodes.{name}"]


def start_node_processes(namespace: str = "", params_file: str | None = None,
                         realtime: bool = False, extra_plant_args=(), env=None,
                         quiet: bool = False) -> list:
    """Popen objects of the four nodes, one process each."""
    procs = []
    for name in NODE_EXECUTABLES:
        ros_args = []
        if params_file:
            ros_args += ["--params-file", params_file]
        if namespace:
            ros_args += ["-r", f"__ns:={_namespace(namespace)}"]
        if name == "worktable_plant":
            if realtime:
                ros_args += ["-p", "clock_mode:=real_time"]
            ros_args += list(extra_plant_args)
        cmd = node_command(name) + (["--ros-args"] + ros_args if ros_args else [])
        if not quiet:
            eprint(f"up: starting {' '.join(cmd)}")
        try:
            procs.append((name, subprocess.Popen(
                cmd, env=env, stdout=subprocess.DEVNULL if quiet else None,
                stderr=subprocess.DEVNULL if quiet else None)))
        except OSError as exc:
            stop_node_processes(procs)
            raise CliError(f"cannot start {name}: {exc}") from None
    return procs


def stop_node_processes(procs: list, timeout_s: float = 5.0) -> None:
    """SIGINT (the nodes' clean shutdown), then kill what is left after ``timeout_s``."""
    for _, p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout_s
    for _, p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def up_processes(args) -> int:
    procs = start_node_processes(args.namespace, args.params_file, args.realtime)
    eprint("up: graph running in separate processes; Ctrl-C stops it")
    try:
        while True:
            for name, p in procs:
                rc = p.poll()
                if rc is not None:
                    time.sleep(0.5)   # a Ctrl-C reaches the nodes too: let ours arrive
                    raise CliError(f"node {name} exited with code {rc}")
            time.sleep(0.5)
    except KeyboardInterrupt:
        eprint("up: stopping")
        return 0
    finally:
        stop_node_processes(procs)


# ---------------------------------------------------------------------------- benchmark

def _context(domain_id: int | None):
    from rclpy.context import Context

    from ..nodes import init_context
    ctx = Context()
    init_context(ctx, domain_id=domain_id)
    return ctx


def _lockstep_rate(client, program) -> dict:
    client.run_motion(program, mode="none")        # warm-up: first-message costs
    t0 = time.perf_counter()
    record, _ = client.run_motion(program, mode="none")
    elapsed = time.perf_counter() - t0
    n = len(record)
    return {"samples_per_s": n / elapsed, "samples": n, "elapsed_s": elapsed,
            "real_time_factor": n * program.sample_period_s / elapsed}


def benchmark_graph(mod, what: dict, quick: bool, realtime_s: float, domain_id=None,
                    progress=None) -> dict:
    """Lock-step rates (one process, one process per node) and real-time jitter."""
    import rclpy

    from ..core import trajectory
    from .benchmark import circle_of_duration

    log = progress or (lambda s: None)
    radius_m = 0.005 if quick else 0.025
    program = trajectory.circle(radius_m, trajectory.mm_min_to_m_s(1000.0))
    desc = f"circle R = {radius_m * 1e3:g} mm, F = 1000 mm/min, {len(program)} samples"
    out = {}
    ns = f"/cnc_friction_benchmark_{os.getpid()}"

    # One process: the four nodes on the graph's executor thread, the client here.
    key = "graph_lockstep_one_process"
    log(what[key])
    ctx = _context(domain_id)
    try:
        with mod.running_graph(ns + "_a", ctx, 20.0) as (_, client):
            out[key] = _rate_figure(_lockstep_rate(client, program), what[key], desc)
    except Exception as exc:
        out[key] = _failed(what[key], "samples/s", exc)
    finally:
        rclpy.try_shutdown(context=ctx)

    # One process per node (the console scripts); the client in this process.
    key = "graph_lockstep_processes"
    log(what[key])
    env = dict(os.environ)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    procs = []
    ctx = _context(domain_id)
    try:
        procs = start_node_processes(ns + "_b", env=env, quiet=True)
        client = mod.GraphClient(ns + "_b", context=ctx)
        try:
            if not client.wait_for_graph(30.0):
                raise TimeoutError("graph processes not ready within 30 s")
            out[key] = _rate_figure(_lockstep_rate(client, program), what[key], desc)
        finally:
            client.close()
    except Exception as exc:
        out[key] = _failed(what[key], "samples/s", exc)
    finally:
        stop_node_processes(procs)
        rclpy.try_shutdown(context=ctx)

    # Real time in one process: a circle lasting realtime_s, the plant's wall timer at Ts.
    key = "graph_realtime"
    log(f"{what[key]} ({realtime_s:g} s)")
    ctx = _context(domain_id)
    try:
        with mod.running_graph(ns + "_c", ctx, 20.0, clock_mode="real_time") as (graph,
                                                                                  client):
            out[key] = _realtime(graph, client, circle_of_duration(realtime_s), what[key])
    except Exception as exc:
        out[key] = _failed(what[key], "us", exc)
    finally:
        rclpy.try_shutdown(context=ctx)
    return out


def _rate_figure(r: dict, what: str, desc: str) -> dict:
    """A lock-step rate (``_lockstep_rate``) as a benchmark figure."""
    return {"value": r["samples_per_s"], "unit": "samples/s", "what": what,
            "detail": dict(r, program=desc),
            "detail_text": f" ({r['real_time_factor']:.1f}x real time; {desc})"}


def _failed(what: str, unit: str, exc: BaseException) -> dict:
    return {"value": None, "unit": unit, "what": what, "status": "failed",
            "reason": f"{type(exc).__name__}: {exc}"}


def _realtime(graph, client, program, what: str) -> dict:
    """Period jitter at the plant: the wall time of every servo step it takes.

    The plant's timer callback steps through ``_step``; wrapping that instance method is
    the one place that sees each period as the plant does (no middleware in between).
    """
    plant = graph.plant
    ts = program.sample_period_s
    stamps = []
    lock = threading.Lock()
    original = plant._step

    def timed_step(ix, iy):
        t = time.perf_counter()
        with lock:
            stamps.append(t)
        original(ix, iy)

    plant._step = timed_step
    try:
        t0 = time.perf_counter()
        record, _ = client.run_motion(program, mode="none")
        elapsed = time.perf_counter() - t0
    finally:
        plant._step = original
    with lock:
        t = list(stamps)
    if len(t) < 3:
        raise RuntimeError("too few real-time periods recorded")
    dt = [b - a for a, b in zip(t, t[1:])]
    dev = sorted(abs(d - ts) for d in dt)
    span = t[-1] - t[0]
    expected = span / ts
    missed = max(0.0, 1.0 - (len(t) - 1) / expected)
    late = sum(1 for d in dt if d > 1.5 * ts) / len(dt)
    p99 = dev[min(len(dev) - 1, int(0.99 * len(dev)))]
    return {"value": p99 * 1e6, "unit": "us", "what": what + " (p99 |period - Ts|)",
            "detail": {"periods": len(dt), "span_s": span, "Ts_s": ts,
                       "jitter_p50_us": statistics.median(dev) * 1e6,
                       "jitter_p99_us": p99 * 1e6, "jitter_max_us": dev[-1] * 1e6,
                       "mean_period_us": statistics.fmean(dt) * 1e6,
                       "missed_period_share": missed,
                       "late_period_share": late,
                       "motion_samples": len(record), "motion_wall_s": elapsed},
            "detail_text": f", missed periods {missed:.2%}, late (> 1.5 Ts) {late:.2%}"}
