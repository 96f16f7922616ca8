"""
The paper experiments' results: what experiments/paper.py writes and the report reads.

Typed, with one serialiser: ``PaperResults.to_dict()`` is report.json's layout (before the
report adds its comparisons and file list) and ``PaperResults.from_dict()`` reads it back.
A section the run left out is None (absent from the dict), so a quick run or a hand-built
part of a run serialises as exactly what it holds. The modes compared live here too: the
writer (paper.py) and the judge of the modes beyond the paper (beyond.py) both need them.
"""
from __future__ import annotations

from collections.abc import Mapping
import dataclasses

from ..core.trajectory import PAPER_S_CURVES

# Beyond the paper: the reversal-triggered friction current feed-forward (docs/method-beyond.md).
BEYOND_MODE = 'feedforward'
# The feed-forward learned with the observer on, the velocity pulse with a slow fall and the
# decaying velocity pulse (pulse options beyond the paper): in the full experiments, not
# --quick (a learning each).
COMBINED_MODE = 'feedforward_dob'
SHAPED_MODE = 'shaped_pulse'
DECAYING_MODE = 'decaying_pulse'
FULL_ONLY_MODES = (COMBINED_MODE, SHAPED_MODE, DECAYING_MODE)
# The modes beyond the paper that get a section of their own besides the feed-forward's.
PULSE_OPTION_MODES = (SHAPED_MODE, DECAYING_MODE)
MODES = ('none', 'dob_paper', 'dob', 'pulse', SHAPED_MODE, DECAYING_MODE, 'position_pulse',
         BEYOND_MODE, COMBINED_MODE, 'friction_free')
# Circles off the learning grid (R, F): between the learning points, and beyond a_min / a_max
# (0.00178 and 0.178 m/s^2 against 0.002 and 0.12).
OFF_GRID_CIRCLES = ((0.010, 1500.0), (0.040, 700.0), (0.025, 400.0), (0.025, 4000.0))
OFF_GRID_MODES = ('none', 'pulse', SHAPED_MODE, BEYOND_MODE, 'friction_free')   # full only


def _shallow(obj) -> dict:
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}


class _Section:
    """A flat section: its dict is its fields, in their order (values as they are)."""

    def to_dict(self) -> dict:
        return _shallow(self)

    @classmethod
    def from_dict(cls, d: Mapping):
        return cls(**d)


@dataclasses.dataclass
class CircleRuns(_Section):
    """One circle's runs: the circle and each mode's indicators (mode -> indicator dict)."""

    radius_mm: float
    feed_mm_min: float
    reverse_acceleration_mm_s2: float
    modes: dict

    @classmethod
    def of(cls, radius_m: float, feed_mm_min: float, modes: dict) -> 'CircleRuns':
        """Return the runs of the circle of radius_m at feed_mm_min (a = F^2 / R)."""
        return cls(radius_m * 1e3, feed_mm_min, (feed_mm_min / 60.0) ** 2 / (radius_m * 1e3),
                   modes)


@dataclasses.dataclass
class SCurveRuns(_Section):
    """One S-curve's runs: the paper's motion (Section 5) and each mode's indicators."""

    name: str
    axis: str
    acceleration_mm_s2: float
    velocity_mm_s: float
    distance_mm: float
    modes: dict

    @classmethod
    def of(cls, name: str, modes: dict, axis: str = 'x') -> 'SCurveRuns':
        """Return the runs of the paper's S-curve ``name`` (S1-S4) on ``axis``."""
        return cls(name, axis, **{k: float(v) for k, v in PAPER_S_CURVES[name].items()},
                   modes=modes)


@dataclasses.dataclass
class TimeVarying(_Section):
    """
    The time-varying case of one function set (paper.time_varying_case).

    Indicators (the eight and J per axis) before the friction step, after it with the old
    functions and with none, and after relearning; how soon online monitoring called for
    learning, what relearning cost, the relearned functions and J per reversal.
    """

    before: dict
    after_step: dict
    after_step_none: dict
    after_relearning: dict
    mode: str
    relearn_trials: int
    first_trials: int
    relearn_machine_time_s: float
    relearn_wall_time_s: float
    detected_after_reversals: int | None   # None: not detected
    step: dict
    functions_after_relearning: dict
    j_trace: list


# Keys of the sections kept per function set (time_varying_<set>) and per mode (beyond_<mode>).
_TIME_VARYING_PREFIX = 'time_varying_'
_BEYOND_PREFIX = 'beyond_'
_CASES = {'circle': CircleRuns, 's_curve': SCurveRuns, 'off_grid_circle': CircleRuns}


@dataclasses.dataclass
class PaperResults:
    """
    Every section of the paper experiments' results; None where the run has none.

    Below the cases and the time-varying cases, the values stay the JSON-safe dicts their own
    modules write (indicators, learning statistics, the controls, the summaries beyond the
    paper, the demo's added studies).
    """

    settings: dict | None = None
    versions: dict | None = None
    reconstructions: list | None = None
    flow: dict | None = None
    learning: dict | None = None
    circle: list[CircleRuns] | None = None
    s_curve: list[SCurveRuns] | None = None
    off_grid_circle: list[CircleRuns] | None = None
    controls: dict | None = None
    time_varying: TimeVarying | None = None   # the velocity pulse's: the paper's case
    # Other function sets' time-varying cases, by name (BEYOND_MODE; noise_seeds.py's 'own').
    time_varying_of: dict[str, TimeVarying] = dataclasses.field(default_factory=dict)
    # beyond.py's summary per mode: BEYOND_MODE's is the section 'beyond'.
    beyond: dict[str, dict] = dataclasses.field(default_factory=dict)
    # Added by the demo (cli/demo.py) and the report (circular_test.py).
    dob_bandwidth_sweep: dict | None = None
    noise_seeds: dict | None = None
    drift_study: dict | None = None
    iso230_4_circular_test: dict | None = None

    def to_dict(self) -> dict:
        """Return report.json's layout: the sections present, cases and per-mode keys flat."""
        out = {}
        for name, value in _shallow(self).items():
            if name == 'time_varying_of':
                out.update({_TIME_VARYING_PREFIX + k: v.to_dict() for k, v in value.items()})
            elif name == 'beyond':
                out.update({('beyond' if k == BEYOND_MODE else _BEYOND_PREFIX + k): v
                            for k, v in value.items()})
            elif name == 'time_varying' and value is not None:
                out[name] = value.to_dict()
            elif value is not None:
                out[name] = [c.to_dict() for c in value] if name in _CASES else value
        return out

    @classmethod
    def from_dict(cls, d: Mapping) -> 'PaperResults':
        """Read report.json's layout (the report's own comparisons and file list aside)."""
        names = {f.name for f in dataclasses.fields(cls)} - {'time_varying_of'}
        kwargs: dict = {'time_varying_of': {}, 'beyond': {}}
        for key, value in d.items():
            if key in _CASES:
                kwargs[key] = [_CASES[key].from_dict(c) for c in value]
            elif key == 'beyond':
                kwargs['beyond'][BEYOND_MODE] = value
            elif key == 'time_varying':
                kwargs[key] = TimeVarying.from_dict(value)
            elif key in names:
                kwargs[key] = value
            elif key.startswith(_TIME_VARYING_PREFIX):
                kwargs['time_varying_of'][key[len(_TIME_VARYING_PREFIX):]] = (
                    TimeVarying.from_dict(value))
            elif key.startswith(_BEYOND_PREFIX):
                kwargs['beyond'][key[len(_BEYOND_PREFIX):]] = value
            elif key not in ('comparisons', 'report_files'):   # the report's, made anew
                raise KeyError(f'not a section of the paper results: {key!r}')
        return cls(**kwargs)
