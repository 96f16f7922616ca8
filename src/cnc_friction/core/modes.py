"""
The compensation modes: one table, the one place a mode is defined.

A mode is what the slave's ``compensation.mode`` selects. Its row says what kind of
compensation it is, whether the disturbance observer runs and with which bandwidth, the
shape of its pulse, the functions of the reverse acceleration it takes (what the Figure 6
learning tunes, with their units, the hand-set values used when none are learned or given,
and the factor from the learner's units), the slave parameters it reads, its labels in the
reports and its plot style. The rows are in the reports' order.

Every reader asks the table (``mode(name)``, ``modes_of_kind``, ``learned_modes``, ...), so
nothing elsewhere compares mode names to learn what a mode does. A new mode (a control's law,
docs/architecture.md "Compensation modes") is one more row here, and its kind's code where the
servo runs it.

``REFERENCES`` are rows the reports show beside the modes that are no mode of the slave: the
friction-free plant (no compensation runs; the friction is removed from the plant instead).
"""
from __future__ import annotations

from dataclasses import dataclass

# Kinds: what the compensation adds at the slave. A combination (feedforward_dob) is a kind
# with the observer on as well (``Mode.combination``). A control's law (core/controls.py) is
# a kind of its own: it adds a velocity pulse or a current (``Mode.adds``) by the control's
# own law and parameters, not by learned functions.
NONE = 'none'                                   # nothing
OBSERVER = 'observer'                           # only the disturbance observer
VELOCITY_PULSE = 'velocity pulse'               # a pulse on the velocity command
POSITION_PULSE = 'position pulse'               # a pulse on the position command
CURRENT_FEEDFORWARD = 'current feed-forward'    # a friction current on the current command
CONTROL_LAW = "a control's law"                 # SINUMERIK, HEIDENHAIN, Fagor, ISG
REFERENCE = 'reference'                         # no mode: a report's reference row
KINDS = (NONE, OBSERVER, VELOCITY_PULSE, POSITION_PULSE, CURRENT_FEEDFORWARD, CONTROL_LAW)

# The disturbance observer of a mode: off, with the bandwidth of the design rule
# (controller parameter observer.bandwidth_rad_s, 0 = core/observer_tuning.py), or with
# the paper's calibrated bandwidth (observer.paper_bandwidth_rad_s).
OBSERVER_OFF = 'off'
OBSERVER_DESIGNED = 'designed'
OBSERVER_PAPER = 'paper'

# Pulse shapes (core/compensation.py): the paper's trapezoid, the trapezoid with a fall of
# its own, the exponentially decaying pulse, the earlier method's rectangle.
TRAPEZOID = 'trapezoid'
SLOW_FALL = 'trapezoid with a slow fall'
DECAYING = 'decaying'
RECTANGLE = 'rectangle'
PARABOLA = 'parabola'
RECTANGLE_OR_EXPONENTIAL = 'rectangle or exponential'

# The learner's units are those of the velocity pulse: amplitude in m/s, duration in s. A
# mode's functions are in their own units, the learner's values times these factors.
#
# The earlier method's rectangular position pulse: amplitude in m = the learner's (m/s)
# times this time, which maps the learner's sweep (0.44..4.4 mm/s by default) onto 9..88 um,
# the range where the position pulse's optimum lies on the simulated worktable.
POSITION_PULSE_SCALE_S = 0.02
# The friction current feed-forward (docs/method-beyond.md): its current swing in A is the
# learner's amplitude times FEEDFORWARD_CURRENT_SCALE (0.44..4.4 mm/s map onto 0.044..0.44 A,
# around the 0.17-0.28 A that twice the Coulomb friction of the axes takes), its build-up
# distance in m the learner's duration times FEEDFORWARD_BUILD_UP_SCALE (4 ms steps map onto
# 0.4 um steps, around the few um of presliding).
FEEDFORWARD_CURRENT_SCALE_A_S_M = 100.0
FEEDFORWARD_BUILD_UP_SCALE_M_S = 1.0e-4


@dataclass(frozen=True)
class Function:
    """
    One function of the reverse acceleration a mode takes: learned, or hand-set constant.

    ``hand_set`` is the constant used when no function is learned or given (None: it must be
    given); ``learner_scale`` turns the learner's value into this function's unit.
    """

    name: str
    unit: str
    meaning: str
    hand_set: float | None
    learner_scale: float = 1.0


@dataclass(frozen=True)
class Mode:
    """One compensation mode (or a report's reference row, kind REFERENCE)."""

    name: str
    kind: str
    label: str                        # the report's
    # The compensation in words: the ISO 230-4 report's "compensation", the title of a
    # report's section; None: no compensation runs.
    circular_label: str | None
    summary_label: str | None         # the demo summary's column; None: not a column there
    colour: str
    linestyle: str
    observer: str = OBSERVER_OFF
    pulse_shape: str | None = None
    # (amplitude, duration) of the reverse acceleration, or () for a mode that learns nothing.
    functions: tuple[Function, ...] = ()
    # The slave parameters (dotted names, units in them) that change what this mode does.
    parameters: tuple[str, ...] = ()
    # How its functions are relearned after a friction change: LearningSettings fields and
    # values (chosen from the relearning trade-off, docs/method-learning.md); (): the
    # settings' own.
    relearning: tuple[tuple[str, object], ...] = ()
    # A control's law: what it adds (VELOCITY_PULSE or CURRENT_FEEDFORWARD); None otherwise.
    adds: str | None = None

    @property
    def learned(self) -> bool:
        """Return whether the mode takes functions of the reverse acceleration (Figure 6)."""
        return bool(self.functions)

    @property
    def observer_on(self) -> bool:
        return self.observer != OBSERVER_OFF

    @property
    def velocity_pulse(self) -> bool:
        return self.kind == VELOCITY_PULSE

    @property
    def position_pulse(self) -> bool:
        return self.kind == POSITION_PULSE

    @property
    def feedforward(self) -> bool:
        return self.kind == CURRENT_FEEDFORWARD

    @property
    def control_law(self) -> bool:
        """Return whether the mode is a control's law (core/controls.py; named as the control)."""
        return self.kind == CONTROL_LAW

    @property
    def pulse(self) -> bool:
        """Return whether the mode adds a pulse at a reversal (velocity or position)."""
        return self.kind in (VELOCITY_PULSE, POSITION_PULSE)

    @property
    def combination(self) -> bool:
        """Return whether the mode adds its own compensation to the observer's."""
        return self.observer_on and self.kind not in (NONE, OBSERVER)

    @property
    def compensates(self) -> bool:
        """Return whether any compensation runs (the ISO 230-4 report's 'compensation on')."""
        return self.kind not in (NONE, REFERENCE)

    @property
    def learned_names(self) -> tuple[str, ...]:
        """Return the names of what it learns: ('amplitude_m_s', 'duration_s'), or ()."""
        return tuple(f.name for f in self.functions)

    @property
    def learner_scales(self) -> tuple[float, float]:
        """(amplitude, duration) factors from the learner's units to this mode's."""
        if not self.functions:
            return 1.0, 1.0
        return self.functions[0].learner_scale, self.functions[1].learner_scale

    @property
    def hand_set(self) -> tuple[float | None, float | None]:
        """(amplitude, duration) used when none are learned or given (None: must be given)."""
        if not self.functions:
            return None, None
        return self.functions[0].hand_set, self.functions[1].hand_set


# The hand-set velocity pulse: chosen by the small scan of `cnc-friction calibrate
# --scan-pulse` (experiments/calibration.py) at F = 1000 mm/min (amplitudes 1..5 mm/s,
# durations 10..60 ms): 1 mm/s for 40 ms gave the smallest peak contour error over both axes
# (about 3 um at X and Y against 12.5 um uncompensated). Hand-set, not learned.
_VELOCITY = (Function('amplitude_m_s', 'm/s', 'pulse amplitude A(a)', 1.0e-3),
             Function('duration_s', 's', 'pulse duration T(a)', 0.040))
# The position pulse has no hand-set amplitude: there is no scan to choose one.
_POSITION = (Function('amplitude_m', 'm', 'pulse amplitude A(a)', None, POSITION_PULSE_SCALE_S),
             Function('duration_s', 's', 'pulse duration T(a)', 0.040))
# About twice X's Coulomb friction over K_F, and a presliding distance.
_FEEDFORWARD = (Function('swing_A', 'A', 'friction current swing A(a)', 0.17,
                         FEEDFORWARD_CURRENT_SCALE_A_S_M),
                Function('build_up_m', 'm', 'build-up distance D(a)', 2.0e-6,
                         FEEDFORWARD_BUILD_UP_SCALE_M_S))
_PULSE_PARAMETERS = ('compensation.rise_time_s', 'compensation.max_amplitude_m_s')
_FEEDFORWARD_PARAMETERS = ('compensation.lookahead_periods', 'compensation.max_feedforward_A')
_DESIGNED = ('observer.bandwidth_rad_s',)

# Relearning by factors over three anchors (a_min, the one nearest the middle, a_max).
_FACTORS_AMPLITUDE_FIRST = (('relearning', 'factors'), ('relearning_anchors', 3))

MODES: tuple[Mode, ...] = (
    Mode('none', NONE, 'none (WTFC)', None, 'none', '#d62728', '-'),
    Mode('dob_paper', OBSERVER, "paper's disturbance observer (WDOB)",
         "disturbance observer (the paper's)", 'DOB paper', '#ff7f0e', '-.',
         observer=OBSERVER_PAPER, parameters=('observer.paper_bandwidth_rad_s',)),
    Mode('dob', OBSERVER, 'well-designed disturbance observer', 'disturbance observer', 'DOB',
         '#1f77b4', '-', observer=OBSERVER_DESIGNED, parameters=_DESIGNED),
    Mode('pulse', VELOCITY_PULSE, 'velocity pulse (WFC)', 'velocity pulse', 'pulse',
         '#2ca02c', '-', pulse_shape=TRAPEZOID, functions=_VELOCITY,
         parameters=_PULSE_PARAMETERS),
    Mode('shaped_pulse', VELOCITY_PULSE, 'velocity pulse with a slow fall',
         'velocity pulse with a slow fall', 'slow fall', '#8c564b', '--',
         pulse_shape=SLOW_FALL, functions=_VELOCITY,
         parameters=_PULSE_PARAMETERS + ('compensation.fall_time_s',)),
    Mode('decaying_pulse', VELOCITY_PULSE, 'decaying velocity pulse', 'decaying velocity pulse',
         'decaying', '#e377c2', '-.', pulse_shape=DECAYING, functions=_VELOCITY,
         parameters=_PULSE_PARAMETERS + ('compensation.decay_time_constants',)),
    Mode('position_pulse', POSITION_PULSE, 'position pulse (Mei et al.)', 'position pulse',
         'pos. pulse', '#9467bd', '--', pulse_shape=RECTANGLE, functions=_POSITION,
         parameters=('compensation.max_position_amplitude_m',)),
    Mode('feedforward', CURRENT_FEEDFORWARD, 'friction current feed-forward (beyond the paper)',
         'friction current feed-forward', 'feed-fwd', '#17becf', '-', functions=_FEEDFORWARD,
         parameters=_FEEDFORWARD_PARAMETERS, relearning=_FACTORS_AMPLITUDE_FIRST),
    Mode('feedforward_dob', CURRENT_FEEDFORWARD,
         'feed-forward with the observer, learned with it',
         'friction current feed-forward and disturbance observer', None, '#bcbd22', '--',
         observer=OBSERVER_DESIGNED, functions=_FEEDFORWARD,
         parameters=_FEEDFORWARD_PARAMETERS + _DESIGNED, relearning=_FACTORS_AMPLITUDE_FIRST),
)


def _control_parameters(control: str) -> tuple[str, ...]:
    from .controls import CONTROL_PARAMS, PER_AXIS_CONTROLS
    from .params import specs
    names = tuple(s.name for s in specs(CONTROL_PARAMS[control], f'compensation.{control}.'))
    if control in PER_AXIS_CONTROLS:   # the Y axis's own set
        names += ('compensation.per_axis_machine_data_ENABLE',) + tuple(
            s.name for s in specs(CONTROL_PARAMS[control], f'compensation.{control}_y.'))
    return names


# The four controls' laws (core/controls.py, docs/method-controls.md): named as the controls,
# their parameters the controls' own under compensation.<name>.
MODES += (
    Mode('sinumerik', CONTROL_LAW, "SINUMERIK's law (decaying pulse, 4-segment characteristic)",
         'SINUMERIK friction compensation (emulated)', 'SINUMERIK', '#393b79', '-.',
         pulse_shape=DECAYING, adds=VELOCITY_PULSE,
         parameters=_control_parameters('sinumerik') + ('compensation.max_amplitude_m_s',)),
    Mode('heidenhain', CONTROL_LAW, "HEIDENHAIN's law (parabola, linear correction)",
         'HEIDENHAIN reversal compensation (emulated)', 'HEIDENHAIN', '#637939', '--',
         pulse_shape=PARABOLA, adds=VELOCITY_PULSE,
         parameters=_control_parameters('heidenhain') + ('compensation.max_amplitude_m_s',)),
    Mode('fagor', CONTROL_LAW, "Fagor's law (one amplitude, one duration)",
         'Fagor backlash peak (emulated)', 'Fagor', '#8c6d31', ':',
         pulse_shape=RECTANGLE_OR_EXPONENTIAL, adds=VELOCITY_PULSE,
         parameters=_control_parameters('fagor') + ('compensation.max_amplitude_m_s',)),
    Mode('isg', CONTROL_LAW, "ISG's law (velocity-to-current table)",
         'ISG friction current table (emulated)', 'ISG', '#843c39', '-',
         adds=CURRENT_FEEDFORWARD,
         parameters=_control_parameters('isg') + ('compensation.max_feedforward_A',)),
)

REFERENCES: tuple[Mode, ...] = (
    Mode('friction_free', REFERENCE, 'friction-free plant (floor)', None, 'friction-free',
         '#7f7f7f', ':'),
)

# Every row of the reports, in their order: the modes, then the references.
REPORT_ROWS: tuple[Mode, ...] = MODES + REFERENCES

_BY_NAME = {m.name: m for m in MODES}
_ROWS = {m.name: m for m in REPORT_ROWS}


class UnknownMode(ValueError):
    """A name that is no compensation mode; the message lists the known ones."""


def names() -> tuple[str, ...]:
    """Return the names of every mode, in the reports' order."""
    return tuple(_BY_NAME)


def is_valid(name) -> bool:
    return isinstance(name, str) and name in _BY_NAME


def mode(name: str) -> Mode:
    """Return the mode named ``name``; UnknownMode (a ValueError) names the known ones."""
    if not is_valid(name):
        raise UnknownMode(f'unknown compensation mode {name!r}; the modes are '
                          + ', '.join(names()))
    return _BY_NAME[name]


def modes_of_kind(*kinds: str) -> tuple[str, ...]:
    """Return the names of the modes of any of ``kinds``, in order."""
    unknown = [k for k in kinds if k not in KINDS]
    if unknown:
        raise ValueError(f'unknown kind of mode {unknown[0]!r}; the kinds are '
                         + ', '.join(KINDS))
    return tuple(m.name for m in MODES if m.kind in kinds)


def learned_modes() -> tuple[str, ...]:
    """Return the modes whose functions of the reverse acceleration the learning tunes."""
    return tuple(m.name for m in MODES if m.learned)


def observer_modes() -> tuple[str, ...]:
    """Return the modes that run the disturbance observer."""
    return tuple(m.name for m in MODES if m.observer_on)


def is_report_row(name) -> bool:
    return isinstance(name, str) and name in _ROWS


def report_row(name: str) -> Mode:
    """Return the report row of a mode or a reference (friction_free)."""
    if not is_report_row(name):
        raise UnknownMode(f'unknown report row {name!r}; the rows are ' + ', '.join(_ROWS))
    return _ROWS[name]


def in_report_order(given) -> list[str]:
    """Return ``given`` names in the reports' order: the table's rows, then others sorted."""
    given = list(given)
    return [n for n in _ROWS if n in given] + sorted(set(given) - set(_ROWS))


def function(name: str) -> Function:
    """Return what a mode takes under ``name``, with its unit and hand-set value."""
    for m in MODES:
        for f in m.functions:
            if f.name == name:
                return f
    known = sorted({f.name for m in MODES for f in m.functions})
    raise ValueError(f'no mode takes a function {name!r}; the functions are ' + ', '.join(known))


def taking(function_name: str) -> tuple[str, ...]:
    """Return the names of the modes that take the function ``function_name``, in order."""
    return tuple(m.name for m in MODES if function_name in m.learned_names)


def parameter_specs(name: str) -> tuple:
    """
    Return the specs (default, description, range) of the slave parameters mode ``name`` reads.

    As the slave declares them: the compensation's under ``compensation.``, the observer's
    among the controller's.
    """
    # Imported here: compensation.py imports this table.
    from .compensation import CompensationParams
    from .controller import ControllerParams
    from .params import specs

    slave = specs(ControllerParams) + specs(CompensationParams, 'compensation.')
    known = {s.name: s for s in slave}
    return tuple(known[p] for p in mode(name).parameters)
