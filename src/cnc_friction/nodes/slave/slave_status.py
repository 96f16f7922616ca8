"""
The slave controller's latched motion state and its ``/diagnostics`` entry (a part its node holds).

What a host sees of the slave: the motion in hand (``motion``), what the slave reports of
itself beside it, and the connections it sees (discovery is not symmetric in time: a host
that sees us may not be seen yet, so the state says what this side sees).
"""
from __future__ import annotations

from collections.abc import Callable
import time
from typing import NamedTuple

from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import String

from .. import DIAGNOSTICS_QOS, LATCHED_QOS
from ..params.ros_params import pulse_channel_names
from ..protocol import messages
from ..protocol.diagnostics import diagnostic_array, servo_status, status_label
from ..protocol.messages import ABORTED, EXECUTING, IDLE

PROGRESS_PERIOD_S = 0.5   # wall time between progress updates of the motion state


class SlaveReport(NamedTuple):
    """What the slave node reports of itself in every state and in its diagnostics."""

    servo: object              # the core ServoController
    running: bool
    mode: str                  # compensation.mode
    functions: object          # the pulse functions (core PulseFunctions)
    sample_period_s: float
    stamp_ns: int | None       # of the newest feedback sample
    clock_mode: str


class MotionStatus:
    """
    ``~/motion_state`` (JSON, latched) and the servo's ``/diagnostics`` entry.

    Takes the node (its name, clock, publishers), ``report()``: the slave's facts now, a
    SlaveReport, and ``connections()``: what it sees of its readers and writers.
    """

    def __init__(self, node, report: Callable[[], SlaveReport], connections: Callable[[], dict]):
        self._node = node
        self._report = report
        self._count = connections
        # The motion in hand, or the last one: the node keeps it up to date.
        self.motion = {'state': IDLE, 'motion_id': '', 'program': '', 'samples_done': 0,
                       'samples_total': 0, 'reversals': 0, 'reason': ''}
        self.last_published = 0.0
        self._pub_state = node.create_publisher(String, '~/motion_state', LATCHED_QOS)
        self._pub_diag = node.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self._diag_name = status_label(node.get_namespace()) + ': servo'
        self._diag_fault = None
        self.connections = connections()

    def _own_fields(self, r: SlaveReport) -> dict:
        fault = r.servo.fault
        return {
            # The motion the servo executes now, whatever motion this state is about (a
            # refusal's state names the refused one): the plant's reset interlock.
            'executing_motion_id': self.motion['motion_id'] if r.running else '',
            'compensation_mode': r.mode,
            'pulse_channels': pulse_channel_names(r.functions),
            'sample_period_s': r.sample_period_s,
            'stamp_ns': r.stamp_ns,
            'fault': None if fault is None else {'code': fault.code, 'reason': fault.reason,
                                                 'sample_index': fault.sample_index,
                                                 'axis': fault.axis},
            'connections': dict(self.connections)}

    def connections_changed(self) -> bool:
        """Count the connections again; whether they changed since the last count."""
        counts = self._count()
        if counts == self.connections:
            return False
        self.connections = counts
        return True

    def publish(self, state: dict | None = None) -> None:
        """Publish ``state`` (default: the motion in hand) with the slave's own fields."""
        report = self._report()
        msg = dict(state if state is not None else self.motion)
        msg.update(self._own_fields(report))
        self._pub_state.publish(messages.json_message(msg))
        self.last_published = time.monotonic()
        if report.servo.fault != self._diag_fault:
            self.publish_diagnostics()   # a fault latched or reset: at once, not next second

    def start(self, motion_id: str, program, info: dict, mode: str, start_ns: int) -> None:
        """Take a program: its motion is the one in hand, EXECUTING (published)."""
        self.motion = {'state': EXECUTING, 'motion_id': motion_id, 'program': program.name,
                       'program_info': info, 'motion_mode': mode, 'start_stamp_ns': start_ns,
                       'samples_done': 0, 'samples_total': len(program), 'reversals': 0,
                       'reason': ''}
        self.publish()

    def finish(self, state: str, reason: str, samples_done: int, reversals: int,
               started_at: float | None) -> None:
        """End the motion in hand (its last block is out): its final fields, not yet published."""
        self.motion.update(state=state, reason=reason, samples_done=samples_done,
                           reversals=reversals)
        if samples_done and started_at is not None:
            # Wall time of the servo loop: the lock-step rate a benchmark reports.
            elapsed = time.monotonic() - started_at
            self.motion.update(elapsed_s=elapsed, samples_per_s=samples_done / elapsed)
        if reason:
            self._node.get_logger().warn(f"motion {self.motion['motion_id']} {state}: {reason}")

    def publish_progress(self, samples_done: int, reversals: int) -> None:
        """While a motion runs: its progress every PROGRESS_PERIOD_S (a silent slave is gone)."""
        if time.monotonic() - self.last_published >= PROGRESS_PERIOD_S:
            self.motion['samples_done'] = samples_done
            self.motion['reversals'] = reversals
            self.publish()

    def refuse(self, motion_id: str, info: dict, reason: str) -> None:
        """Publish a refused program's state (the motion in hand, if any, goes on)."""
        self._node.get_logger().warn(f"program {info.get('name')!r} refused: {reason}")
        self.publish({'state': ABORTED, 'motion_id': motion_id,
                      'program': info.get('name', ''), 'program_info': info,
                      'samples_done': 0, 'samples_total': 0, 'reversals': 0,
                      'reason': reason})

    def publish_diagnostics(self) -> None:
        """Publish the servo's health on /diagnostics: ERROR while a fault is latched."""
        r = self._report()
        self._diag_fault = r.servo.fault
        node = self._node
        status = servo_status(self._diag_name, node.get_fully_qualified_name(), r.servo,
                              self.motion, r.running, r.mode, r.clock_mode, r.sample_period_s)
        self._pub_diag.publish(diagnostic_array([status], node.get_clock().now().to_msg()))
