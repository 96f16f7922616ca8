"""
Running a learning trial.

This is the one place that turns a Trial into a motion and pulse functions, and a servo
record back into a TrialResult.

The learning session (session.py), which the learning supervisor node (through the graph)
and ``learn_offline`` (through the core runner) both drive, uses these functions, so a
trial means the same thing in both.
"""
from __future__ import annotations

import math

from .settings import LearningSettings
from .types import ChannelResult, LearnedFunctions, Trial, TrialResult
from .. import modes
from ..compensation import PulseFunctions
from ..duration_function import DurationFunction
from ..grnn import GRNN
from ..indicators import (decay_time_s, duration_learning_evaluation_JD_m,
                          evaluation_function_J_m, monitoring_samples, transition_time_s)
from ..record import AXES, ServoRecord
from ..trajectory import MotionProgram, reversal_motion, sinusoid

# A reversal is matched to the one the program expects within this many samples.
MATCH_SAMPLES = 5


def channel_axis_direction(channel) -> tuple[str, int]:
    """(axis, direction key): direction 0 for a per-axis channel."""
    if isinstance(channel, str):
        return channel, 0
    return channel[0], int(channel[1])


def trial_program(trial: Trial, settings: LearningSettings,
                  start_m=(0.0, 0.0)) -> MotionProgram:
    """
    Return the learning motion at the trial's reverse acceleration, both axes at once.

    Per-direction learning needs a smooth reversal into each direction: three reversals
    (into -1, +1, -1) instead of one, or two sinusoid periods.
    """
    both = any(not isinstance(ch, str) for ch in trial.pulses)
    a = trial.reverse_acceleration_m_s2
    if settings.learning_motion == 'sinusoid':
        return sinusoid(a, settings.learning_half_period_s, axes=AXES, start_m=start_m,
                        direction=+1, periods=2 if both else 1)
    # The approach follows the trial's own monitoring time (settings.approach_s).
    return reversal_motion(a, settings.approach_s(trial.monitoring_time_s), axes=AXES,
                           start_m=start_m, reversals=3 if both else 1)


def trial_functions(trial: Trial, mode: str = 'pulse') -> PulseFunctions:
    """
    Return constant pulse functions carrying each channel's trial pulse (none where None).

    The learner works in the velocity pulse's units; the mode's row (core/modes.py,
    ``Function.learner_scale``) turns them into the mode's own.
    """
    scale, duration_scale = modes.mode(mode).learner_scales
    f = PulseFunctions()
    for ch, pulse in trial.pulses.items():
        if pulse is None:
            continue
        key = channel_axis_direction(ch)
        f.amplitude[key] = GRNN([1.0], [pulse.amplitude_m_s * scale], smoothing=1.0)
        f.duration[key] = DurationFunction([1.0], [pulse.duration_s * duration_scale])
    return f


def learned_pulse_functions(learned: LearnedFunctions, mode: str = 'pulse') -> PulseFunctions:
    """
    Return the learned functions as the compensation uses them.

    Position pulse: amplitude in metres; feed-forward: current in A, build-up distance in m.
    """
    amplitude, duration = learned.pulse_function_maps()
    scale, duration_scale = modes.mode(mode).learner_scales
    if scale != 1.0:
        amplitude = {k: _scaled(g, scale) for k, g in amplitude.items()}
    if duration_scale != 1.0:
        duration = {k: DurationFunction(d.points_acceleration_m_s2,
                                        d.points_duration_s * duration_scale)
                    for k, d in duration.items()}
    return PulseFunctions(amplitude=dict(amplitude), duration=dict(duration))


def _scaled(grnn: GRNN, factor: float) -> GRNN:
    """Return the same GRNN with its outputs times ``factor`` (m/s to m for the position pulse)."""
    p = grnn.to_parameters()
    return GRNN(p['points_acceleration_m_s2'], [v * factor for v in p['points_amplitude_m_s']],
                smoothing=p['smoothing'], input_scale=p['input_scale'])


def _expected_reversal(program: MotionProgram, channel) -> tuple[float, int]:
    axis, direction = channel_axis_direction(channel)
    times = program.metadata['reversal_times_s']
    if direction == 0:
        return times[0]
    return next(t for t in times if t[1] == direction)


def evaluate_trial(record: ServoRecord, trial: Trial, program: MotionProgram,
                   valid: bool = True, reason: str = '') -> TrialResult:
    """
    Return per channel J, J_D, peak, transition and decay time of the trial.

    Each is taken over the monitoring time after the channel's reversal; a channel whose
    reversal is missing gets no result.
    """
    if not valid:
        return TrialResult({}, program.duration_s, valid=False, reason=reason)
    ts = record.sample_period_s
    n = monitoring_samples(trial.monitoring_time_s, ts)
    per = {}
    for ch in trial.pulses:
        axis, _ = channel_axis_direction(ch)
        t_expected, direction = _expected_reversal(program, ch)
        match = [r for r in record.reversals_of(axis) if r.direction == direction
                 and abs(r.time_s - t_expected) <= MATCH_SAMPLES * ts]
        if not match:
            continue
        k = match[0].index
        e = record.tracking_error_m(axis)[k:k + n]
        if e.size < n or not all(math.isfinite(v) for v in e):
            continue
        per[ch] = ChannelResult(J_m=evaluation_function_J_m(e),
                                J_D_m=duration_learning_evaluation_JD_m(e),
                                peak_error_m=float(max(abs(e))),
                                transition_time_s=transition_time_s(e, ts),
                                decay_time_s=decay_time_s(e, ts))
    return TrialResult(per, program.duration_s)
