"""
The learner: ask/tell around a generator that is the learning procedure.

The procedure (paper.py or efficient.py) is written as straight-line code that yields a Trial
and receives its TrialResult; Learner turns that into ask() / tell() so that the ROS learning
supervisor can run each trial through the node graph, and the core runner offline, with one
and the same algorithm. The machinery shared by both procedures lives here: running one trial
with its retry, running the per-channel searches side by side, the interval measurement, and
building the functions.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
import dataclasses
from dataclasses import dataclass, field
import math

import numpy as np

from .efficient import efficient_procedure
from .paper import paper_procedure
from .progress import LearningProgress
from .relearning import factors_procedure, rescale_procedure
from .search import SearchOutcome
from .settings import LearningSettings
from .types import (Channel, channel_key, ChannelFunctions, ChannelResult, default_channels,
                    LearnedFunctions, LearningError, Trial, TrialResult)
from ..duration_function import DurationFunction
from ..grnn import GRNN
from ..indicators import monitoring_time_at_s


# Which number of a ChannelResult each stage judges by, and what makes it usable.
def _transition(r: ChannelResult) -> float:
    return r.transition_time_s if r.transition_time_s > 0.0 else math.nan


def _j_d(r: ChannelResult) -> float:
    return r.J_D_m if r.J_D_m >= 0.0 else math.nan


def _j(r: ChannelResult) -> float:
    return r.J_m if r.J_m >= 0.0 else math.nan


CRITERIA: dict[str, Callable[[ChannelResult], float]] = {
    'transition_time_s': _transition, 'J_D_m': _j_d, 'J_m': _j}


@dataclass
class ChannelPoints:
    """Learning points of one channel as they accumulate."""

    transition_times_s: list = field(default_factory=list)          # per anchor, nan if none
    duration: list = field(default_factory=list)   # (a, Td, J_D, amplitude at the J_D optimum)
    coarse: list = field(default_factory=list)     # (a, A, J)
    fine: list = field(default_factory=list)       # (a, A, J)


class Learner:
    """
    Pulse characteristic parameter learning in ask/tell form.

    settings.learner chooses the procedure ("paper" or "efficient"); initial (the functions
    in use) warm-starts relearning after a friction change. ask() returns the next Trial, or
    None when learning is over; tell() takes that trial's result. A trial is asked again
    (note "retry") when its result is invalid or lacks a value for a channel being searched.
    """

    def __init__(self, settings: LearningSettings, channels: Iterable[Channel] | None = None,
                 initial: LearnedFunctions | None = None):
        reasons = settings.validate()
        if reasons:
            raise ValueError('inconsistent learning settings: ' + '; '.join(reasons))
        self.settings = dataclasses.replace(settings)  # a copy: later edits do not leak in
        self.channels = tuple(channels) if channels is not None else \
            default_channels(settings.per_direction)
        if not self.channels:
            raise ValueError('no channels to learn')
        self.initial = initial
        self.points = {ch: ChannelPoints() for ch in self.channels}
        self.active = list(self.channels)        # channels still being learned
        self.duration_functions: dict = {}
        self.notes: list[str] = []
        self.history: list[tuple[Trial, TrialResult]] = []
        self.trial_count = 0
        self.machine_time_s = 0.0
        self.expected_total_trials = 1
        self._stage = 'start'
        # Reconstructed Tm at the anchors (docs/method-learning.md), set by the interval
        # measurement (relearning by rescaling takes the current functions' ones); until
        # then, or without any, the settings' Tm.
        self.monitoring_anchors_s: list | None = None
        self._best: dict = {}
        self._pending: Trial | None = None
        self._result: LearnedFunctions | None = None
        self._failure: str | None = None
        if settings.learner == 'paper':
            procedure = paper_procedure
        elif initial is not None and settings.relearning in ('rescale', 'by_mode'):
            # 'by_mode' unresolved (no mode known here): the plain rescale.
            procedure = rescale_procedure
        elif initial is not None and settings.relearning == 'factors':
            procedure = factors_procedure
        else:
            procedure = efficient_procedure
        self._procedure = procedure(self)
        self._step(None)

    # -- ask / tell --------------------------------------------------------------------
    def ask(self) -> Trial | None:
        """Return the trial to run next (the same one until told), None when finished."""
        return self._pending

    def tell(self, result: TrialResult) -> None:
        if self._pending is None:
            raise RuntimeError('tell() without a pending trial')
        if not isinstance(result, TrialResult):
            raise TypeError(f'expected a TrialResult, got {type(result).__name__}')
        self.history.append((self._pending, result))
        self.trial_count += 1
        if math.isfinite(result.machine_time_s):
            self.machine_time_s += float(result.machine_time_s)
        self._step(result)

    def _step(self, result):
        try:
            self._pending = (next(self._procedure) if result is None
                             else self._procedure.send(result))
        except StopIteration as stop:
            self._pending = None
            self._result = stop.value
            self._stage = 'finished'
        except LearningError as error:
            self._pending = None
            self._failure = str(error)
            self._stage = 'failed'
            self.notes.append(f'learning failed: {error}')

    @property
    def finished(self) -> bool:
        return self._pending is None

    @property
    def progress(self) -> LearningProgress:
        trial = self._pending
        if trial is None:
            fraction = 1.0
        else:
            fraction = min(self.trial_count / max(self.expected_total_trials, 1), 0.99)
        return LearningProgress(
            stage=trial.stage if trial else self._stage, reverse_acceleration_m_s2=(
                trial.reverse_acceleration_m_s2 if trial else math.nan),
            trial_count=self.trial_count, machine_time_s=self.machine_time_s,
            best_J_m=dict(self._best), fraction_done=fraction, notes=tuple(self.notes),
            expected_trials=int(self.expected_total_trials))

    def result(self) -> LearnedFunctions:
        if self._failure is not None:
            raise LearningError(self._failure)
        if self._result is None:
            raise RuntimeError('learning has not finished')
        return self._result

    # -- machinery for the procedures (generators: use with `yield from`) ---------------
    def note(self, text: str) -> None:
        self.notes.append(text)

    def run_trial(self, trial: Trial, criterion: str, live: Iterable[Channel]):
        """
        Run one trial, retrying it once for the live channels it gave no usable value.

        Returns channel -> value (None: skipped after the retry). An invalid result never
        yields a value, whatever numbers it carries.
        """
        value_of = CRITERIA[criterion]
        live = list(live)
        result = yield trial
        values = _values(result, live, value_of)
        missing = [ch for ch in live if values[ch] is None]
        if missing:
            why = _why(result, missing)
            retry = dataclasses.replace(trial, note=_join(trial.note, f'retry ({why})'))
            result = yield retry
            again = _values(result, missing, value_of)
            values.update(again)
            skipped = [ch for ch in missing if again[ch] is None]
            if skipped:
                self.note(f'{trial.stage} at a={trial.reverse_acceleration_m_s2:.6g} m/s^2: '
                          f"candidate skipped for {', '.join(map(channel_key, skipped))} "
                          f'after a retry ({_why(result, skipped)}); pulses '
                          f'{_describe(trial, skipped)}')
        return values

    def lockstep(self, acceleration_m_s2: float, stage: str, searches: Mapping,
                 criterion: str, note: str = ''):
        """
        Run the searches of several channels in the same trials at one acceleration.

        Each trial carries every channel's next candidate (None for channels without a
        search or whose search has ended); returns channel -> SearchOutcome.
        """
        self._stage = stage
        self._best = {}
        outcomes: dict = {}
        current: dict = {}
        for ch, search in searches.items():
            try:
                current[ch] = next(search)
            except StopIteration as stop:
                outcomes[ch] = stop.value
        while current:
            pulses = {ch: current.get(ch) for ch in self.channels}
            trial = Trial(float(acceleration_m_s2), pulses,
                          self.monitoring_time_at(acceleration_m_s2), stage, note)
            values = yield from self.run_trial(trial, criterion, current)
            for ch in list(current):
                value = values[ch]
                if value is not None and value < self._best.get(ch, math.inf):
                    self._best[ch] = value
                try:
                    current[ch] = searches[ch].send(value)
                except StopIteration as stop:
                    outcomes[ch] = stop.value
                    del current[ch]
        return outcomes

    def monitoring_time_at(self, acceleration_m_s2: float) -> float:
        """
        Return Tm at a reverse acceleration.

        It is piecewise linear through the anchors' measured t3 - t0, held outside them, as
        the duration function is.
        """
        if self.monitoring_anchors_s is None:
            return self.settings.monitoring_time_s
        return monitoring_time_at_s(acceleration_m_s2, self.settings.anchor_accelerations_m_s2,
                                    self.monitoring_anchors_s)

    def interval_measurement(self):
        """
        One uncompensated trial at each of a_min, a_1, a_2, a_max: T(a_i) per channel.

        A channel without a transition time at some anchor (skipped after a retry) takes its
        longest measured one there, so its duration sweep is rather too long than too short;
        a channel with none at all cannot be learned.
        """
        self._stage = 'interval_measurement'
        anchors = self.settings.anchor_accelerations_m_s2
        measured = {ch: [] for ch in self.active}
        tm = []
        for a in anchors:
            trial = Trial(a, dict.fromkeys(self.channels),
                          self.settings.monitoring_time_s, 'interval_measurement')
            values = yield from self.run_trial(trial, 'transition_time_s', self.active)
            for ch in self.active:
                measured[ch].append(math.nan if values[ch] is None else values[ch])
            # Tm = t3 - t0 of this uncompensated reversal, the longest over the channels,
            # to the last sample above a tenth of the peak.
            decays = [r.decay_time_s for r in self.history[-1][1].per_channel.values()
                      if math.isfinite(r.decay_time_s)]
            tm.append(max(decays) if decays
                      else self.settings.monitoring_time_s)
        # Within the measurement window, and long enough for the shortest pulse.
        self.monitoring_anchors_s = [min(max(t, 2.0 * self.settings.initial_duration_s),
                                         self.settings.monitoring_time_s) for t in tm]
        times = {}
        for ch in list(self.active):
            t = np.array(measured[ch], dtype=float)
            self.points[ch].transition_times_s = list(t)
            if not np.any(np.isfinite(t)):
                self.drop(ch, 'no transition time measured at any reverse acceleration')
                continue
            if not np.all(np.isfinite(t)):
                self.note(f'{channel_key(ch)}: transition time missing at '
                          f'{[anchors[i] for i in np.flatnonzero(~np.isfinite(t))]} m/s^2; '
                          f'using the longest measured one there')
                t = np.where(np.isfinite(t), t, np.nanmax(t))
            times[ch] = t
        return times

    def drop(self, ch: Channel, reason: str) -> None:
        """Stop learning a channel; learning fails when no channel is left."""
        if ch in self.active:
            self.active.remove(ch)
        self.note(f'{channel_key(ch)}: not learned ({reason})')
        if not self.active:
            raise LearningError('no channel could be learned: ' + '; '.join(self.notes))

    def add_points(self, kind: str, acceleration_m_s2: float,
                   outcomes: Mapping[Channel, SearchOutcome]) -> None:
        """Record each channel's optimum (skipping channels whose every candidate failed)."""
        for ch, outcome in outcomes.items():
            if outcome.best is None:
                self.note(f'{channel_key(ch)}: no valid trial in {kind} at '
                          f'a={acceleration_m_s2:.6g} m/s^2; point left out')
                continue
            p = outcome.best
            if kind == 'duration':
                self.points[ch].duration.append((acceleration_m_s2, p.duration_s,
                                                 outcome.best_value, p.amplitude_m_s))
            else:
                getattr(self.points[ch], kind).append((acceleration_m_s2, p.amplitude_m_s,
                                                       outcome.best_value))

    def build_duration_functions(self) -> None:
        """Optimal pulse duration function per channel through (a_i, Td*(a_i))."""
        for ch in list(self.active):
            pts = sorted(self.points[ch].duration)
            if not pts:
                self.drop(ch, 'pulse duration learning gave no optimum')
                continue
            self.duration_functions[ch] = DurationFunction([p[0] for p in pts],
                                                           [p[1] for p in pts])

    def require_points(self, kind: str) -> None:
        for ch in list(self.active):
            if not getattr(self.points[ch], kind):
                self.drop(ch, f'the {kind} learning stage gave no optimum')

    def finish(self, learner_name: str) -> LearnedFunctions:
        """Return the optimal pulse amplitude function (GRNN, LOO smoothing) and the result."""
        channels = {}
        for ch in self.active:
            pts = self.points[ch]
            fine = sorted(pts.fine)
            coarse = sorted(pts.coarse)
            duration = sorted(pts.duration)
            grnn = GRNN([p[0] for p in fine], [p[1] for p in fine], smoothing=None,
                        input_scale='log')
            channels[ch] = ChannelFunctions(
                duration_function=self.duration_functions[ch], amplitude_function=grnn,
                interval_accelerations_m_s2=tuple(self.settings.anchor_accelerations_m_s2),
                transition_times_s=tuple(float(t) for t in pts.transition_times_s),
                duration_accelerations_m_s2=tuple(p[0] for p in duration),
                optimal_durations_s=tuple(p[1] for p in duration),
                duration_J_D_m=tuple(p[2] for p in duration),
                duration_amplitudes_m_s=tuple(p[3] for p in duration),
                coarse_accelerations_m_s2=tuple(p[0] for p in coarse),
                coarse_amplitudes_m_s=tuple(p[1] for p in coarse),
                coarse_J_m=tuple(p[2] for p in coarse),
                optimal_accelerations_m_s2=tuple(p[0] for p in fine),
                optimal_amplitudes_m_s=tuple(p[1] for p in fine),
                optimal_J_m=tuple(p[2] for p in fine))
        if self.initial is not None:
            for ch in self.channels:
                if ch not in channels and ch in self.initial.channels:
                    # relearning failed for this channel: its compensation stays as it was
                    channels[ch] = self.initial.channels[ch]
                    self.note(f'{channel_key(ch)}: previous functions kept')
        return LearnedFunctions(channels=channels, rise_time_s=self.settings.rise_time_s,
                                learner=learner_name, trial_count=self.trial_count,
                                machine_time_s=self.machine_time_s, notes=tuple(self.notes),
                                monitoring_times_s=tuple(self.monitoring_anchors_s or ()))

    def initial_functions(self, ch: Channel) -> ChannelFunctions | None:
        if self.initial is None:
            return None
        return self.initial.channels.get(ch)


def _values(result: TrialResult, channels, value_of) -> dict:
    out = {}
    for ch in channels:
        value = None
        if result.valid:
            r = result.per_channel.get(ch)
            if r is not None:
                v = float(value_of(r))
                value = v if math.isfinite(v) else None
        out[ch] = value
    return out


def _why(result: TrialResult, channels) -> str:
    if not result.valid:
        return result.reason or 'invalid result'
    return 'no usable value for ' + ', '.join(map(channel_key, channels))


def _join(a: str, b: str) -> str:
    return f'{a}; {b}' if a else b


def _describe(trial: Trial, channels) -> str:
    parts = []
    for ch in channels:
        p = trial.pulses.get(ch)
        parts.append(f'{channel_key(ch)}: ' + ('none' if p is None else
                     f'A={p.amplitude_m_s:.6g} m/s Td={p.duration_s:.6g} s'))
    return ', '.join(parts)
