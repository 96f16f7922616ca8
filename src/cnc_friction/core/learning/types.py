"""
What the learners exchange with whoever runs the trials, and what they hand back.

A channel is whatever the compensation keeps one pair of functions for: an axis name ("x")
or, with per-direction learning, (axis, direction) with direction +1/-1 the new direction of
motion after the reversal. The learners only need channels to be hashable and ordered the
same way every time; channel_key / parse_channel_key give them a text form for files.
"""
from __future__ import annotations

from collections.abc import Hashable, Iterable, Mapping
from dataclasses import dataclass, field
import math

from ..duration_function import DurationFunction
from ..grnn import GRNN

Channel = Hashable

STAGES = ('interval_measurement', 'pulse_duration_learning', 'coarse_learning_stage',
          'fine_learning_stage')


class LearningError(RuntimeError):
    """Learning could not produce functions (e.g. every trial of a channel failed)."""


def default_channels(per_direction: bool, axes: Iterable[str] = ('x', 'y')) -> tuple:
    """Return the channels learned: one per axis, or one per axis and new direction."""
    if per_direction:
        return tuple((axis, direction) for axis in axes for direction in (+1, -1))
    return tuple(axes)


def channel_key(channel: Channel) -> str:
    """Text form of a channel: "x", or "x+" / "x-" per direction."""
    if isinstance(channel, str):
        return channel
    axis, direction = channel
    return f"{axis}{'+' if direction > 0 else '-'}"


def parse_channel_key(key: str) -> Channel:
    if key.endswith('+'):
        return (key[:-1], +1)
    if key.endswith('-'):
        return (key[:-1], -1)
    return key


@dataclass(frozen=True)
class PulseSetting:
    """One trapezoidal compensation pulse: amplitude A, duration Td, rise time T_r."""

    amplitude_m_s: float
    duration_s: float
    rise_time_s: float


@dataclass(frozen=True)
class Trial:
    """
    One learning motion: a sinusoid at one reverse acceleration, all axes at once.

    pulses holds, per channel, the pulse to apply at that channel's reversals, or None for
    no compensation. Treat it as read-only.
    """

    reverse_acceleration_m_s2: float
    pulses: Mapping[Channel, PulseSetting | None]
    monitoring_time_s: float
    stage: str
    note: str = ''


@dataclass(frozen=True)
class ChannelResult:
    """
    What one trial measured for one channel (over the monitoring time after reversals).

    J_m: evaluation function J; J_D_m: pulse duration learning evaluation function J_D;
    transition_time_s: reversal to peak error (the interval measurement's T(a));
    decay_time_s: peak error to the error's disappearance.
    """

    J_m: float
    J_D_m: float
    peak_error_m: float = math.nan
    transition_time_s: float = math.nan
    decay_time_s: float = math.nan


@dataclass(frozen=True)
class TrialResult:
    """The result of one trial. valid=False: a fault; no value of it is ever used."""

    per_channel: Mapping[Channel, ChannelResult]
    machine_time_s: float
    valid: bool = True
    reason: str = ''


def _floats(values) -> tuple[float, ...]:
    return tuple(math.nan if v is None else float(v) for v in values)


def _plain(values) -> list:
    """Floats for JSON: nan (not measured) becomes None, which strict JSON can hold."""
    return [float(v) if math.isfinite(v) else None for v in values]


@dataclass(frozen=True)
class ChannelFunctions:
    """The learned functions of one channel and the learning points they came from."""

    duration_function: DurationFunction        # optimal pulse duration function
    amplitude_function: GRNN                   # optimal pulse amplitude function
    interval_accelerations_m_s2: tuple[float, ...]
    transition_times_s: tuple[float, ...]      # T(a_i); nan where not measured
    duration_accelerations_m_s2: tuple[float, ...]
    optimal_durations_s: tuple[float, ...]     # Td*(a_i)
    duration_J_D_m: tuple[float, ...]
    duration_amplitudes_m_s: tuple[float, ...]  # amplitude of the smallest J_D at a_i
    coarse_accelerations_m_s2: tuple[float, ...]
    coarse_amplitudes_m_s: tuple[float, ...]   # coarse pulse amplitude array
    coarse_J_m: tuple[float, ...]
    optimal_accelerations_m_s2: tuple[float, ...]
    optimal_amplitudes_m_s: tuple[float, ...]  # optimal pulse amplitude array
    optimal_J_m: tuple[float, ...]             # nan: not searched (efficient learner)

    def to_dict(self) -> dict:
        out = {name: _plain(getattr(self, name)) for name in _POINT_FIELDS}
        out['duration_function'] = self.duration_function.to_parameters()
        out['amplitude_function'] = self.amplitude_function.to_parameters()
        return out

    @classmethod
    def from_dict(cls, data: Mapping) -> 'ChannelFunctions':
        return cls(duration_function=DurationFunction.from_parameters(
                       dict(data['duration_function'])),
                   amplitude_function=GRNN.from_parameters(dict(data['amplitude_function'])),
                   **{name: _floats(data[name]) for name in _POINT_FIELDS})


_POINT_FIELDS = ('interval_accelerations_m_s2', 'transition_times_s',
                 'duration_accelerations_m_s2', 'optimal_durations_s', 'duration_J_D_m',
                 'duration_amplitudes_m_s',
                 'coarse_accelerations_m_s2', 'coarse_amplitudes_m_s', 'coarse_J_m',
                 'optimal_accelerations_m_s2', 'optimal_amplitudes_m_s', 'optimal_J_m')


@dataclass(frozen=True)
class LearnedFunctions:
    """Everything a learning run hands back: per channel the two functions and their points."""

    channels: Mapping[Channel, ChannelFunctions]
    rise_time_s: float
    learner: str
    trial_count: int
    machine_time_s: float
    notes: tuple[str, ...] = field(default=())
    # The reconstructed Tm at the interval accelerations a_min, a_1, a_2, a_max (the
    # interval measurement's t3 - t0), kept so that relearning by rescaling, which measures
    # no intervals, judges its trials over the same Tm(a); () when not known (old files).
    monitoring_times_s: tuple[float, ...] = field(default=())

    def pulse(self, channel: Channel, reverse_acceleration_m_s2: float) -> PulseSetting:
        """Pulse parameters at a reversal, from the two functions (Figure 6)."""
        functions = self.channels[channel]
        return PulseSetting(float(functions.amplitude_function(reverse_acceleration_m_s2)),
                            float(functions.duration_function(reverse_acceleration_m_s2)),
                            self.rise_time_s)

    def pulse_function_maps(self) -> tuple[dict, dict]:
        """
        Return (amplitude functions, duration functions) keyed (axis, direction).

        The direction is 0 for a per-axis channel: the keys compensation.PulseFunctions
        looks up.
        """
        amplitude, duration = {}, {}
        for ch, functions in self.channels.items():
            key = (ch, 0) if isinstance(ch, str) else (ch[0], int(ch[1]))
            amplitude[key] = functions.amplitude_function
            duration[key] = functions.duration_function
        return amplitude, duration

    def to_dict(self) -> dict:
        """Plain data (JSON-safe): kept so that learned functions survive a restart."""
        return {'learner': self.learner, 'rise_time_s': self.rise_time_s,
                'trial_count': self.trial_count, 'machine_time_s': self.machine_time_s,
                'notes': list(self.notes),
                'monitoring_times_s': [float(t) for t in self.monitoring_times_s],
                'channels': {channel_key(ch): f.to_dict() for ch, f in self.channels.items()}}

    @classmethod
    def from_dict(cls, data: Mapping) -> 'LearnedFunctions':
        return cls(channels={parse_channel_key(k): ChannelFunctions.from_dict(v)
                             for k, v in data['channels'].items()},
                   rise_time_s=float(data['rise_time_s']), learner=str(data['learner']),
                   trial_count=int(data['trial_count']),
                   machine_time_s=float(data['machine_time_s']),
                   notes=tuple(str(n) for n in data.get('notes', ())),
                   monitoring_times_s=tuple(float(t) for t in
                                            data.get('monitoring_times_s', ())))
