"""
The report's results tables: the circles and S-curves per method beside the paper's numbers.

The cells (µm, %, numbers; a dash where a value is missing), Markdown tables, a results
entry's value per compensation mode and its reduction against none, and the three tables
of report.md that line the run up with the paper: X-axis circles beside Table 3, Y-axis
circles and S-curves S1-S4 beside the text's claimed reductions.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
import math

from .figure_style import feed_label, number
from ..experiments import paper_tables as paper
from ..experiments.paper_results import CircleRuns, MODES, PaperResults, SCurveRuns

INDICATORS = paper.TABLE3_ORDER   # the paper's order, so the run's rows line up with Table 3
INDICATOR_NAME = {
    'contour_error_peak_um': 'peak contour error',
    'tracking_error_abs_mean_um': 'abs. mean tracking error',
    'tracking_error_abs_peak_um': 'abs. peak tracking error',
    'tracking_error_rms_um': 'RMS tracking error',
}

DASH = '—'


# ---------------------------------------------------------------------------- cells

def um(value) -> str:
    """Return a length in µm with two decimals, a dash if missing."""
    v = number(value)
    return f'{v:.2f}' if math.isfinite(v) else DASH


def pct(value) -> str:
    """Return a percentage with one decimal, a dash if missing."""
    v = number(value)
    return f'{v:.1f} %' if math.isfinite(v) else DASH


def num(value, digits: int = 3) -> str:
    """Return a number to ``digits`` significant digits, a dash if missing."""
    v = number(value)
    return f'{v:.{digits}g}' if math.isfinite(v) else DASH


def markdown_table(header: list, rows: list) -> list:
    """
    Return the lines of a Markdown table.

    In a cell, "|" is escaped and a line break is a space.
    """
    def cell(value) -> str:
        return str(value).replace('|', '\\|').replace('\n', ' ')

    out = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    out += ['| ' + ' | '.join(cell(c) for c in row) + ' |' for row in rows]
    return out


def mode_value(entry: CircleRuns | SCurveRuns, mode: str, key: str) -> float:
    """Return a results entry's ``key`` under compensation ``mode`` (NaN if missing)."""
    return number((entry.modes.get(mode) or {}).get(key))


def _reduction(entry: CircleRuns | SCurveRuns, mode: str, key: str) -> float:
    return paper.reduction_pct(mode_value(entry, 'none', key), mode_value(entry, mode, key))


# ---------------------------------------------------------------------------- tables

def _mode_cells(entry: CircleRuns | SCurveRuns, full_key: str) -> list:
    return [um(mode_value(entry, m, full_key)) for m in MODES]


def _reductions(entry: CircleRuns | SCurveRuns, full_key: str) -> list:
    return [pct(_reduction(entry, m, full_key)) for m in ('pulse', 'dob_paper', 'dob')]


def _min_summary(entries: list, axis_of: Callable, claims: Mapping,
                 paper_min: Mapping | None = None) -> list:
    """Smallest reduction over the cases per indicator, beside the paper's claim."""
    header = ['indicator', 'paper claim (min)']
    if paper_min is not None:
        header.append('paper Table 3 WFC (min)')
    header += ['pulse (min)', 'dob_paper (min)', 'dob (min)', 'position_pulse (min)']
    rows = []
    for key in INDICATORS:
        row = [INDICATOR_NAME[key], f'> {claims[key]:g} %']
        if paper_min is not None:
            row.append(pct(paper_min[key]))
        for mode in ('pulse', 'dob_paper', 'dob', 'position_pulse'):
            reds = [_reduction(e, mode, f'{axis_of(e)}_{key}') for e in entries]
            reds = [r for r in reds if math.isfinite(r)]
            row.append(pct(min(reds)) if reds else DASH)
        rows.append(row)
    return markdown_table(header, rows)


def x_circle_section(results: PaperResults) -> list:
    """Return the lines of the X-axis circles beside the paper's Table 3."""
    out = ["## Circles, X-axis reversal, beside the paper's Table 3", '']
    circles = list(results.circle or [])
    if not circles:
        return out + ['_Not in this run (section `circle` missing)._', '']
    out += [paper.TABLE3_HEADER_INFERENCE, '',
            'Paper columns: WTFC without compensation, WFC with the learned pulse, WDOB with '
            'the disturbance observer (Table 3, R = 25 mm). This run: none, dob_paper (the '
            "paper's observer: bandwidth calibrated to WDOB's X peaks), dob (a well-designed "
            'observer by the stated rule), pulse (learned velocity pulse), position_pulse '
            "(Mei et al.'s position pulse), friction_free (the plant without friction: the "
            'floor). Every method is judged over the monitoring time Tm of the uncompensated '
            'run at that feed.', '']
    header = ['F (mm/min)', 'a (mm/s²)', 'indicator', 'paper WTFC', 'paper WFC', 'paper WDOB',
              'paper WFC red.', 'paper WDOB red.'] + list(MODES) + [
              'none / WTFC', 'dob_paper / WDOB', 'pulse / WFC', 'pulse red.', 'dob_paper red.',
              'dob red.']
    rows = []
    for entry in sorted(circles, key=lambda e: e.feed_mm_min):
        feed, accel = entry.feed_mm_min, entry.reverse_acceleration_mm_s2
        cells = {m: paper.table3_cell(feed, m) if math.isfinite(feed) else None
                 for m in paper.TABLE3_METHODS}
        for i, key in enumerate(INDICATORS):
            full = f'x_{key}'
            if cells['WTFC'] is not None:
                pv = [um(cells[m][key]) for m in paper.TABLE3_METHODS]
                pr = [pct(paper.reduction_pct(cells['WTFC'][key], cells[m][key]))
                      for m in ('WFC', 'WDOB')]
                ratios = [num(mode_value(entry, m, full) / cells[c][key])
                          for m, c in (('none', 'WTFC'), ('dob_paper', 'WDOB'), ('pulse', 'WFC'))]
            else:
                pv, pr, ratios = [DASH] * 3, [DASH] * 2, [DASH] * 3
            rows.append([feed_label(feed) if i == 0 else '',
                         num(accel, 4) if i == 0 else '', INDICATOR_NAME[key]] + pv + pr
                        + _mode_cells(entry, full) + ratios
                        + [pct(_reduction(entry, m, full))
                           for m in ('pulse', 'dob_paper', 'dob')])
    out += markdown_table(header, rows) + ['']
    out += ['Smallest reduction over the feeds (paper claim: Section 5 text):', '']
    out += _min_summary(circles, lambda e: 'x', paper.CLAIMED_MIN_REDUCTION_PCT['x_circle'],
                        paper.table3_min_reduction_pct('WFC')) + ['']
    return out + [paper.CLAIM_ORDER_NOTE, '']


def y_circle_section(results: PaperResults) -> list:
    """Return the lines of the Y-axis circles beside the text's claimed reductions."""
    out = ["## Circles, Y-axis reversal (the paper's Table 4 was lost)", '']
    circles = list(results.circle or [])
    if not circles:
        return out + ['_Not in this run (section `circle` missing)._', '']
    claims = paper.CLAIMED_MIN_REDUCTION_PCT['y_circle']
    out += ["Table 4 itself was lost in the text extraction; the text's claimed minimum "
            'reductions with the pulse are shown instead.', '']
    header = (['F (mm/min)', 'a (mm/s²)', 'indicator'] + list(MODES)
              + ['pulse red.', 'dob_paper red.', 'dob red.', 'paper claim (min red.)'])
    rows = []
    for entry in sorted(circles, key=lambda e: e.feed_mm_min):
        for i, key in enumerate(INDICATORS):
            full = f'y_{key}'
            rows.append([feed_label(entry.feed_mm_min) if i == 0 else '',
                         num(entry.reverse_acceleration_mm_s2, 4) if i == 0 else '',
                         INDICATOR_NAME[key]] + _mode_cells(entry, full)
                        + _reductions(entry, full) + [f'> {claims[key]:g} %'])
    out += markdown_table(header, rows) + ['', 'Smallest reduction over the feeds:', '']
    out += _min_summary(circles, lambda e: 'y', claims) + ['']
    return out


def s_curve_section(results: PaperResults) -> list:
    """Return the lines of the S-curves S1-S4 beside the text's claimed reductions."""
    out = ["## S-curves S1-S4 (the paper's Table 5 was lost)", '']
    entries = list(results.s_curve or [])
    if not entries:
        return out + ['_Not in this run (section `s_curve` missing)._', '']
    claims = paper.CLAIMED_MIN_REDUCTION_PCT['s_curve']
    out += ["One-axis trapezoidal-velocity motions; only the moving axis' indicators are "
            "shown. Table 5 was lost; the text's claimed minimum reductions are shown.", '']
    header = (['motion', 'axis', 'a (mm/s²)', 'v (mm/s)', 'd (mm)', 'indicator'] + list(MODES)
              + ['pulse red.', 'dob_paper red.', 'dob red.', 'paper claim (min red.)'])
    rows = []
    for entry in sorted(entries, key=lambda e: e.name):
        axis = entry.axis
        for i, key in enumerate(INDICATORS):
            full = f'{axis}_{key}'
            lead = ([entry.name, axis.upper(), num(entry.acceleration_mm_s2),
                     num(entry.velocity_mm_s), num(entry.distance_mm)] if i == 0 else [''] * 5)
            rows.append(lead + [INDICATOR_NAME[key]] + _mode_cells(entry, full)
                        + _reductions(entry, full) + [f'> {claims[key]:g} %'])
    out += markdown_table(header, rows) + ['', 'Smallest reduction over S1-S4:', '']
    out += _min_summary(entries, lambda e: e.axis, claims) + ['']
    return out
