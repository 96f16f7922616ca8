"""
Evaluate and monitor online (Figure 6).

Is pulse characteristic parameter learning necessary?
"""
from __future__ import annotations

from collections import deque
import math


class OnlineMonitor:
    """
    Fed the evaluation function J of each reversal; learning is necessary when J > J_r.

    That is, J > J_r at `window` consecutive reversals, so that one outlier (a chip, a bump)
    does not trigger relearning. Invalid values (nan) are ignored rather than counted either
    way.
    """

    def __init__(self, required_J_m: float, window: int = 3):
        if not (math.isfinite(required_J_m) and required_J_m > 0.0):
            raise ValueError(f'required_J_m must be finite and > 0, got {required_J_m!r}')
        if int(window) != window or window < 1:
            raise ValueError(f'window must be a whole number >= 1, got {window!r}')
        self.required_J_m = float(required_J_m)
        self.window = int(window)
        self._recent: deque = deque(maxlen=self.window)
        self.reversal_count = 0

    def update(self, J_m: float) -> bool:
        """Add one reversal's J; returns learning_necessary after it."""
        if J_m is None or not math.isfinite(J_m):
            return self.learning_necessary
        self.reversal_count += 1
        self._recent.append(float(J_m))
        return self.learning_necessary

    @property
    def learning_necessary(self) -> bool:
        return (len(self._recent) == self.window
                and all(j > self.required_J_m for j in self._recent))

    @property
    def recent_J_m(self) -> tuple[float, ...]:
        return tuple(self._recent)

    def reset(self) -> None:
        """Forget the history, e.g. after new functions were learned."""
        self._recent.clear()
        self.reversal_count = 0


class AxisMonitors:
    """
    One OnlineMonitor per axis; learning is necessary when any axis says so.

    "window consecutive reversals" means reversals of one axis, so a good axis between the
    reversals of a bad one does not hide it (nor do two axes share one count).
    """

    def __init__(self, required_J_m: float, window: int = 3, axes=('x', 'y')):
        self.monitors = {a: OnlineMonitor(required_J_m, window) for a in axes}

    @property
    def required_J_m(self) -> float:
        return next(iter(self.monitors.values())).required_J_m

    @property
    def window(self) -> int:
        return next(iter(self.monitors.values())).window

    def update(self, axis: str, J_m: float) -> bool:
        """Add one reversal's J of ``axis``; returns learning_necessary after it."""
        self.monitors[axis].update(J_m)
        return self.learning_necessary

    @property
    def learning_necessary(self) -> bool:
        return any(m.learning_necessary for m in self.monitors.values())

    def reset(self) -> None:
        for m in self.monitors.values():
            m.reset()


def learning_necessary(J_um: dict, required_J_m: float) -> tuple[bool, str]:
    """
    Figure 6's first box: (is learning necessary, why) from a test motion's J per axis.

    J in um per axis (None: the axis had no reversal), against J_r.
    """
    required_um = required_J_m * 1e6
    necessary = any(v is not None and v > required_um for v in J_um.values())
    if all(v is None for v in J_um.values()):
        return necessary, 'no reversal in the test motion'
    return necessary, 'J > J_r: learning is necessary' if necessary else 'J <= J_r'
