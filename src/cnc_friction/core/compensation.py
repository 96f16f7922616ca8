"""
Friction compensation at axis reversals: the trapezoidal velocity pulse of the paper.

For comparison, also the rectangular position pulse of the earlier method (Mei et al.), and
beyond the paper the reversal-triggered friction current feed-forward with look-ahead
(modes feedforward and feedforward_dob, docs/method-beyond.md).

At the sample where the position command reverses (dP(k) dP(k-1) < 0), the pulse starts
in the new direction of motion; its amplitude and duration come from the optimal pulse
amplitude function and the optimal pulse duration function of the reverse acceleration,
per axis and optionally per direction.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field
import math

import numpy as np

from . import controls, modes
from .duration_function import DurationFunction
from .grnn import GRNN
from .params import nested, param
from .reversal import ReversalDetector

DIRECTIONS = (1, -1)


def trapezoid_value(t_s: float, amplitude: float, duration_s: float, rise_time_s: float,
                    fall_time_s: float | None = None) -> float:
    """
    Return the trapezoidal compensation pulse (reconstructed equation, docs/method.md).

    Rises linearly over the rise time Tr, holds the amplitude A, falls over Tr to zero at
    the duration Td; when Td < 2 Tr it is a triangle of height A Td / (2 Tr).
    ``t_s`` is the time since the pulse started; the first sample of a pulse has t = Ts.
    ``fall_time_s`` (mode shaped_pulse) makes the fall its own: over Tf instead of Tr.
    """
    if t_s <= 0.0 or t_s >= duration_s:
        return 0.0
    fall = rise_time_s if fall_time_s is None else fall_time_s
    f = t_s / rise_time_s if rise_time_s > 0.0 else 1.0
    g = (duration_s - t_s) / fall if fall > 0.0 else 1.0
    if g < f:
        f = g
    return amplitude * (f if f < 1.0 else 1.0)


def decaying_value(t_s: float, amplitude: float, duration_s: float, rise_time_s: float,
                   time_constants: float) -> float:
    """
    Return the decaying pulse (mode decaying_pulse, docs/method-beyond.md).

    Rises over Tr like the paper's pulse, then decays exponentially with the time constant
    tau = (Td - Tr) / n (n = ``time_constants``), the exponential shifted so that it reaches
    zero at the duration Td, where the pulse ends without a step:
    V(t) = A (exp(-(t - Tr) / tau) - exp(-n)) / (1 - exp(-n)) for Tr <= t < Td.
    """
    if t_s <= 0.0 or t_s >= duration_s:
        return 0.0
    # During the rise the decaying part is still above 1 (or, for a pulse shorter than its
    # rise, the falling triangle): the smaller of the two is the pulse.
    f = t_s / rise_time_s if rise_time_s > 0.0 else 1.0
    return amplitude * min(f, _decay(duration_s - t_s, duration_s - rise_time_s,
                                     time_constants, rise_time_s))


def _decay(left_s: float, span_s: float, n: float, rise_time_s: float) -> float:
    """Return the decaying part with ``left_s`` to go of ``span_s``: 1 first, 0 at its end."""
    if span_s <= 0.0:
        # shorter than the rise: a triangle falling over Tr, as the paper's pulse does
        return left_s / rise_time_s if rise_time_s > 0.0 else 0.0
    tail = math.exp(-n)
    return (math.exp(-n * (span_s - left_s) / span_s) - tail) / (1.0 - tail)


def feedforward_segment(s_m, start_A: float, amplitude_A: float, build_up_m: float):
    """
    Return the friction current feed-forward after a reversal (reconstructed, docs).

    i(s) = A/2 + (i0 - A/2) exp(-s / D) in the new direction of motion: from the value i0 it
    had at the reversal towards half the friction current swing A, over the commanded travel
    s since the reversal with build-up distance D (presliding: friction builds with travel,
    not time). Signed: ``amplitude_A`` carries the new direction.
    """
    half = 0.5 * amplitude_A
    if build_up_m <= 0.0:
        return half + 0.0 * s_m
    return half + (start_A - half) * np.exp(-np.asarray(s_m) / build_up_m)


def rectangle_value(t_s: float, amplitude: float, duration_s: float) -> float:
    """Return the rectangular pulse of the earlier method: A for 0 < t <= Td."""
    return amplitude if 0.0 < t_s <= duration_s else 0.0


@dataclass
class CompensationParams:
    mode: str = param('none', 'friction compensation in use (core/modes.py)',
                      choices=modes.names())
    rise_time_s: float = param(0.002, 'trapezoidal pulse rise time Tr (a constant)',
                               0.0, 0.1)
    fall_time_s: float = param(0.06, 'mode shaped_pulse: the pulse falls over this time '
                               'instead of Tr (a constant; docs/method-beyond.md)', 0.0, 0.5)
    decay_time_constants: float = param(1.0, 'mode decaying_pulse: decay time constants '
                                        'between the end of its rise and the end of the pulse '
                                        'at its duration (tau = (Td - Tr) / n; a constant, '
                                        'docs/method-beyond.md)', 0.1, 10.0)
    max_amplitude_m_s: float = param(0.05, 'velocity pulse amplitude never exceeds this',
                                     0.0, 1.0)
    max_position_amplitude_m: float = param(1.0e-4, 'position pulse amplitude limit',
                                            0.0, 1.0e-2)
    reversal_deadband_m: float = param(1.0e-12, 'position-command differences within '
                                       'this count as standstill', 0.0, 1.0e-6)
    lookahead_periods: float = param(
        2.5, 'feed-forward modes: servo periods the friction current is issued ahead of the '
        'command it belongs to (the drive alone takes 1.66: command delay, half a period of '
        'hold, current loop lag; 2.5 from the scan in docs/method-beyond.md)', -10.0, 10.0)
    max_feedforward_A: float = param(2.0, 'feed-forward modes: the friction current swing '
                                     'never exceeds this', 0.0, 100.0)
    # The controls' laws (modes sinumerik, heidenhain, fagor, isg): the controls' own
    # parameters, with their names (core/controls.py).
    sinumerik: controls.SinumerikParams = nested(controls.SinumerikParams)
    heidenhain: controls.HeidenhainParams = nested(controls.HeidenhainParams)
    fagor: controls.FagorParams = nested(controls.FagorParams)
    isg: controls.IsgParams = nested(controls.IsgParams)
    # The Y axis's own set of the controls whose machine data are per axis
    # (controls.PER_AXIS_CONTROLS), used when per_axis_machine_data_ENABLE is on.
    per_axis_machine_data_ENABLE: bool = param(
        False, 'SINUMERIK and Fagor (machine data per axis): the Y axis takes its own set, '
        'compensation.sinumerik_y / fagor_y (false: both axes take compensation.sinumerik / '
        'fagor)')
    sinumerik_y: controls.SinumerikParams = nested(controls.SinumerikParams)
    fagor_y: controls.FagorParams = nested(controls.FagorParams)


def compensation_refusal(p: CompensationParams) -> str | None:
    """Return why the controls' parameters in ``p`` are refused (a1 < a2 < a3, ...), or None."""
    for control in controls.CONTROL_PARAMS:
        reason = controls.refusal(control, getattr(p, control))
        if reason:
            return 'compensation.' + reason
    for control in controls.PER_AXIS_CONTROLS:
        reason = controls.refusal(control, getattr(p, f'{control}_y'))
        if reason:
            return 'compensation.' + reason.replace(control, f'{control}_y', 1)
    return None


def control_fields(control: str, values) -> dict:
    """
    Return the CompensationParams fields that give ``control`` its ``values``.

    ``values``: one set for both axes, or {'x': .., 'y': ..} for a control whose machine
    data are per axis (then per_axis_machine_data_ENABLE is switched on).
    """
    sets = controls.axis_sets(control, values)
    if 'both' in sets:
        out = {control: sets['both']}
        if control in controls.PER_AXIS_CONTROLS:
            out[f'{control}_y'] = sets['both']
        return out
    return {control: sets['x'], f'{control}_y': sets['y'], 'per_axis_machine_data_ENABLE': True}


def law_params_of(p: CompensationParams, control: str, axis: str):
    """Return the set of ``control``'s parameters that ``axis`` uses."""
    if p.per_axis_machine_data_ENABLE and control in controls.PER_AXIS_CONTROLS:
        return getattr(p, controls.emulator_section(control, axis))
    return getattr(p, control)


@dataclass
class PulseFunctions:
    """
    Amplitude and duration functions per channel: (axis, direction), direction 0 = both.

    The velocity pulse's amplitude is in m/s, the position pulse's in m, the feed-forward's
    in A with its build-up distance in m where the pulses have their duration in s: one
    container serves all methods, the mode says how the values are used.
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
        m = modes.mode(params.mode)
        self.velocity = m.velocity_pulse
        self.fall_time_s = params.fall_time_s if m.pulse_shape == modes.SLOW_FALL else None
        self.decaying = m.velocity_pulse and m.pulse_shape == modes.DECAYING
        self.position = m.position_pulse
        self.feedforward = m.feedforward
        # A control's law: its name and parameters; planned over the program at load.
        self.law = m.name if m.control_law else None
        self.law_params = law_params_of(params, m.name, axis) if self.law else None
        if self.law:
            controls.check(self.law, self.law_params)
        self.law_current = m.adds == modes.CURRENT_FEEDFORWARD
        self.law_pulse_m_s: list = []
        self.feedforward_A: list = []
        self.feedforward_start_A = 0.0   # where the prepared program's feed-forward starts
        self.feedforward_end_A = 0.0     # the value the last prepared program leaves
        self.reset()

    def reset(self, position_m: float | None = None) -> None:
        self.detector.reset(position_m)
        self.active = False
        self.t_s = 0.0
        self.amplitude = 0.0
        self.duration_s = 0.0
        self.last_reversal = None   # (index, direction, reverse acceleration, A, Td)
        if position_m is not None:
            self.feedforward_end_A = 0.0   # at rest after a reset: bristles relaxed

    def prepare(self, position_m, acceleration_m_s2, start_A: float | None = None) -> None:
        """
        Plan the friction current feed-forward of a whole program (look-ahead).

        The slave holds the program before it starts, as a CNC's block buffer does, so every
        reversal is known ahead: the current is computed on the command, then issued
        ``lookahead_periods`` early to make up for the drive's delay. A copy of the reversal
        detector walks the program, so the segments start where the servo loop will see the
        reversals; it continues from the live detector's history.
        """
        self.feedforward_A = []
        self.law_pulse_m_s = []
        if self.law:
            self._plan_law(np.asarray(position_m, dtype=float))
            return
        if not self.feedforward:
            self.feedforward_end_A = 0.0   # no friction current issued
            return
        p = np.asarray(position_m, dtype=float)
        n = p.size
        ff = np.empty(n)
        det = copy.deepcopy(self.detector)
        level = self.feedforward_end_A if start_A is None else float(start_A)
        self.feedforward_start_A = level
        start = 0           # the current segment: samples from ``start`` on
        seg = None          # (apex position, start value, signed swing, build-up distance)
        for k in range(n):
            d = det.update(p[k])
            if d == 0 and seg is None and det.last_direction != 0:
                d = det.last_direction   # first motion of the program: builds from ``level``
                first = True
            else:
                first = False
            if d:
                if seg is not None:
                    ff[start:k] = feedforward_segment(np.abs(p[start:k] - seg[0]), *seg[1:])
                    level = float(ff[k - 1]) if k > start else seg[1]
                elif k > start:
                    ff[start:k] = level
                a = (abs(float(acceleration_m_s2[k])) if first
                     else det.reverse_acceleration_m_s2)
                amp, build = self._feedforward_at(d, a)
                apex = float(p[k - 1]) if k > 0 else float(p[0])   # the sample it turned at
                seg = (apex, level, amp, build)
                start = k - 1 if k > 0 and not first else k
                start = max(start, 0)
        if seg is None:
            ff[start:] = level
        else:
            ff[start:] = feedforward_segment(np.abs(p[start:] - seg[0]), *seg[1:])
        if n:
            self.feedforward_end_A = float(ff[-1])
        self.issue(ff)

    def _plan_law(self, p) -> None:
        """
        Plan a control's law over the program (core/controls.py).

        A copy of the detector finds the reversals where the servo loop will see them; the
        program's look-ahead lets HEIDENHAIN's parabola start before its reversal and ISG's
        current decay ahead of it. A pulse reaches back no further than the reversal before.
        """
        n = p.size
        det = copy.deepcopy(self.detector)
        before = det.last_direction
        found = []            # (index, direction, reverse acceleration)
        direction = np.zeros(n, dtype=int)
        for k in range(n):
            d = det.update(p[k])
            if d:
                found.append((k, d, det.reverse_acceleration_m_s2))
            direction[k] = det.last_direction
        ts = self.ts
        if self.law_current:
            self._plan_isg(p, found, direction, before)
            return
        self.feedforward_end_A = 0.0
        out = np.zeros(n)
        limit = self.p.max_amplitude_m_s
        lo = 0
        for k, d, a in found:
            t0, t1 = controls.pulse_window_s(self.law, self.law_params, a)
            first = max(k - 1 + math.ceil(t0 / ts - 1e-9), lo)
            last = min(k - 1 + math.floor(t1 / ts + 1e-9), n - 1)
            out[first:] = 0.0   # this reversal's pulse replaces what is left of the last
            if last >= first:
                t = (np.arange(first, last + 1) - k + 1) * ts
                v = controls.pulse_m_s(self.law, self.law_params, a, d, t)
                out[first:last + 1] = np.clip(v, -limit, limit)
            lo = k
        self.law_pulse_m_s = out.tolist()

    def _plan_isg(self, p, found, direction, before: int) -> None:
        """Plan ISG's friction current, issued as planned (its look-ahead is its own)."""
        n = p.size
        ts = self.ts
        v = np.zeros(n)
        v[1:] = np.diff(p) / ts
        starts = [k for k, _, _ in found]
        out = np.zeros(n)
        limit = self.p.max_feedforward_A
        apex, since = None, None   # None: the friction is built up (moving on as before)
        first_motion = before == 0
        nxt = 0
        for j in range(n):
            if nxt < len(starts) and starts[nxt] == j:
                apex, since = float(p[j - 1]) if j > 0 else float(p[0]), j
                nxt += 1
            elif first_motion and direction[j] != 0:
                apex, since = float(p[j - 1]) if j > 0 else float(p[0]), j
                first_motion = False
            ahead = starts[nxt] - j if nxt < len(starts) else None
            travel = math.inf if apex is None else abs(float(p[j]) - apex)
            i = controls.isg_current_A(self.law_params, v[j], int(direction[j]), travel,
                                       0 if since is None else j - since, ahead)
            out[j] = min(max(i, -limit), limit)
        self.feedforward_A = out.tolist()
        self.feedforward_end_A = float(out[-1]) if n else 0.0

    def issue(self, current_A) -> None:
        """
        Issue a planned current table, ``lookahead_periods`` ahead.

        ``current_A`` per sample of the loaded program: the learned profile (``prepare``) or a
        given table (the friction-model reference, experiments/bound.py).
        """
        ff = np.asarray(current_A, dtype=float)
        t = np.arange(ff.size, dtype=float)
        # i_issued(k) = i_planned(k + L), the end held.
        self.feedforward_A = np.interp(t + self.p.lookahead_periods, t, ff).tolist()

    def _feedforward_at(self, direction: int, a: float) -> tuple[float, float]:
        """(signed friction current swing A, build-up distance m) for a reversal into d."""
        fns = self.functions.lookup(self.axis, direction)
        if fns is None:
            return 0.0, 0.0
        amp = min(max(float(fns[0](a)), 0.0), self.p.max_feedforward_A)
        build = max(float(fns[1](a)), 0.0)
        return (amp if direction > 0 else -amp), build

    def feedforward_current_A(self, k: int) -> float:
        """Return the friction current feed-forward for sample k of the prepared program."""
        ff = self.feedforward_A
        return ff[k] if k < len(ff) else 0.0

    def update(self, k: int, position_command_m: float) -> tuple[float, float]:
        """(velocity pulse m/s, position pulse m) for sample k."""
        direction = self.detector.update(position_command_m)
        if self.law:
            return self._update_law(k, direction)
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
            elif self.feedforward:
                # Planned at load; reported here as what this reversal's segment uses.
                amp, dur = self._feedforward_at(direction, a)
                amp = abs(amp)
            # The pulse acts in the new direction of motion.
            self.amplitude = amp if direction > 0 else -amp
            self.duration_s = dur
            self.t_s = 0.0
            self.active = dur > 0.0 and amp > 0.0 and not self.feedforward
            self.last_reversal = (k, direction, a, amp, dur)
        if not self.active:
            return 0.0, 0.0
        self.t_s += self.ts
        if self.decaying:
            out = (decaying_value(self.t_s, self.amplitude, self.duration_s,
                                  self.p.rise_time_s, self.p.decay_time_constants), 0.0)
        elif self.velocity:
            v = trapezoid_value(self.t_s, self.amplitude, self.duration_s, self.p.rise_time_s,
                                self.fall_time_s)
            out = (v, 0.0)
        else:
            out = (0.0, rectangle_value(self.t_s, self.amplitude, self.duration_s))
        if self.t_s >= self.duration_s:
            self.active = False
        return out

    def _update_law(self, k: int, direction: int) -> tuple[float, float]:
        """Return a control's planned pulse at sample k; note its reversals for the record."""
        if direction:
            a = self.detector.reverse_acceleration_m_s2
            if self.law_current:
                amp, dur = abs(controls.isg_table_current_A(self.law_params, 0.0)), 0.0
            else:
                t0, t1 = controls.pulse_window_s(self.law, self.law_params, a)
                amp = float(np.abs(controls.pulse_m_s(
                    self.law, self.law_params, a, 1, np.linspace(max(t0, 1e-9), t1, 21))).max())
                dur = t1 - t0
            self.last_reversal = (k, direction, a, amp, dur)
        pulse = self.law_pulse_m_s
        return (pulse[k] if k < len(pulse) else 0.0), 0.0
