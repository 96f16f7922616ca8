"""
Nodes as processes of their own: start one as ``ros2 run`` would, stop it, read its log.

The one implementation of node-process start and stop: ``cnc-friction up --processes``, the
reliability scenarios and the process tests all use it. It needs no checkout: the console
scripts are found next to the running Python (pip: bin/, colcon: lib/cnc_friction/), else
the module runs with ``python -m``.
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys

# Between processes a scenario kills, UDP only: a process killed with SIGKILL leaves its
# Fast DDS shared-memory port segments in /dev/shm, and a node restarted on the same port
# can stay deaf to peers that still write into the dead segment (docs/architecture.md, QoS).
UDP_ONLY = {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}


def node_command(name: str) -> list[str]:
    """How to start node ``name`` in its own process."""
    bindir = os.path.dirname(sys.executable)
    for d in (bindir, os.path.join(os.path.dirname(bindir), 'lib', 'cnc_friction')):
        exe = os.path.join(d, name)
        if os.access(exe, os.X_OK):
            return [exe]
    found = shutil.which(name)
    return [found] if found else [sys.executable, '-m', f'cnc_friction.nodes.{name}']


def process_env(domain_id: int | None = None, udp_only: bool = False, **extra: str) -> dict:
    """
    Return the environment of node processes.

    This one's, discovery on this computer unless it says otherwise, unbuffered output (logs
    in order), a domain and UDP only if asked.
    """
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    if udp_only:
        env.update(UDP_ONLY)
    env.update({k: str(v) for k, v in extra.items()})
    return env


def start_node_process(name: str, namespace: str = '', env: dict | None = None,
                       log_path: str | None = None, parameters: dict | None = None,
                       ros_args=(), netns: str | None = None) -> subprocess.Popen:
    """
    Start node ``name`` in a process (and process group) of its own.

    So that it can be killed with everything it started. parameters: ``-p name:=value`` each;
    ros_args: more ``--ros-args`` arguments (``--params-file``, ...); log_path: stdout and
    stderr go there (None: this process's); netns: run it inside that network namespace.
    """
    cmd = node_command(name) + ['--ros-args']
    if namespace:
        cmd += ['-r', f"__ns:={namespace if namespace.startswith('/') else '/' + namespace}"]
    for key, value in (parameters or {}).items():
        text = ('true' if value else 'false') if isinstance(value, bool) else str(value)
        cmd += ['-p', f'{key}:={text}']
    cmd += list(ros_args)
    if netns is not None:
        cmd = ['ip', 'netns', 'exec', netns] + cmd
    log = open(log_path, 'w') if log_path else None
    try:
        proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT
                                if log else None, start_new_session=True)
    except OSError:
        if log:
            log.close()
        raise
    proc.log = log
    proc.log_path = log_path
    proc.node_name = name
    return proc


def stop_process(proc: subprocess.Popen, sig=None, timeout_s: float = 5.0) -> None:
    """SIGINT (or ``sig``) to the process group, SIGKILL if it does not end in time."""
    stop_processes([proc], sig, timeout_s)


def stop_processes(procs, sig=None, timeout_s: float = 5.0) -> None:
    """``stop_process`` for several at once: all signalled, then waited for together."""
    procs = list(procs)
    for proc in procs:
        _signal(proc, sig or signal.SIGINT)
    for proc in procs:
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            _signal(proc, signal.SIGKILL)
            proc.wait(timeout=timeout_s)
        log = getattr(proc, 'log', None)
        if log is not None and not log.closed:
            log.close()


def _signal(proc: subprocess.Popen, sig) -> None:
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass


def process_log(proc: subprocess.Popen, tail: int = 3000) -> str:
    """Return the last ``tail`` characters of a started process's log ("" without one)."""
    if getattr(proc, 'log_path', None) is None:
        return ''
    if proc.log is not None and not proc.log.closed:
        proc.log.flush()
    with open(proc.log_path, encoding='utf-8', errors='replace') as f:
        return f.read()[-tail:]
