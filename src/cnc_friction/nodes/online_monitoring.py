"""
Online monitoring on the learning supervisor (a mixin of its node).

Per-reversal J from the performance monitor goes into core ``AxisMonitors`` (one monitor
per axis) while compensation is on; with ``learning.auto_relearn`` relearning starts by
itself when they say learning is necessary, and with ``learning.auto_start`` after an
``~/evaluate`` that found it necessary.
"""
from __future__ import annotations

import math

from std_msgs.msg import String

from . import messages
from .messages import EXECUTING
from ..core import modes
from ..core.learning import AxisMonitors
from ..core.record import AXES
from ..core.strict_json import finite_or_none


class OnlineMonitoring:
    """The monitors of the node (``_monitors``) and the automatic (re)learning they start."""

    def _new_monitors(self) -> None:
        s = self.params['learning']
        self._monitors = AxisMonitors(s.required_J_m, self.params['learning.monitor_window'],
                                      AXES)

    def _reset_monitors(self) -> None:
        self._monitors.reset()

    def _on_reversal_indicators(self, msg: String) -> None:
        try:
            row = messages.read_json(msg)
        except ValueError:
            return
        motion_id = str(row.get('motion_id', ''))
        axis = row.get('axis')
        # Learning trials are not the machine at work; only compensated motions count.
        if self._learning is not None or motion_id in self._learning_motions \
                or axis not in self._monitors.monitors \
                or self._motion_modes.get(motion_id) not in modes.learned_modes():
            return
        j_um = finite_or_none(row.get('J_um'))
        before = self._state['learning_necessary']
        necessary = self._monitors.update(axis, math.nan if j_um is None else j_um * 1e-6)
        last = dict(self._state['last_J_um'], **{axis: j_um})
        self._publish_state(last_J_um=last, learning_necessary=necessary)
        if necessary != before:
            if necessary:
                self.get_logger().warn(
                    f'online monitoring: J > J_r at the last {self._monitors.window} '
                    f'reversals of {axis}: learning is necessary')
            self._publish_diagnostics()
        if necessary:
            self._arm_auto_relearn()

    def _arm_auto_relearn(self) -> None:
        if self.params['learning.auto_relearn'] and self._state['learning_necessary'] \
                and self._learning is None:
            self._auto_pending = 'auto_relearn'
            self._maybe_auto_start()

    def _maybe_auto_start(self) -> None:
        """Start a pending automatic (re)learning once the current motion has finished."""
        if self._auto_pending is None or self.busy or self._slave_state is None \
                or self._slave_state.get('state') == EXECUTING:
            return
        trigger, self._auto_pending = self._auto_pending, None
        try:
            reason, text = self._start_learning(trigger, warm=True)
        except Exception as exc:
            reason = f'internal error: {exc}'
        if reason:
            self.get_logger().warn(f'{trigger}: learning not started: {reason}')
            self._publish_state(reason=f'{trigger}: learning not started: {reason}')
        else:
            self.get_logger().info(f'{trigger}: {text}')
