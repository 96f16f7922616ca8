"""
diagnostic_msgs for people: the monitor's per-axis statuses and the nodes' own.

With the units in the keys (what ``/diagnostics`` carries).
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping
import math
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

# Core indicator key -> diagnostics key (units in the key, as PlotJuggler shows them).
DIAGNOSTIC_KEYS = (
    ('contour_error_peak_um', 'peak contour error (um)'),
    ('tracking_error_abs_peak_um', 'absolute peak tracking error (um)'),
    ('tracking_error_rms_um', 'RMS tracking error (um)'),
    ('tracking_error_abs_mean_um', 'absolute mean tracking error (um)'),
    ('J_um', 'J (um)'),
)
LEVELS = {'OK': DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN,
          'ERROR': DiagnosticStatus.ERROR, 'STALE': DiagnosticStatus.STALE}


def _number(value) -> str:
    v = float(value)
    return 'nan' if math.isnan(v) else format(v, '.6g')


def axis_status(name: str, axis: str, values: Mapping[str, float], level: str, message: str,
                extra: Mapping[str, float] | None = None) -> DiagnosticStatus:
    """One axis: the indicator values (core keys) as KeyValues with units in the keys."""
    status = DiagnosticStatus()
    status.level = LEVELS[level]
    status.name = name
    status.hardware_id = axis
    status.message = message
    kv = [KeyValue(key=label, value=_number(values.get(key, math.nan)))
          for key, label in DIAGNOSTIC_KEYS]
    for key, value in (extra or {}).items():
        kv.append(KeyValue(key=key, value=_number(value)))
    status.values = kv
    return status


def diagnostic_value(value) -> str:
    """Return a KeyValue value: numbers as numeric strings, the rest as text."""
    if value is None:
        return ''
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (int, float)):
        return _number(value)
    return str(value)


def node_status(name: str, hardware_id: str, level: int, message: str,
                values: Iterable[tuple[str, Any]]) -> DiagnosticStatus:
    """Return a node's status: (key, value) pairs, units in the keys."""
    status = DiagnosticStatus(level=level, name=name, hardware_id=hardware_id,
                              message=message)
    status.values = [KeyValue(key=k, value=diagnostic_value(v)) for k, v in values]
    return status


def diagnostic_array(statuses: Iterable[DiagnosticStatus], stamp) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = list(statuses)
    return msg


def read_axis_status(status: DiagnosticStatus) -> dict[str, float]:
    """Diagnostics key -> number, for readers of /diagnostics (tests, tools)."""
    out = {}
    for kv in status.values:
        try:
            out[kv.key] = float(kv.value)
        except ValueError:
            pass
    return out
