"""
Friction compensation at axis reversals: the trapezoidal velocity pulse of the paper.

For comparison, also the rectangular position pulse of the earlier method (Mei et al.).

At the sample where the position command reverses (dP(k) dP(k-1) < 0), the pulse starts
in the new direction of motion; its amplitude and duration come from the optimal pulse
amplitude function and the optimal pulse duration function of the reverse acceleration,
per axis and optionally per direction.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .duration_function import DurationFunction
from .grnn import GRNN
from .params import param
from .reversal import ReversalDetector

MODES = ('none', 'dob', 'dob_paper', 'pulse', 'position_pulse')
# The modes whose functions of the reverse acceleration the Figure 6 learning tunes.
LEARNED_MODES = ('pulse', 'position_pulse')
DIRECTIONS = (1, -1)


def trapezoid_value(t_s: float, amplitude: float, duration_s: float, rise_time_s: float) -> float:
    """
    Return the trapezoidal compensation pulse (reconstructed equation, docs/method.md).

    Rises linearly over the rise time Tr, holds the amplitude A, falls over Tr to zero at
    the duration Td; when Td < 2 Tr it is a triangle of height A Td / (2 Tr).
    ``t_s`` is the time since the pulse started; the first sample of a pulse has t = Ts.
    """
    if t_s <= 0.0 or t_s >= duration_s:
        return 0.0
    if rise_time_s <= 0.0:
        return amplitude
    f = t_s / rise_time_s
    g = (duration_s - t_s) / rise_time_s
    if g < f:
        f = g
    return amplitude * (f if f < 1.0 else 1.0)


def rectangle_value(t_s: float, amplitude: float, duration_s: float) -> float:
    """Return the rectangular pulse of the earlier method: A for 0 < t <= Td."""
    return amplitude if 0.0 < t_s <= duration_s else 0.0


@dataclass
class CompensationParams:
    mode: str = param('none', 'friction compensation in use', choices=MODES)
    rise_time_s: float = param(0.002, 'trapezoidal pulse rise time Tr (a constant)',
                               0.0, 0.1)
    max_amplitude_m_s: float = param(0.05, 'velocity pulse amplitude never exceeds this',
                                     0.0, 1.0)
    max_position_amplitude_m: float = param(1.0e-4, 'position pulse amplitude limit',
                                            0.0, 1.0e-2)
    reversal_deadband_m: float = param(1.0e-12, 'position-command differences within '
                                       'this count as standstill', 0.0, 1.0e-6)


@dataclass
class PulseFunctions:
    """
    Amplitude and duration functions per channel: (axis, direction), direction 0 = both.

    The velocity pulse's amplitude is in m/s, the position pulse's in m: one container
    serves both methods, the mode says how the amplitude is used.
    """

    amplitude: dict = field(default_factory=dict)   # channel -> GRNN (callable a -> A)
    duration: dict = field(default_factory=dict)    # channel -> DurationFunction

    @staticmethod
    def constant(amplitude: float, duration_s: float, axes=('x', 'y')) -> 'PulseFunctions':
        """Return a hand-set pulse: one amplitude and duration at every reverse acceleration."""
        f = PulseFunctions()
        for a in axes:
            f.amplitude[(a, 0)] = GRNN([1.0], [amplitude], smoothing=1.0)
            f.duration[(a, 0)] = DurationFunction([1.0], [duration_s])
        return f

    def lookup(self, axis: str, direction: int):
        """(amplitude function, duration function) for a reversal into ``direction``."""
        key = (axis, direction) if (axis, direction) in self.amplitude else (axis, 0)
        if key not in self.amplitude or key not in self.duration:
            return None
        return self.amplitude[key], self.duration[key]

    def channels(self) -> list:
        return sorted(set(self.amplitude) & set(self.duration))


class AxisCompensator:
    """Reversal detection plus the pulse generator of one axis, run every servo period."""

    def __init__(self, axis: str, params: CompensationParams, sample_period_s: float,
                 functions: PulseFunctions | None = None):
        self.axis = axis
        self.p = params
        self.ts = sample_period_s
        self.detector = ReversalDetector(sample_period_s, params.reversal_deadband_m)
        self.functions = functions or PulseFunctions()
        self.velocity = params.mode == 'pulse'
        self.position = params.mode == 'position_pulse'
        self.reset()

    def reset(self, position_m: float | None = None) -> None:
        self.detector.reset(position_m)
        self.active = False
        self.t_s = 0.0
        self.amplitude = 0.0
        self.duration_s = 0.0
        self.last_reversal = None   # (index, direction, reverse acceleration, A, Td)

    def update(self, k: int, position_command_m: float) -> tuple[float, float]:
        """(velocity pulse m/s, position pulse m) for sample k."""
        direction = self.detector.update(position_command_m)
        if direction:
            a = self.detector.reverse_acceleration_m_s2
            amp, dur = 0.0, 0.0
            fns = self.functions.lookup(self.axis, direction) if (
                self.velocity or self.position) else None
            if fns is not None:
                limit = (self.p.max_amplitude_m_s if self.velocity
                         else self.p.max_position_amplitude_m)
                amp = min(max(float(fns[0](a)), 0.0), limit)
                dur = max(float(fns[1](a)), 0.0)
            # The pulse acts in the new direction of motion.
            self.amplitude = amp if direction > 0 else -amp
            self.duration_s = dur
            self.t_s = 0.0
            self.active = dur > 0.0 and amp > 0.0
            self.last_reversal = (k, direction, a, amp, dur)
        if not self.active:
            return 0.0, 0.0
        self.t_s += self.ts
        if self.velocity:
            v = trapezoid_value(self.t_s, self.amplitude, self.duration_s, self.p.rise_time_s)
            out = (v, 0.0)
        else:
            out = (0.0, rectangle_value(self.t_s, self.amplitude, self.duration_s))
        if self.t_s >= self.duration_s:
            self.active = False
        return out
