"""
Evaluate and monitor online (Figure 6): is pulse characteristic parameter learning necessary.

The paper's rule is J > J_r. It misses a drift that the user sees (docs/method-learning.md,
"Online monitoring"): J is an RMS over the monitoring time and moves far less than the peak,
J_r sits above what the learning reached, and friction acts differently in each direction.
So every reversal is judged in its own stream, one per axis and reversal direction, by two
rules side by side:

- the paper's: J > J_r, where the learned functions met J_r (where even they did not, learning
  again cannot help and only a degradation counts);
- degradation: J or the peak tracking error more than a stated margin (relative, plus a floor
  for the measurement's resolution) above what the learned functions reached at that reverse
  acceleration. That reference is the median over the first
  compensated reversals of the stream near that reverse acceleration after the functions were
  put in use: the learning's own trial J is measured on the learning motion, which differs
  from the machine's motions by up to 25 % at the same reverse acceleration.

A stream says learning is necessary when a rule holds at a majority of its last ``window``
reversals: one outlier (a chip, a bump) cannot trigger it, and since each direction is its own
stream, alternating directions cannot hide a drift in one of them.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
import math

from ..params import param

# The stream of a reversal: (axis, direction), direction +1 or -1 (the new direction).
Stream = tuple


@dataclass
class MonitoringSettings:
    """The degradation rule's settings, beside the paper's J_r (docs/method-learning.md)."""

    window_reversals: int = param(
        5, 'reversals of one axis in one direction judged together: learning is necessary '
        'when a rule holds at a majority of them', 1, 99)
    reference_reversals: int = param(
        3, 'compensated reversals per axis, direction and reverse acceleration band after '
        'the functions were put in use whose median is what they reached there', 1, 99)
    J_margin: float = param(
        0.15, 'relative rise of J over its reference that counts as a degradation', 0.01, 10.0)
    peak_margin: float = param(
        0.25, 'relative rise of the peak tracking error over its reference that counts as a '
        'degradation', 0.01, 10.0)
    J_floor_m: float = param(
        0.3e-6, 'rise of J that never counts as a degradation, whatever the margin: what '
        "the encoder's luck moves it by on the calibrated drive", 0.0, 1e-4)
    peak_floor_m: float = param(
        1.0e-6, 'rise of the peak tracking error that never counts as a degradation: one '
        'count of the 1 um motor encoder of the calibrated drive', 0.0, 1e-4)
    band_ratio: float = param(
        1.25, 'reverse accelerations within this factor of a reference share it', 1.01, 10.0)

    def validate(self) -> list[str]:
        """Reasons these settings are unusable; empty when they are fine."""
        reasons = []
        for f in ('J_margin', 'peak_margin', 'J_floor_m', 'peak_floor_m', 'band_ratio'):
            v = getattr(self, f)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                reasons.append(f'{f} must be a finite number, got {v!r}')
        for f in ('window_reversals', 'reference_reversals'):
            v = getattr(self, f)
            if isinstance(v, bool) or int(v) != v or v < 1:
                reasons.append(f'{f} must be a whole number >= 1, got {v!r}')
        if not reasons and self.band_ratio <= 1.0:
            reasons.append(f'band_ratio must be > 1, got {self.band_ratio!r}')
        return reasons


def stream_key(stream: Stream) -> str:
    """Text form of a stream: "x+" or "x-"."""
    axis, direction = stream
    return f"{axis}{'+' if direction > 0 else '-'}"


@dataclass(frozen=True)
class Judgement:
    """One reversal as the monitor judged it (ratios nan while its reference is being set)."""

    stream: Stream
    reverse_acceleration_m_s2: float
    J_m: float
    peak_m: float
    J_ratio: float          # J over its reference
    peak_ratio: float       # peak over its reference
    above_J_r: bool
    degraded: bool

    @property
    def judged(self) -> bool:
        return math.isfinite(self.J_ratio)


@dataclass
class _Band:
    log_a: float
    J_m: list = field(default_factory=list)
    peak_m: list = field(default_factory=list)

    def reference(self) -> tuple[float, float]:
        return _median(self.J_m), _median(self.peak_m)


def _median(values) -> float:
    s = sorted(values)
    n = len(s)
    if n == 0:
        return math.nan
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


class StreamMonitor:
    """One axis in one reversal direction: its references per band and its last reversals."""

    def __init__(self, stream: Stream, required_J_m: float, settings: MonitoringSettings):
        self.stream = stream
        self.required_J_m = required_J_m
        self.settings = settings
        self.bands: list[_Band] = []
        self.recent: deque = deque(maxlen=settings.window_reversals)
        self.reversal_count = 0

    def _band(self, a: float) -> _Band:
        log_a = math.log(a)
        half = math.log(self.settings.band_ratio)
        near = [b for b in self.bands if abs(b.log_a - log_a) <= half]
        if near:
            return min(near, key=lambda b: abs(b.log_a - log_a))
        band = _Band(log_a)
        self.bands.append(band)
        return band

    def update(self, reverse_acceleration_m_s2: float, J_m: float, peak_m: float) -> Judgement:
        s = self.settings
        self.reversal_count += 1
        above = degraded = False
        J_ratio = peak_ratio = math.nan
        a = reverse_acceleration_m_s2
        if math.isfinite(a) and a > 0.0:
            band = self._band(a)
            if len(band.J_m) < s.reference_reversals:
                band.J_m.append(J_m)
                band.peak_m.append(peak_m)
            else:
                J_ref, peak_ref = band.reference()
                J_ratio = J_m / J_ref if J_ref > 0.0 else math.inf
                peak_ratio = peak_m / peak_ref if peak_ref > 0.0 else math.inf
                degraded = (J_m > J_ref * (1.0 + s.J_margin) + s.J_floor_m
                            or peak_m > peak_ref * (1.0 + s.peak_margin) + s.peak_floor_m)
                # J > J_r calls for learning only where the learned functions met J_r: where
                # they did not, learning again on the same machine cannot either.
                above = J_m > self.required_J_m >= J_ref
        judgement = Judgement(self.stream, a, J_m, peak_m, J_ratio, peak_ratio, above, degraded)
        self.recent.append(judgement)
        return judgement

    def _majority(self, attribute: str) -> bool:
        needed = self.settings.window_reversals // 2 + 1
        return sum(getattr(j, attribute) for j in self.recent) >= needed

    @property
    def above_J_r(self) -> bool:
        return self._majority('above_J_r')

    @property
    def degraded(self) -> bool:
        return self._majority('degraded')

    @property
    def learning_necessary(self) -> bool:
        return self.above_J_r or self.degraded

    def summary(self) -> dict:
        """For the state and /diagnostics: the last reversals' medians, in um and ratios."""
        judged = [j for j in self.recent if j.judged]
        rules = [r for r, on in (('J > J_r', self.above_J_r), ('degraded', self.degraded))
                 if on]
        return {'reversals': self.reversal_count, 'learning_necessary': self.learning_necessary,
                'rules': rules,
                'J_um': _median([j.J_m for j in self.recent]) * 1e6 if self.recent else None,
                'peak_um': (_median([j.peak_m for j in self.recent]) * 1e6
                            if self.recent else None),
                'J_ratio': _median([j.J_ratio for j in judged]) if judged else None,
                'peak_ratio': _median([j.peak_ratio for j in judged]) if judged else None,
                'references': len(self.bands)}

    def reason(self) -> str:
        """Why this stream says learning is necessary ('' when it does not)."""
        if not self.learning_necessary:
            return ''
        n, w = self.settings.window_reversals // 2 + 1, len(self.recent)
        key = stream_key(self.stream)
        if self.degraded:
            judged = [j for j in self.recent if j.degraded]
            J_ratio = _median([j.J_ratio for j in judged])
            peak_ratio = _median([j.peak_ratio for j in judged])
            return (f'{key}: degraded at {len(judged)} of the last {w} reversals (at least {n}):'
                    f' J {J_ratio:.2f}x and peak {peak_ratio:.2f}x of what the learned '
                    f'functions reached (margins +{100 * self.settings.J_margin:.0f} % + '
                    f'{self.settings.J_floor_m * 1e6:g} um and '
                    f'+{100 * self.settings.peak_margin:.0f} % + '
                    f'{self.settings.peak_floor_m * 1e6:g} um)')
        above = [j for j in self.recent if j.above_J_r]
        return (f'{key}: J > J_r = {self.required_J_m * 1e6:g} um at {len(above)} of the last '
                f'{w} reversals (at least {n}), median J '
                f'{_median([j.J_m for j in above]) * 1e6:.2f} um')


class OnlineMonitor:
    """
    Every axis in both reversal directions; learning is necessary when any stream says so.

    Fed one reversal at a time (axis, direction, reverse acceleration, J, peak tracking error).
    ``reset()`` when other functions are put in use: their references are set anew.
    """

    def __init__(self, required_J_m: float, settings: MonitoringSettings | None = None,
                 axes=('x', 'y')):
        if not (isinstance(required_J_m, (int, float)) and math.isfinite(required_J_m)
                and required_J_m > 0.0):
            raise ValueError(f'required_J_m must be finite and > 0, got {required_J_m!r}')
        settings = settings or MonitoringSettings()
        reasons = settings.validate()
        if reasons:
            raise ValueError('inconsistent monitoring settings: ' + '; '.join(reasons))
        self.required_J_m = float(required_J_m)
        self.settings = settings
        self.axes = tuple(axes)
        self.streams = {(a, d): StreamMonitor((a, d), self.required_J_m, settings)
                        for a in self.axes for d in (+1, -1)}

    def update(self, axis: str, direction: int, reverse_acceleration_m_s2: float, J_m: float,
               peak_m: float) -> bool:
        """Add one reversal; returns learning_necessary after it. Invalid values are ignored."""
        stream = (axis, +1 if direction > 0 else -1)
        values = (J_m, peak_m)
        if stream in self.streams and direction != 0 and all(
                v is not None and math.isfinite(v) and v >= 0.0 for v in values):
            self.streams[stream].update(float(reverse_acceleration_m_s2), float(J_m),
                                        float(peak_m))
        return self.learning_necessary

    @property
    def learning_necessary(self) -> bool:
        return any(m.learning_necessary for m in self.streams.values())

    def reasons(self) -> list[str]:
        """Which axis, which direction, and by how much (empty when nothing is necessary)."""
        return [m.reason() for m in self.streams.values() if m.learning_necessary]

    def summary(self) -> dict:
        return {stream_key(k): m.summary() for k, m in self.streams.items()}

    def clear_recent(self) -> None:
        """Forget the last reversals, keep the references (the same functions stay in use)."""
        for m in self.streams.values():
            m.recent.clear()

    def reset(self) -> None:
        """Forget the references and the history, e.g. after new functions were learned."""
        self.streams = {k: StreamMonitor(k, self.required_J_m, self.settings)
                        for k in self.streams}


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
