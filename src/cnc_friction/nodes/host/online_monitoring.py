"""
Online monitoring on the learning supervisor (parts its node holds).

Each reversal's indicators from the performance monitor go into the core ``OnlineMonitor``
(one stream per axis and reversal direction: the paper's J > J_r beside a degradation against
what the learned functions reached) while compensation is on; with ``learning.auto_relearn``
relearning starts by itself when it says learning is necessary, and with
``learning.auto_start`` after an ``~/evaluate`` that found it necessary.
"""
from __future__ import annotations

from collections.abc import Callable
import math

from std_msgs.msg import String

from ..protocol import messages
from ...core import modes
from ...core.learning import OnlineMonitor
from ...core.record import AXES
from ...core.strict_json import finite_or_none


def _metres(value_um) -> float:
    v = finite_or_none(value_um)
    return math.nan if v is None else v * 1e-6


class OnlineMonitoring:
    """
    The core monitor of the node (``monitor``), fed with the monitor node's reversal rows.

    Takes the node (logging), its parameters, its state, ``ignore(motion_id)`` (rows of
    motions that are not the machine at work: a learning runs, or the motion was a trial)
    and ``on_necessary()``: what the node does when monitoring calls learning necessary.
    """

    def __init__(self, node, params, state, ignore: Callable[[str], bool],
                 on_necessary: Callable[[], None]):
        self._node = node
        self._params = params
        self._state = state
        self._ignore = ignore
        self._on_necessary = on_necessary
        self._motion_modes: dict[str, str] = {}     # motion id -> the slave's mode for it
        self.monitor: OnlineMonitor | None = None
        self.renew()

    def renew(self) -> None:
        """Make a new monitor, for a new J_r or new monitoring.* settings."""
        self.monitor = OnlineMonitor(self._params['learning'].required_J_m,
                                     self._params['monitoring'], AXES)

    def reset(self, keep_references: bool = False) -> None:
        """Start monitoring over: for other functions (new references), or the same ones."""
        if keep_references:
            self.monitor.clear_recent()
        else:
            self.monitor.reset()
        self._state.publish(monitoring=self.monitor.summary(), monitoring_reasons=[])

    def note_slave_state(self, state: dict) -> None:
        """Remember the mode the slave runs a motion in (a row may not name it)."""
        motion_id = str(state.get('motion_id', ''))
        if state.get('motion_mode') and motion_id:
            self._motion_modes[motion_id] = state['motion_mode']
            while len(self._motion_modes) > 50:
                del self._motion_modes[next(iter(self._motion_modes))]

    def on_reversal_indicators(self, msg: String) -> None:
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
        if self._ignore(motion_id) or axis not in AXES or mode not in modes.learned_modes():
            return
        j_um = finite_or_none(row.get('J_um'))
        direction = row.get('direction')
        a = finite_or_none(row.get('reverse_acceleration_m_s2'))
        before = self._state['learning_necessary']
        necessary = self.monitor.update(
            axis, int(direction) if isinstance(direction, (int, float)) else 0,
            math.nan if a is None else a, _metres(j_um),
            _metres(row.get('tracking_error_abs_peak_um')))
        last = dict(self._state['last_J_um'], **{axis: j_um})
        reasons = self.monitor.reasons()
        self._state.publish(last_J_um=last, learning_necessary=necessary,
                            monitoring=self.monitor.summary(), monitoring_reasons=reasons)
        if necessary != before:
            if necessary:
                self._node.get_logger().warn('online monitoring: learning is necessary: '
                                             + '; '.join(reasons))
            self._state.publish_diagnostics()
        if necessary:
            self._on_necessary()


class AutomaticLearning:
    """
    A (re)learning that starts by itself, once the machine is free.

    ``learning.auto_relearn`` when learning is necessary, ``learning.auto_start`` after an
    ``~/evaluate`` that found it necessary. Takes the node (logging), its parameters, its
    state, ``start(trigger)`` (a warm-started learning: (reason not started or None, text))
    and ``can_start()`` (no motion or learning of ours or another host's runs).
    """

    def __init__(self, node, params, state, start: Callable[[str], tuple],
                 can_start: Callable[[], bool]):
        self._node = node
        self._params = params
        self._state = state
        self._start = start
        self._can_start = can_start
        self._pending: str | None = None

    def clear(self) -> None:
        """Forget what is pending: a learning started."""
        self._pending = None

    def arm(self, trigger: str) -> None:
        self._pending = trigger
        self.maybe_start()

    def arm_relearn(self, learning_running: bool) -> None:
        if self._params['learning.auto_relearn'] and self._state['learning_necessary'] \
                and not learning_running:
            self.arm('auto_relearn')

    def maybe_start(self) -> None:
        """Start a pending automatic (re)learning once the current motion has finished."""
        if self._pending is None or not self._can_start():
            return
        trigger, self._pending = self._pending, None
        try:
            reason, text = self._start(trigger)
        except Exception as exc:
            reason = f'internal error: {exc}'
        log = self._node.get_logger()
        if reason:
            log.warn(f'{trigger}: learning not started: {reason}')
            self._state.publish(reason=f'{trigger}: learning not started: {reason}')
        else:
            log.info(f'{trigger}: {text}')
