"""
Which contour error a motion is judged by: the one rule for the core and the graph.

A circle program (motion "circle", or any program with a radius) is judged against its
nominal circle (centre and radius from the program's metadata); an S-curve moves one axis,
so its contour error is the other axis' deviation (the indicators' contour=None); anything
else against the commanded path. A descriptor may name one explicitly with ``contour``:
"circle", "path" or "axis".
"""
from __future__ import annotations

from collections.abc import Mapping

AXIS_CONTOUR = 'axis'
CONTOURS = ('circle', 'path', AXIS_CONTOUR)


def contour_of(metadata: Mapping) -> tuple[str | None, tuple | None, float | None]:
    """Return (indicators contour mode, centre, radius) for a program's metadata or descriptor."""
    wanted = metadata.get('contour')
    center, radius = metadata.get('center_m'), metadata.get('radius_m')
    if wanted == AXIS_CONTOUR:
        return None, None, None
    if wanted == 'path':
        return 'path', None, None
    if (wanted == 'circle' or metadata.get('motion') == 'circle' or radius is not None) \
            and radius is not None:
        c = center if center is not None else (0.0, 0.0)
        return 'circle', (float(c[0]), float(c[1])), float(radius)
    if metadata.get('motion') == 's_curve':
        return None, None, None
    return 'path', None, None


def contour_label(contour: str | None) -> str:
    """Return the name a contour mode goes by in messages and reports."""
    return AXIS_CONTOUR if contour is None else contour


def window_bounds(index: int, samples: int, total: int, contour: str | None,
                  path_window: int) -> tuple[int, int]:
    """
    Return (lo, hi): the samples a reversal's monitoring window is evaluated on.

    The window starts at the reversal's sample ``index`` and is ``samples`` long, in a record
    of ``total``. The path contour at a sample looks ``path_window`` command segments each
    side: a sub-record with that margin gives exactly the numbers of the whole record.
    """
    end = min(index + samples, total)
    if contour == 'path':
        return max(0, index - path_window), min(total, index + samples + path_window + 1)
    return index, end
