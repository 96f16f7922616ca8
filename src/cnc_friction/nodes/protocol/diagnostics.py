"""
diagnostic_msgs for people: the monitor's per-axis statuses and the nodes' own.

With the units in the keys (what ``/diagnostics`` carries).
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping
import math
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from ...core.states import ABORTED, EXECUTING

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
DIAGNOSTICS_PERIOD_S = 1.0   # diagnostic_updater's default rate


def status_label(namespace: str) -> str:
    """Return the start of a status name: ``cnc_friction``, with the machine's namespace."""
    return 'cnc_friction' + ('' if namespace == '/' else f' {namespace}')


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


def servo_status(name: str, hardware_id: str, servo, motion: Mapping[str, Any], running: bool,
                 compensation_mode: str, clock_mode: str,
                 sample_period_s: float) -> DiagnosticStatus:
    """Return the slave's status: its motion and its servo; ERROR while a fault is latched."""
    fault, m = servo.fault, motion
    if fault is not None:
        level = DiagnosticStatus.ERROR
        message = (f'fault {fault.code} latched: {fault.reason}'
                   + ('; controlled stop running' if servo.stopping else
                      '; amplifiers off, call ~/reset_fault'))
    elif running:
        level, message = DiagnosticStatus.OK, f"executing {m['motion_id']}"
    else:
        level, message = DiagnosticStatus.OK, f"idle, last motion {m['state']}"
    values = [('motion state', m['state']), ('motion id', m['motion_id']),
              ('samples done', servo.k if running else m.get('samples_done', 0)),
              ('samples total', m.get('samples_total', 0)),
              ('compensation mode', compensation_mode),
              ('amplifiers enabled', servo.amplifiers_enabled),
              ('fault code', fault.code if fault else ''),
              ('fault reason', fault.reason if fault else ''),
              ('fault axis', (fault.axis or '') if fault else ''),
              ('fault sample index', fault.sample_index if fault else None),
              ('clock mode', clock_mode),
              ('servo period (s)', sample_period_s)]
    return node_status(name, hardware_id, level, message, values)


def learning_status(name: str, hardware_id: str, s: Mapping[str, Any]) -> DiagnosticStatus:
    """
    Return the supervisor's status from its state ``s``.

    WARN when learning is necessary, ERROR after a failed learning or with a refused
    functions file.
    """
    level = DiagnosticStatus.OK
    if s['learning_necessary']:
        level = DiagnosticStatus.WARN
    if s['functions_refused'] or (s['task'] == 'learning' and s['state'] == ABORTED):
        level = DiagnosticStatus.ERROR
    if s['task'] == 'learning' and s['state'] == EXECUTING:
        message = (f"learning {s['learning_id']}: {s['stage']}, trial {s['trial_count']}"
                   f" of about {s['expected_trials']}")
    elif s['learning_necessary']:
        # Which axis, which direction and by how much (online monitoring), or the test's J.
        why = '; '.join(s.get('monitoring_reasons') or []) or f"J > J_r = {s['J_r_um']:g} um"
        message = f'learning is necessary: {why}'
    elif s['reason']:
        message = f"{s['task'] or 'idle'} {s['state']}: {s['reason']}"
    else:
        message = f"{s['task'] or 'idle'} {s['state']}"
    values = [('state', s['state']), ('task', s['task']), ('stage', s['stage']),
              ('trials', s['trial_count']), ('expected trials', s['expected_trials']),
              ('fraction done', s['fraction_done']),
              ('reverse acceleration (mm/s^2)',
               None if s['reverse_acceleration_m_s2'] is None
               else s['reverse_acceleration_m_s2'] * 1e3),
              ('machine time (s)', s['machine_time_s']),
              ('learning necessary', s['learning_necessary']),
              ('J_r (um)', s['J_r_um'])]
    values += [(f'best J {ch} (um)', v) for ch, v in sorted(s['best_J_um'].items())]
    values += [(f'last J {a} (um)', v) for a, v in sorted(s['last_J_um'].items())]
    for key, m in sorted((s.get('monitoring') or {}).items()):
        values += [(f'monitor {key} median J (um)', m['J_um']),
                   (f'monitor {key} J over reference', m['J_ratio']),
                   (f'monitor {key} peak over reference', m['peak_ratio']),
                   (f'monitor {key} learning necessary', m['learning_necessary'])]
    values += [('functions file', s['functions_file']),
               ('functions learned at', s['functions_learned_at'] or '')]
    return node_status(name, hardware_id, level, message, values)
