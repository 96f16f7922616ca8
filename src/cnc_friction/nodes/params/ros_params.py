"""
ROS parameters declared from the core's parameter dataclasses; pulse functions as parameters.

The core dataclasses (``core.params``) carry default, description, range and read-only flag
of every field; :class:`NodeParameters` turns them into declared ROS parameters with full
descriptors, validates every proposed change with the core's ``check_value`` / ``replace``
(so the node and the core refuse the same values with the same reasons) and applies a whole
accepted set at once in a post-set callback. Nodes read the current dataclass instances from
it and never parse parameters themselves.

Pulse functions (per channel an optimal pulse amplitude function, a GRNN, and an optimal pulse
duration function) are flat parameters ``pulse.<channel>.amplitude.*`` and
``pulse.<channel>.duration.*``; channel ``x`` / ``y`` serves both directions, ``x_pos`` /
``x_neg`` (``y_pos`` / ``y_neg``) one new direction of motion (+1 / -1).
"""
from __future__ import annotations

import array
from collections.abc import Callable
import math
from typing import Any

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.parameter import Parameter

from ...core import modes
from ...core import params as core_params
from ...core.compensation import PulseFunctions
from ...core.duration_function import DurationFunction
from ...core.grnn import GRNN
from ...core.params import ParamSpec

_DOUBLE_MAX = 1.7976931348623157e308
# The slave's parameter that selects the compensation mode (core/modes.py). Its writers, each
# one atomic set together with what the mode needs: GraphClient.set_compensation (and
# run_motion through it), the supervisor's ~/set_compensation, a learning trial's Configure
# and the restore after it, and the kept functions (~/enable_compensation, enable_on_start).
MODE_PARAMETER = 'compensation.mode'


def mode_value(mode: str) -> dict[str, str]:
    """Return {the slave's mode parameter: mode}; an unknown mode is refused (UnknownMode)."""
    return {MODE_PARAMETER: modes.mode(mode).name}


def _ros_type(default: Any) -> int:
    if isinstance(default, bool):
        return ParameterType.PARAMETER_BOOL
    if isinstance(default, int):
        return ParameterType.PARAMETER_INTEGER
    if isinstance(default, float):
        return ParameterType.PARAMETER_DOUBLE
    if isinstance(default, str):
        return ParameterType.PARAMETER_STRING
    if isinstance(default, (list, tuple)):
        return ParameterType.PARAMETER_DOUBLE_ARRAY
    raise TypeError(f'no ROS parameter type for {default!r}')


def descriptor(spec: ParamSpec, read_only: bool | None = None, dynamic_typing: bool = False,
               note: str = '') -> ParameterDescriptor:
    """Return a ParameterDescriptor from a core spec: description, range, choices, read-only."""
    d = ParameterDescriptor()
    d.description = spec.description + (f' ({note})' if note else '')
    d.read_only = bool(spec.read_only if read_only is None else read_only)
    if dynamic_typing:
        # Empty arrays have no element type in rclpy ([] reads as a byte array), so array
        # parameters that may be empty are dynamically typed and checked in the callback.
        d.dynamic_typing = True
    else:
        d.type = _ros_type(spec.default)
    if spec.choices:
        d.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    ranged = spec.lo is not None or spec.hi is not None
    if ranged and not dynamic_typing and not isinstance(spec.default, bool):
        if isinstance(spec.default, int):
            lo = int(spec.lo) if spec.lo is not None else -(2 ** 63)
            hi = int(spec.hi) if spec.hi is not None else 2 ** 63 - 1
            d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
        elif isinstance(spec.default, float):
            lo = float(spec.lo) if spec.lo is not None else -_DOUBLE_MAX
            hi = float(spec.hi) if spec.hi is not None else _DOUBLE_MAX
            d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    return d


def python_value(value: Any) -> Any:
    """Rclpy parameter value as plain Python (arrays as lists; unset as None)."""
    if isinstance(value, (array.array, tuple)):
        return list(value)
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    return value


def parameter(name: str, value: Any, type_hint: int | None = None) -> Parameter:
    """
    Return an rclpy Parameter with an explicit type.

    Explicit so that [] is a double array and an int meant for a double parameter is sent as a
    double (``type_hint`` = the target's type).
    """
    if isinstance(value, (list, tuple, array.array)):
        vals = list(value)
        if all(isinstance(v, str) for v in vals) and vals:
            return Parameter(name, Parameter.Type.STRING_ARRAY, vals)
        if type_hint == ParameterType.PARAMETER_INTEGER_ARRAY:
            return Parameter(name, Parameter.Type.INTEGER_ARRAY, [int(v) for v in vals])
        return Parameter(name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in vals])
    if isinstance(value, bool):
        return Parameter(name, Parameter.Type.BOOL, value)
    if isinstance(value, int) and type_hint == ParameterType.PARAMETER_DOUBLE:
        return Parameter(name, Parameter.Type.DOUBLE, float(value))
    if isinstance(value, float) and type_hint == ParameterType.PARAMETER_INTEGER \
            and value.is_integer():
        return Parameter(name, Parameter.Type.INTEGER, int(value))
    return Parameter(name, value=value)


class _Group:
    """One core parameter dataclass exposed under ROS names."""

    def __init__(self, key: str, value, to_ros: dict[str, str]):
        self.key = key
        self.value = value
        self.to_ros = to_ros                      # core dotted name -> ROS name
        self.to_core = {r: c for c, r in to_ros.items()}


class Proposed:
    """What the parameters would be after a proposed change (for cross-parameter checks)."""

    def __init__(self, owner: 'NodeParameters', groups: dict, extras: dict):
        self._owner = owner
        self._groups = groups
        self._extras = extras

    def group(self, key: str):
        return self._groups.get(key, self._owner._groups[key].value)

    def value(self, ros_name: str):
        if ros_name in self._extras:
            return self._extras[ros_name]
        if ros_name in self._owner._extra_values:
            return self._owner._extra_values[ros_name]
        key, core = self._owner._ros_index[ros_name]
        return dict(core_params.flatten(self.group(key)))[core]


class NodeParameters:
    """
    Declares parameters from core specs, validates changes with the core, applies them atomically.

    Use: ``add_dataclass`` / ``add`` / ``add_check`` while constructing the node, then
    ``start()``; afterwards ``p[key]`` is the current dataclass instance of a group or the
    value of an extra parameter, and listeners get the set of changed ROS names.
    """

    def __init__(self, node):
        self._node = node
        self._groups: dict[str, _Group] = {}
        self._ros_index: dict[str, tuple[str, str]] = {}   # ROS name -> (group key, core name)
        self._extra_specs: dict[str, ParamSpec] = {}
        self._extra_values: dict[str, Any] = {}
        self._checks: list[Callable[[Proposed], str | None]] = []
        self._listeners: list[Callable[[set], None]] = []
        self._started = False

    # -- declaration -----------------------------------------------------------------------
    def add_dataclass(self, key: str, value, prefix: str = '',
                      rename: Callable[[str], str] | None = None,
                      include: Callable[[str], bool] | None = None,
                      read_only: Callable[[str], bool] | bool | None = None,
                      note: str = ''):
        """
        Declare the leaves of the dataclass ``value`` as parameters ``prefix + name``.

        ``rename`` maps a core dotted name to its ROS name (default: prefix + name);
        ``include`` selects the leaves to expose (the others keep their default);
        ``read_only`` (predicate or bool) adds read-only flags to the core's own.
        """
        to_ros = {}
        for spec in core_params.specs(value):
            if include is not None and not include(spec.name):
                continue
            ros_name = rename(spec.name) if rename else prefix + spec.name
            ro = spec.read_only
            if callable(read_only):
                ro = ro or read_only(spec.name)
            elif read_only:
                ro = True
            self._node.declare_parameter(ros_name, spec.default,
                                         descriptor(spec, read_only=ro, note=note))
            to_ros[spec.name] = ros_name
            self._ros_index[ros_name] = (key, spec.name)
        group = _Group(key, value, to_ros)
        self._groups[key] = group
        updates = {core: python_value(self._node.get_parameter(ros).value)
                   for core, ros in to_ros.items()}
        # Startup values (overrides, parameter files) pass the same core checks as changes.
        group.value = core_params.replace(value, updates)
        return group.value

    def add(self, name: str, default: Any, description: str, lo: float | None = None,
            hi: float | None = None, choices: tuple | None = None, read_only: bool = False,
            dynamic_typing: bool = False):
        """Declare one parameter that is not part of a core dataclass."""
        spec = ParamSpec(name, default, description, lo, hi, read_only, choices)
        self._node.declare_parameter(name, default,
                                     descriptor(spec, dynamic_typing=dynamic_typing))
        self._extra_specs[name] = spec
        value = self._normalise(spec, python_value(self._node.get_parameter(name).value))
        reason = core_params.check_value(spec, value)
        if reason:
            raise ValueError(reason)
        self._extra_values[name] = value
        return value

    def add_check(self, check: Callable[[Proposed], str | None]) -> None:
        """Add a cross-parameter check: it returns a reason to refuse, or None."""
        self._checks.append(check)

    def add_listener(self, listener: Callable[[set], None]) -> None:
        """Add a listener, called after an accepted change with the set of changed ROS names."""
        self._listeners.append(listener)

    def start(self) -> None:
        """Check the startup values together, then validate and apply later changes."""
        reason = self._run_checks(Proposed(self, {}, {}))
        if reason:
            raise ValueError(reason)
        self._node.add_on_set_parameters_callback(self._on_set)
        self._node.add_post_set_parameters_callback(self._on_post_set)
        self._started = True

    # -- access ----------------------------------------------------------------------------
    def __getitem__(self, key: str):
        if key in self._groups:
            return self._groups[key].value
        return self._extra_values[key]

    def ros_names(self, key: str) -> dict[str, str]:
        """Core dotted name -> ROS name of a group."""
        return dict(self._groups[key].to_ros)

    # -- validation and application ----------------------------------------------------------
    @staticmethod
    def _normalise(spec: ParamSpec, value: Any) -> Any:
        if isinstance(spec.default, list) and value is None:
            return []   # an empty array from a YAML file arrives unset
        return value

    def _propose(self, parameters) -> tuple[dict, dict, set]:
        """Return (new group values, new extra values, changed names); ValueError with a reason."""
        updates: dict[str, dict] = {}
        extras: dict[str, Any] = {}
        changed = set()
        for p in parameters:
            name = p.name
            value = python_value(p.value)
            if name in self._ros_index:
                key, core = self._ros_index[name]
                updates.setdefault(key, {})[core] = value
            elif name in self._extra_specs:
                spec = self._extra_specs[name]
                value = self._normalise(spec, value)
                reason = core_params.check_value(spec, value)
                if reason:
                    raise ValueError(reason)
                extras[name] = value
            else:
                continue   # not ours (use_sim_time, or declared by an extension)
            changed.add(name)
        groups = {}
        for key, upd in updates.items():
            group = self._groups[key]
            try:
                groups[key] = core_params.replace(group.value, upd)
            except ValueError as exc:
                raise ValueError(self._to_ros_names(group, str(exc))) from None
        return groups, extras, changed

    @staticmethod
    def _to_ros_names(group: _Group, reason: str) -> str:
        # The core names the field by its dotted core name; say the ROS name instead.
        for core, ros in sorted(group.to_ros.items(), key=lambda kv: -len(kv[0])):
            if core != ros and reason.startswith(core + ':'):
                return ros + reason[len(core):]
        return reason

    def _run_checks(self, proposed: Proposed) -> str | None:
        for check in self._checks:
            reason = check(proposed)
            if reason:
                return reason
        return None

    def _on_set(self, parameters) -> SetParametersResult:
        try:
            groups, extras, changed = self._propose(parameters)
            if changed:
                reason = self._run_checks(Proposed(self, groups, extras))
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _on_post_set(self, parameters) -> None:
        # The same proposal again (pure functions), then everything assigned at once.
        groups, extras, changed = self._propose(parameters)
        if not changed:
            return
        for key, value in groups.items():
            self._groups[key].value = value
        self._extra_values.update(extras)
        for listener in self._listeners:
            listener(changed)


# ------------------------------------------------------------------------------------------
# Pulse functions as parameters
# ------------------------------------------------------------------------------------------

# ROS channel name -> core PulseFunctions key (axis, direction); direction 0 = both.
PULSE_CHANNELS = {
    'x': ('x', 0), 'y': ('y', 0),
    'x_pos': ('x', 1), 'x_neg': ('x', -1),
    'y_pos': ('y', 1), 'y_neg': ('y', -1),
}
_CHANNEL_OF_KEY = {v: k for k, v in PULSE_CHANNELS.items()}

# (function, field, default, description); smoothing 0 = chosen by leave-one-out.
PULSE_FIELDS = (
    ('amplitude', 'points_acceleration_m_s2', [],
     'GRNN training reverse accelerations (m/s^2); empty = no function for this channel'),
    ('amplitude', 'points_amplitude', [],
     'GRNN training amplitudes (m/s for the velocity pulse, m for the position pulse, A of '
     'friction current swing for the feed-forward)'),
    ('amplitude', 'smoothing', 0.0,
     'GRNN smoothing in normalised input units; 0 = choose by leave-one-out'),
    ('amplitude', 'input_scale', 'log', 'GRNN input scale'),
    ('duration', 'points_acceleration_m_s2', [],
     'duration function reverse accelerations (m/s^2), strictly increasing'),
    ('duration', 'points_duration', [], 'optimal pulse durations (s) at those accelerations; '
     'for the feed-forward its build-up distances (m)'),
)


# The core functions name their outputs for the velocity pulse (m/s, s); the parameters carry
# the position pulse's metres and the feed-forward's current and build-up distance as well, so
# their names have no unit.
_GRNN_TO_ROS = {'points_amplitude_m_s': 'points_amplitude'}
_DURATION_TO_ROS = {'points_duration_s': 'points_duration'}


def pulse_parameter_name(channel: str, function: str, field: str) -> str:
    return f'pulse.{channel}.{function}.{field}'


def declare_pulse_parameters(params: NodeParameters) -> None:
    """Declare every pulse.* parameter and the check that the whole set builds functions."""
    for channel in PULSE_CHANNELS:
        for function, field, default, description in PULSE_FIELDS:
            name = pulse_parameter_name(channel, function, field)
            if isinstance(default, list):
                params.add(name, default, description, dynamic_typing=True)
            elif field == 'input_scale':
                params.add(name, default, description, choices=('log', 'linear'))
            else:
                params.add(name, default, description, lo=0.0, hi=1.0e3)

    def check(proposed: Proposed) -> str | None:
        try:
            pulse_functions_from_values(proposed.value)
        except ValueError as exc:
            return str(exc)
        return None

    params.add_check(check)


def _double_list(value: Any, name: str) -> list[float]:
    if value is None:
        return []
    if not isinstance(value, (list, tuple)):
        raise ValueError(f'{name}: expected an array of doubles, got {value!r}')
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f'{name}: expected an array of doubles, got an entry {v!r}')
        v = float(v)
        if not math.isfinite(v):
            raise ValueError(f'{name}: entries must be finite, got {v!r}')
        out.append(v)
    return out


def pulse_functions_from_values(get: Callable[[str], Any]) -> PulseFunctions:
    """
    Return PulseFunctions from the pulse.* values (``get(name)``).

    ValueError naming the channel.
    """
    functions = PulseFunctions()
    for channel, key in PULSE_CHANNELS.items():
        def name(function, field, _channel=channel):
            return pulse_parameter_name(_channel, function, field)
        a_acc = _double_list(get(name('amplitude', 'points_acceleration_m_s2')),
                             name('amplitude', 'points_acceleration_m_s2'))
        a_amp = _double_list(get(name('amplitude', 'points_amplitude')),
                             name('amplitude', 'points_amplitude'))
        d_acc = _double_list(get(name('duration', 'points_acceleration_m_s2')),
                             name('duration', 'points_acceleration_m_s2'))
        d_dur = _double_list(get(name('duration', 'points_duration')),
                             name('duration', 'points_duration'))
        if not (a_acc or a_amp or d_acc or d_dur):
            continue
        if not (a_acc and a_amp and d_acc and d_dur):
            raise ValueError(f'pulse.{channel}: an amplitude function and a duration function '
                             'need all four point arrays (or all four empty)')
        smoothing = get(name('amplitude', 'smoothing'))
        try:
            amplitude = GRNN.from_parameters({
                'points_acceleration_m_s2': a_acc, 'points_amplitude_m_s': a_amp,
                'smoothing': None if not smoothing else float(smoothing),
                'input_scale': get(name('amplitude', 'input_scale'))})
        except ValueError as exc:
            raise ValueError(f'pulse.{channel}.amplitude: {exc}') from None
        try:
            duration = DurationFunction.from_parameters({
                'points_acceleration_m_s2': d_acc, 'points_duration_s': d_dur})
        except ValueError as exc:
            raise ValueError(f'pulse.{channel}.duration: {exc}') from None
        functions.amplitude[key] = amplitude
        functions.duration[key] = duration
    return functions


def pulse_function_values(functions: PulseFunctions | None) -> dict[str, Any]:
    """Every pulse.* parameter for ``functions`` (channels it lacks are emptied)."""
    out = {}
    for channel in PULSE_CHANNELS:
        for function, field, default, _ in PULSE_FIELDS:
            out[pulse_parameter_name(channel, function, field)] = (
                list(default) if isinstance(default, list) else default)
    if functions is None:
        return out
    keys = set(functions.amplitude) | set(functions.duration)
    for key in keys:
        if key not in _CHANNEL_OF_KEY:
            raise ValueError(f'pulse function channel {key!r} has no parameter names; '
                             f'expected one of {sorted(_CHANNEL_OF_KEY)}')
        if key not in functions.amplitude or key not in functions.duration:
            raise ValueError(f'pulse function channel {key!r} needs both an amplitude and a '
                             'duration function')
        channel = _CHANNEL_OF_KEY[key]
        for field, value in functions.amplitude[key].to_parameters().items():
            out[pulse_parameter_name(channel, 'amplitude', _GRNN_TO_ROS.get(field, field))] = value
        for field, value in functions.duration[key].to_parameters().items():
            out[pulse_parameter_name(channel, 'duration',
                                     _DURATION_TO_ROS.get(field, field))] = value
    return out


def pulse_channel_names(functions: PulseFunctions) -> list[str]:
    """ROS channel names that have a complete pair of functions."""
    return sorted(_CHANNEL_OF_KEY[k] for k in functions.channels() if k in _CHANNEL_OF_KEY)
