"""
The circles of a run as an ISO 230-4 circular test, as a ballbar or a control's screen reports.

Per circle and mode: the circular deviation G and the radial deviations F_max, F_min (about
the least-squares circle of the grating-scale trace, ``core.indicators.iso230_4_circular``),
with what ISO 230-4 asks a report to state beside them: the nominal diameter, the feed, the
direction of motion, the start angle, and whether compensation was on. Direction and start
angle are read from the record's position command, so they are what ran, not what was meant.

``with_circular_test(results, records)`` adds the section ``iso230_4_circular_test`` to a
copy of the results (report.json); ``markdown(results)`` renders it (report.md).
"""
from __future__ import annotations

from collections.abc import Mapping
import dataclasses
import math

import numpy as np

from .figure_style import feed_label   # the record names' form of a feed
from ..core.indicators import fit_circle_lsq, iso230_4_circular
from ..core.modes import in_report_order, is_report_row, report_row
from ..experiments.paper_results import PaperResults

TRACE = ('grating-scale feedback (x, y) over the whole programmed revolution, speed ramps '
         'and dwells included; sampled every servo period')
CENTRE = 'least-squares circle of the trace (ISO 230-4); F about the nominal radius'
DASH = '—'


def direction_and_start(record) -> tuple[str, float]:
    """Return ('CCW' or 'CW', start angle in degrees in [0, 360)) of the commanded circle."""
    x = np.asarray(record.get('x', 'position_command_m'), dtype=float)
    y = np.asarray(record.get('y', 'position_command_m'), dtype=float)
    (cx, cy), _ = fit_circle_lsq(x, y)
    u, v = x - cx, y - cy
    # The signed area swept about the centre: positive counter-clockwise (seen from +Z).
    swept = float(np.sum(u[:-1] * v[1:] - u[1:] * v[:-1]))
    start = math.degrees(math.atan2(v[0], u[0])) % 360.0
    return ('CCW' if swept > 0.0 else 'CW'), start


def circle_row(record, name: str, feed_mm_min: float, radius_mm: float, mode: str) -> dict:
    """Return the circular test of one record: what ISO 230-4 states, and G, F_max, F_min."""
    direction, start_deg = direction_and_start(record)
    values = iso230_4_circular(record.get('x', 'position_feedback_m'),
                               record.get('y', 'position_feedback_m'), radius_mm * 1e-3)
    # The row's words for the compensation, None when none runs (friction_free removes the
    # friction from the plant instead); a name the table does not know is reported as off.
    label = report_row(mode).circular_label if is_report_row(mode) else None
    return {
        'record': name, 'mode': mode,
        'nominal_diameter_mm': 2.0 * float(radius_mm), 'feed_mm_min': float(feed_mm_min),
        'direction': direction, 'start_angle_deg': start_deg,
        'compensation_on': label is not None, 'compensation': label or 'off',
        'G_um': values['G_um'], 'F_max_um': values['F_max_um'], 'F_min_um': values['F_min_um'],
        'lsq_center_um': [c * 1e6 for c in values['center_m']],
        'lsq_radius_minus_nominal_um': (values['radius_lsq_m'] - radius_mm * 1e-3) * 1e6,
        'sample_count': values['sample_count'],
    }


def circular_test(results: PaperResults, records: Mapping) -> dict:
    """Return the section: one row per circle of ``results`` and mode with a record."""
    rows, missing = [], []
    for entry in results.circle or []:
        feed, radius_mm = entry.feed_mm_min, entry.radius_mm
        if feed is None or not radius_mm:
            continue
        for mode in in_report_order(entry.modes.keys()):
            name = f'circle_F{feed_label(feed)}_{mode}'
            if name in records:
                rows.append(circle_row(records[name], name, feed, radius_mm, mode))
            else:
                missing.append(name)
    return {'standard': 'ISO 230-4:2005 circular test, one direction per circle',
            'trace': TRACE, 'centre': CENTRE, 'rows': rows, 'records_missing': missing}


def with_circular_test(results: PaperResults, records: Mapping | None) -> PaperResults:
    """Return a copy of ``results`` with the circular-test section (when circles ran)."""
    if not results.circle:
        return dataclasses.replace(results)
    return dataclasses.replace(results,
                               iso230_4_circular_test=circular_test(results, records or {}))


def _um(value) -> str:
    return DASH if value is None or not math.isfinite(value) else f'{value:.2f}'


def markdown(results: PaperResults) -> list:
    """Return the report.md lines of the section (none when the results have no circles)."""
    section = results.iso230_4_circular_test
    if not section:
        return []
    out = ['## Circular test (ISO 230-4)', '',
           f'Trace: {section["trace"]}. Centre: {section["centre"]}. G = F_max − F_min is the '
           'circular deviation (the radial band of the trace); F_max and F_min are the '
           'largest and smallest radius minus the nominal radius.', '']
    rows = section.get('rows') or []
    if not rows:
        out += ['_No circle records in this run: the circular test needs them._', '']
    else:
        out += ['| F (mm/min) | diameter (mm) | direction | start angle (°) | mode | '
                'compensation | G (µm) | F_max (µm) | F_min (µm) | samples |',
                '|---:|---:|:---|---:|:---|:---|---:|---:|---:|---:|']
        for r in rows:
            comp = f'on: {r["compensation"]}' if r['compensation_on'] else 'off'
            out.append(f'| {r["feed_mm_min"]:g} | {r["nominal_diameter_mm"]:g} | '
                       f'{r["direction"]} | {r["start_angle_deg"]:.1f} | {r["mode"]} | '
                       f'{comp} | {_um(r["G_um"])} | {_um(r["F_max_um"])} | '
                       f'{_um(r["F_min_um"])} | {r["sample_count"]} |')
        out.append('')
    if section.get('records_missing'):
        out += ['Not tested (no record): ' + ', '.join(section['records_missing']) + '.', '']
    return out
