"""
The report's figures' one style: PNG at 150 dpi on the Agg canvas, and the numbers they show.

Every figure is built on its own matplotlib Figure with the Agg canvas (no pyplot state, so
repeated reports in one process neither leak nor share settings) under one fixed style, and
saved without the Software metadata: the same input gives the same bytes.
"""
from __future__ import annotations

from collections.abc import Callable
import math

import matplotlib

matplotlib.use('Agg')  # files only; never open a window (headless runs, CI)

from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

DPI = 150
M_TO_UM = 1e6

# One explicit style: defaults of this matplotlib plus these, nothing from a user rc file.
STYLE = {
    'font.family': 'DejaVu Sans',
    'font.size': 9.0,
    'axes.titlesize': 10.0,
    'axes.labelsize': 9.0,
    'legend.fontsize': 8.0,
    'xtick.labelsize': 8.0,
    'ytick.labelsize': 8.0,
    'axes.grid': True,
    'grid.alpha': 0.35,
    'grid.linewidth': 0.6,
    'lines.linewidth': 1.3,
    'lines.markersize': 5.0,
    'savefig.dpi': DPI,
    'svg.hashsalt': 'cnc_friction',
    'image.cmap': 'viridis',
}


def feed_label(feed_mm_min) -> str:
    """500.0 -> "500"; a non-integral feed keeps its decimals (file and record names)."""
    f = float(feed_mm_min)
    return str(int(round(f))) if abs(f - round(f)) < 1e-9 else f'{f:g}'


def number(value) -> float:
    """Return a plain float; None (JSON null) and non-numbers become NaN."""
    if value is None or isinstance(value, bool):
        return math.nan
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def new_figure(width_in: float, height_in: float, **kwargs) -> Figure:
    fig = Figure(figsize=(width_in, height_in), dpi=DPI, **kwargs)
    FigureCanvasAgg(fig)
    return fig


def save_png(fig: Figure, path: str) -> str:
    # No Software/creation metadata: identical input must give identical files.
    fig.savefig(path, dpi=DPI, format='png', metadata={'Software': None})
    return path


def styled(draw: Callable, *args, **kwargs):
    with matplotlib.rc_context(STYLE):
        return draw(*args, **kwargs)
