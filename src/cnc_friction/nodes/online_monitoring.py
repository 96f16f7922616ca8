"""
Online monitoring on the learning supervisor (a mixin of its node).

Each reversal's indicators from the performance monitor go into the core ``OnlineMonitor``
(one stream per axis and reversal direction: the paper's J > J_r beside a degradation against
what the learned functions reached) while compensation is on; with ``learning.auto_relearn``
relearning starts by itself when it says learning is necessary, and with
``learning.auto_start`` after an ``~/evaluate`` that found it necessary.
"""
from __future__ import annotations

import math

from std_msgs.msg import String

from . import messages
from .messages import EXECUTING
from ..core import modes
from ..core.learning import OnlineMonitor
from ..core.record import AXES
from ..core.strict_json import finite_or_none


def _metres(value_um) -> float:
    v = finite_or_none(value_um)
    return math.nan if v is None else v * 1e-6


class OnlineMonitoring:
    """The monitor of the node (``_monitors``) and the automatic (re)learning it starts."""

    def _new_monitors(self) -> None:
        self._monitors = OnlineMonitor(self.params['learning'].required_J_m,
                                       self.params['monitoring'], AXES)

    def _reset_monitors(self, keep_references: bool = False) -> None:
        """Start monitoring over: for other functions (new references), or the same ones."""
        if keep_references:
            self._monitors.clear_recent()
        else:
            self._monitors.reset()
        self._publish_state(monitoring=self._monitors.summary(), monitoring_reasons=[])

    def _on_reversal_indicators(self, msg: String) -> None:
        try:
            row = messages.read_json(msg)
        except ValueError:
            return
        motion_id = str(row.get('motion_id', ''))
        axis = row.get('axis')
        # The row names the motion's mode (the monitor's); the slave's state, the fallback,
        # may come later than the row.
        mode = row.get('motion_mode') or self._motion_modes.get(motion_id)
        # Learning trials are not the machine at work; only compensated motions count.
        if self._learning is not None or motion_id in self._learning_motions \
                or axis not in AXES or mode not in modes.learned_modes():
            return
        j_um = finite_or_none(row.get('J_um'))
        direction = row.get('direction')
        a = finite_or_none(row.get('reverse_acceleration_m_s2'))
        before = self._state['learning_necessary']
        necessary = self._monitors.update(
            axis, int(direction) if isinstance(direction, (int, float)) else 0,
            math.nan if a is None else a, _metres(j_um),
            _metres(row.get('tracking_error_abs_peak_um')))
        last = dict(self._state['last_J_um'], **{axis: j_um})
        reasons = self._monitors.reasons()
        self._publish_state(last_J_um=last, learning_necessary=necessary,
                            monitoring=self._monitors.summary(), monitoring_reasons=reasons)
        if necessary != before:
            if necessary:
                self.get_logger().warn('online monitoring: learning is necessary: '
                                       + '; '.join(reasons))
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
