"""
The performance monitor node: friction compensation performance indicators of every motion.

They are the core's ``indicators``, online per reversal and pooled per motion.

It rebuilds each motion's ServoRecord from the slave's streams. As soon as a reversal's
monitoring window (Tm after the reversal) has arrived it evaluates that window - J and the
other indicators - and publishes it on ``/diagnostics`` (level WARN when J > J_r) and
``~/reversal_indicators``; J_r is the learning supervisor's (its ``~/state``); when the
motion has SUCCEEDED it computes the eight indicators of the motion
(``core.indicators.motion_indicators``) and publishes them on ``~/indicators`` (latched
JSON, the core's key names) and ``/diagnostics``.

Contour error: the core's rule (``core.contour.contour_of``) on the program descriptor.
"""
from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from . import DIAGNOSTICS_QOS, LATCHED_QOS, LATCHED_READER_QOS, MONITOR, STREAM_QOS, SUPERVISOR
from . import run_node
from .params.ros_params import NodeParameters
from .protocol import diagnostics, messages
from .protocol.messages import SUCCEEDED
from .protocol.record_stream import RecordStream
from ..core import indicators as core_indicators
from ..core.contour import contour_label, contour_of, window_bounds
from ..core.learning import LearningSettings
from ..core.record_assembly import MotionAssembly


class PerformanceMonitor(Node):
    def __init__(self, **kwargs):
        super().__init__(MONITOR, **kwargs)
        p = NodeParameters(self)
        p.add('monitoring_time_s', 0.2, 'monitoring time Tm after each reversal (s), when no '
              "Tm(a) is known (neither monitoring_time_anchors_s nor the supervisor's)",
              0.001, 10.0)
        # The reconstructed Tm(a) (docs/method-indicators.md): the learned functions'
        # monitoring_times_s at the learning's anchor accelerations.
        p.add('monitoring_time_anchors_s', [], 'reconstructed Tm at the anchor accelerations '
              "(s, LearnedFunctions.monitoring_times_s; empty: those of the supervisor's "
              'functions in use); a reversal is judged over Tm at its reverse acceleration, '
              'piecewise linear, held outside',
              dynamic_typing=True)
        p.add('monitoring_time_anchor_accelerations_m_s2',
              list(LearningSettings().anchor_accelerations_m_s2), 'reverse accelerations of '
              "monitoring_time_anchors_s (the learning's a_min, a_1, a_2, a_max)")
        p.add_check(lambda q: None if not q.value('monitoring_time_anchors_s') else
                    core_indicators.monitoring_anchors_problem(
                        q.value('monitoring_time_anchor_accelerations_m_s2'),
                        q.value('monitoring_time_anchors_s')))
        p.add('path_window_samples', 200, 'contour error on a general path: command samples '
              'searched on each side', 1, 100000)
        p.start()
        self.params = p

        # J_r is one number, the supervisor's learning.required_J_m: its ~/state carries it
        # (J_r_um). Until it is heard, the core's default.
        self.required_J_um = LearningSettings().required_J_m * 1e6
        self._learned_anchors: dict | None = None
        self._evaluated: set = set()
        self._last: dict | None = None
        self._modes: dict[str, str] = {}
        self._label = diagnostics.status_label(self.get_namespace())

        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self._pub_indicators = self.create_publisher(String, '~/indicators', LATCHED_QOS)
        self._pub_reversal = self.create_publisher(String, '~/reversal_indicators', STREAM_QOS)
        self.stream = RecordStream(self, self._on_state, self._after, logger=self.get_logger())
        self.create_subscription(String, f'{SUPERVISOR}/state', self._on_supervisor_state,
                                 LATCHED_READER_QOS)
        self.create_service(Trigger, '~/get_indicators', self._on_get_indicators)

    def _on_supervisor_state(self, msg: String) -> None:
        try:
            state = messages.read_json(msg)
        except ValueError:
            return
        j_r = state.get('J_r_um')
        # Tm(a) of the functions in use (None without any): judged over when the monitor's
        # own monitoring_time_anchors_s is empty.
        anchors = state.get('monitoring_time_anchors')
        if anchors is None:
            self._learned_anchors = None
        elif isinstance(anchors, dict) and core_indicators.monitoring_anchors_problem(
                anchors.get('accelerations_m_s2', []),
                anchors.get('monitoring_times_s', [])) is None:
            self._learned_anchors = anchors
        if isinstance(j_r, (int, float)) and math.isfinite(j_r):
            self.required_J_um = float(j_r)

    # -- streams ---------------------------------------------------------------------------------
    def _on_state(self, state: dict, completed) -> None:
        if state.get('motion_mode'):
            self._modes[str(state.get('motion_id'))] = state['motion_mode']
        self._after(completed)

    def _after(self, completed) -> None:
        asm = completed if completed is not None else self.stream.current
        if asm is not None:
            self._evaluate_windows(asm)
        if completed is not None:
            self._complete(completed)

    # -- online, per reversal ----------------------------------------------------------------
    def _tm_s(self, reverse_acceleration_m_s2: float) -> float:
        """Tm of a reversal: Tm(a) through the anchors when set, else monitoring_time_s."""
        anchors = self.params['monitoring_time_anchors_s']
        if anchors:
            return core_indicators.monitoring_time_at_s(
                reverse_acceleration_m_s2,
                self.params['monitoring_time_anchor_accelerations_m_s2'], anchors)
        learned = self._learned_anchors
        if learned:
            return core_indicators.monitoring_time_at_s(
                reverse_acceleration_m_s2, learned['accelerations_m_s2'],
                learned['monitoring_times_s'])
        return self.params['monitoring_time_s']

    def _evaluate_windows(self, asm: MotionAssembly) -> None:
        w = self.params['path_window_samples']
        contour, center, radius = contour_of(asm.info)
        for rev in asm.reversals():
            key = (asm.motion_id, rev.index, rev.axis)
            if key in self._evaluated:
                continue
            tm = self._tm_s(rev.reverse_acceleration_m_s2)
            n = core_indicators.monitoring_samples(tm, asm.sample_period_s)
            lo, hi = window_bounds(rev.index, n, asm.total, contour, w)
            if asm.prefix < hi:
                continue
            self._evaluated.add(key)
            try:
                res = core_indicators.motion_indicators(asm.record(lo, hi, [rev]), tm, contour,
                                                        center, radius, w)
            except ValueError as exc:
                self.get_logger().warn(f'reversal at sample {rev.index}: {exc}')
                continue
            row = res[f'{rev.axis}_per_reversal'][0]
            self._publish_reversal(asm, rev, row)

    def _level(self, j_um: float) -> str:
        return 'WARN' if (not math.isnan(j_um) and j_um > self.required_J_um) else 'OK'

    def _publish_reversal(self, asm, rev, row: dict) -> None:
        j = row['J_um']
        level = self._level(j)
        required = self.required_J_um
        message = (f'motion {asm.motion_id} ({asm.name}): reversal at {rev.time_s:.3f} s, '
                   f'J = {j:.3f} um' + (f' > J_r = {required:g} um: learning is necessary'
                                        if level == 'WARN' else ''))
        extra = {'reverse acceleration (mm/s^2)': rev.reverse_acceleration_m_s2 * 1e3,
                 'time (s)': rev.time_s, 'direction': rev.direction}
        status = diagnostics.axis_status(f'{self._label}: {rev.axis} axis reversal', rev.axis, row,
                                         level, message, extra)
        self._pub_diag.publish(diagnostics.diagnostic_array([status],
                                                            self.get_clock().now().to_msg()))
        # The motion's mode goes with each row: the supervisor counts only compensated
        # motions, and the slave's state that says so may reach it after the row.
        self._pub_reversal.publish(messages.json_message(
            dict(row, motion_id=asm.motion_id, program=asm.name, axis=rev.axis, level=level,
                 motion_mode=asm.mode or self._modes.get(asm.motion_id, ''))))

    # -- per motion ------------------------------------------------------------------------------
    def _complete(self, asm: MotionAssembly) -> None:
        self._evaluated = set()   # every window of this motion is done
        if asm.final.get('state') != SUCCEEDED or asm.total == 0:
            self.get_logger().info(f"motion {asm.motion_id} {asm.final.get('state')}: "
                                   'no indicators')
            return
        w = self.params['path_window_samples']
        contour, center, radius = contour_of(asm.info)
        tm = self.params['monitoring_time_s']
        try:
            record = asm.record()
            if self.params['monitoring_time_anchors_s'] or self._learned_anchors:
                # Per axis the longest Tm(a) over its reversals, as the core's Tm takes the
                # longest over an axis' reversals.
                tm = {a: max([self._tm_s(r.reverse_acceleration_m_s2)
                              for r in record.reversals_of(a)], default=tm)
                      for a in ('x', 'y')}
            res = core_indicators.motion_indicators(record, tm, contour, center, radius, w)
        except ValueError as exc:
            self.get_logger().error(f'motion {asm.motion_id}: no indicators: {exc}')
            return
        out = {'motion_id': asm.motion_id, 'program': asm.name,
               'motion_mode': self._modes.pop(asm.motion_id, asm.final.get('motion_mode', '')),
               'monitoring_time_s': tm, 'contour': contour_label(contour),
               'samples': asm.total}
        out.update(res)
        self._last = out
        self._pub_indicators.publish(messages.json_message(out))
        statuses = []
        for axis in ('x', 'y'):
            values = {key: res[f'{axis}_{key}'] for key in core_indicators.INDICATOR_KEYS}
            values['J_um'] = res[f'J_{axis}_um']
            count = res[f'{axis}_reversal_count']
            level = self._level(values['J_um'])
            message = (f'motion {asm.motion_id} ({asm.name}): {count} reversals, '
                       f"J = {values['J_um']:.3f} um" if count else
                       f'motion {asm.motion_id} ({asm.name}): no reversal of {axis}')
            statuses.append(diagnostics.axis_status(
                f'{self._label}: {axis} axis motion', axis, values, level, message,
                {'reversals': count}))
        self._pub_diag.publish(diagnostics.diagnostic_array(statuses,
                                                            self.get_clock().now().to_msg()))

    def _on_get_indicators(self, request, response):
        if self._last is None:
            response.success = False
            response.message = 'no motion has completed yet'
        else:
            response.success = True
            response.message = messages.to_json(self._last)
        return response


def main(args=None):
    run_node(PerformanceMonitor, args)


if __name__ == '__main__':
    main()
