"""
The paper's published numbers, for the report to set beside this emulation's results.

Feng et al. 2015 kept only Table 3 through the text extraction (see
/work/shared/paper/NOTES.md); Tables 4 (Y axis) and 5 (S-curves) were lost, and only the
text's claimed minimum reductions survive for them. Everything here is plain data plus two
small derived quantities (the reverse acceleration column and the reductions), so the report
can print them and the tests can check them against the text.
"""
from __future__ import annotations

import math

from ..core.trajectory import PAPER_S_CURVES

# The four numbers of each Table 3 cell, in the table's order. The headers were lost: the
# mapping below is an inference (see TABLE3_HEADER_INFERENCE), not a recovered fact.
TABLE3_ORDER = (
    'contour_error_peak_um',
    'tracking_error_abs_mean_um',
    'tracking_error_abs_peak_um',
    'tracking_error_rms_um',
)

TABLE3_HEADER_INFERENCE = (
    "Table 3's column headers were lost in the text extraction. The four numbers of each cell "
    "are read, in the table's order, as peak contour error, absolute mean tracking error, "
    'absolute peak tracking error and RMS tracking error: the 1st is close to the 3rd and the '
    '2nd is at most the 4th in every cell, which is what these indicators do at a single-axis '
    'reversal (an inference, not a recovered fact). The reverse acceleration column is '
    'computed as a = F^2 / R, not recovered.')

TABLE3_RADIUS_MM = 25.0
RADIUS_M = TABLE3_RADIUS_MM / 1e3   # the test circles' radius, every run's
TABLE3_METHODS = ('WTFC', 'WFC', 'WDOB')   # without compensation, with it, with the observer

# Feed (mm/min) -> method -> four values in TABLE3_ORDER, micrometres (X-axis reversal).
TABLE3 = {
    500.0: {'WTFC': (6.89, 3.33, 6.93, 3.84), 'WFC': (2.50, 1.54, 2.53, 1.61),
            'WDOB': (4.96, 2.24, 4.73, 2.62)},
    1000.0: {'WTFC': (13.37, 4.70, 13.36, 6.25), 'WFC': (2.06, 0.81, 2.07, 0.97),
             'WDOB': (10.56, 3.19, 10.01, 2.92)},
    2000.0: {'WTFC': (18.99, 6.26, 19.11, 8.56), 'WFC': (4.15, 1.36, 4.09, 1.72),
             'WDOB': (17.09, 4.63, 16.79, 5.70)},
    3000.0: {'WTFC': (20.09, 7.46, 20.21, 9.66), 'WFC': (5.30, 2.09, 5.29, 2.46),
             'WDOB': (18.95, 5.84, 17.95, 8.15)},
}
# The test circles' feeds, mm/min: Table 3's rows, every run's (Sections 5 and beyond).
FEEDS_MM_MIN = tuple(TABLE3)
QUICK_FEEDS_MM_MIN = (1000.0, 3000.0)   # a --quick run's two (demo, calibrate)

# Which run mode stands for which column of the paper.
METHOD_OF_MODE = {'none': 'WTFC', 'pulse': 'WFC', 'dob': 'WDOB'}

# The text's claimed minimum reductions (with compensation against without), percent. The
# sentence lists four indicator symbols that were lost. For Table 3 the claims equal the
# minima over the feeds of Table 3's own columns in the table's order (63.7, 53.8, 63.5,
# 58.1 %), so the claims follow the table's order; the Table 4 and Table 5 sentences are
# worded the same way and are mapped the same way (an assumption: their tables are lost).
CLAIM_ORDER_NOTE = (
    'The claimed minimum reductions are listed in the text with their indicator symbols lost. '
    "For Table 3 they equal the smallest WFC reductions of Table 3's four columns in the "
    "table's order (63.7, 53.8, 63.5, 58.1 %), so they are mapped like Table 3's columns; the "
    'Y-axis (Table 4) and S-curve (Table 5) claims are worded identically and are mapped the '
    'same way (an assumption, as those tables were lost).')

CLAIMED_MIN_REDUCTION_PCT = {
    'x_circle': dict(zip(TABLE3_ORDER, (63.0, 54.0, 63.0, 58.0))),   # Table 3
    'y_circle': dict(zip(TABLE3_ORDER, (71.0, 62.0, 71.0, 69.0))),   # Table 4 (lost)
    's_curve': dict(zip(TABLE3_ORDER, (76.0, 71.0, 76.0, 75.0))),    # Table 5 (lost)
}
CLAIMED_OVERALL_MIN_REDUCTION_PCT = 54.0   # abstract and conclusions: "more than 54%"

# The S-shaped trapezoidal-velocity motions of Section 5 (one axis): the core's programs.
S_CURVES = PAPER_S_CURVES


def reverse_acceleration_mm_s2(feed_mm_min: float, radius_mm: float = TABLE3_RADIUS_MM) -> float:
    """Centripetal acceleration F^2 / R of a circle, mm/s^2 (F in mm/min, R in mm)."""
    feed_mm_s = float(feed_mm_min) / 60.0
    return feed_mm_s * feed_mm_s / float(radius_mm)


def reduction_pct(reference: float | None, value: float | None) -> float:
    """100 (reference - value) / reference; NaN when either is missing or reference <= 0."""
    if reference is None or value is None:
        return math.nan
    reference, value = float(reference), float(value)
    if not (math.isfinite(reference) and math.isfinite(value)) or reference <= 0.0:
        return math.nan
    return 100.0 * (reference - value) / reference


def table3_cell(feed_mm_min: float, method: str) -> dict | None:
    """Return {indicator key: um} of Table 3 at a feed and method; None when not a paper feed."""
    row = TABLE3.get(float(feed_mm_min))
    if row is None:
        return None
    return dict(zip(TABLE3_ORDER, row[method]))


def table3_rows() -> list[dict]:
    """Table 3 as rows with the computed acceleration and the paper's own reductions."""
    rows = []
    for feed in sorted(TABLE3):
        cells = {m: table3_cell(feed, m) for m in TABLE3_METHODS}
        rows.append({
            'feed_mm_min': feed,
            'reverse_acceleration_mm_s2': reverse_acceleration_mm_s2(feed),
            'values_um': cells,
            'reduction_pct': {m: {k: reduction_pct(cells['WTFC'][k], cells[m][k])
                                  for k in TABLE3_ORDER} for m in ('WFC', 'WDOB')},
        })
    return rows


def table3_min_reduction_pct(method: str = 'WFC') -> dict:
    """Smallest reduction over the feeds per indicator, from Table 3 itself (checks the claim)."""
    rows = table3_rows()
    return {k: min(r['reduction_pct'][method][k] for r in rows) for k in TABLE3_ORDER}
