"""
Search strategies for one channel at one reverse acceleration, as generators.

Protocol: a search yields a candidate PulseSetting, is sent back the criterion value of that
candidate (J or J_D, in m), or None when the trial failed twice and the candidate is skipped,
and finally returns a SearchOutcome. A skipped candidate counts as +inf, so it can never become
the optimum. The learner runs the searches of all channels side by side, one trial per step.
"""
from __future__ import annotations

from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass
import itertools
import math

import numpy as np

from .types import PulseSetting

SearchGen = Generator[PulseSetting, 'float | None', 'SearchOutcome']

_GOLDEN = 0.5 * (3.0 - math.sqrt(5.0))  # 0.382: golden-section step into the larger side
_BRACKET_GROWTH = 2.0                   # each bracket expansion step doubles


@dataclass(frozen=True)
class SearchOutcome:
    best: PulseSetting | None              # None: no candidate gave a value
    best_value: float                      # criterion at best (inf when none)
    evaluations: tuple                     # ((PulseSetting, value or None), ...) in trial order


class _Book:
    """Evaluations of one search: cache, first-minimum bookkeeping, trial order."""

    def __init__(self):
        self.cache: dict = {}
        self.evaluations: list = []
        self.best = None
        self.best_key = None
        self.best_value = math.inf

    def evaluate(self, key, candidate: PulseSetting):
        """Generate the criterion at key (inf if skipped); repeated keys cost no trial."""
        if key in self.cache:
            return self.cache[key]
        value = yield candidate
        self.evaluations.append((candidate, value))
        score = math.inf if value is None or not math.isfinite(value) else float(value)
        self.cache[key] = score
        if score < self.best_value:  # strict: the first of equal minima wins
            self.best, self.best_key, self.best_value = candidate, key, score
        return score

    def outcome(self) -> SearchOutcome:
        return SearchOutcome(self.best, self.best_value, tuple(self.evaluations))


def window_sweep(grids: Sequence[np.ndarray], window: Sequence[tuple[int, int]],
                 make: Callable[..., PulseSetting]) -> SearchGen:
    """
    Every grid point of an index window, first grid outermost (the paper's sweeps).

    With the full window this is the paper's exhaustive sweep. A narrower window (relearning
    around known values) grows by one index on a side while the best point lies on that side's
    edge and the grid goes on, so an optimum that moved further is still followed.
    """
    book = _Book()
    lo = [int(w[0]) for w in window]
    hi = [int(w[1]) for w in window]
    sizes = [len(g) for g in grids]

    def cells(ranges):
        for index in itertools.product(*ranges):
            yield from book.evaluate(index, make(*(g[i] for g, i in zip(grids, index))))

    yield from cells([range(a, b + 1) for a, b in zip(lo, hi)])
    while book.best_key is not None:
        grown = False
        for d in range(len(grids)):
            side = None
            if book.best_key[d] == lo[d] and lo[d] > 0:
                lo[d] -= 1
                side = lo[d]
            elif book.best_key[d] == hi[d] and hi[d] < sizes[d] - 1:
                hi[d] += 1
                side = hi[d]
            if side is not None:
                ranges = [range(a, b + 1) for a, b in zip(lo, hi)]
                ranges[d] = range(side, side + 1)
                yield from cells(ranges)
                grown = True
                break
        if not grown:
            break
    return book.outcome()


def profile_search(grids: Sequence[np.ndarray], start: Sequence[int],
                   make: Callable[..., PulseSetting],
                   survey_columns: Sequence[int] = ()) -> SearchGen:
    """
    Minimum of J_D on a (duration, amplitude) index grid, following its valley.

    J_D has a narrow valley along A * Td ~ constant (a longer pulse needs a smaller amplitude)
    that runs diagonally through the grid, at a slope that depends on how the grid is scaled;
    a compass search stalls on its side. So the search works on the profile
    g(column) = min over rows of J_D: at one amplitude column it finds where that column
    crosses the valley (a 1-D search along the durations), then moves to the neighbouring
    column that crosses it lower, starting there from the row found, until neither
    neighbour is lower.

    start: (row, column) guess. survey_columns: instead of the guess, columns whose
    crossings are found over the whole duration range first (golden section). A search
    started in one basin stays there, and J_D has more than one: the shortest pulse at a large
    amplitude is a second, poorer minimum on the grid's edge.
    """
    book = _Book()
    n_rows, n_columns = len(grids[0]), len(grids[1])

    def value(row, column):
        row = min(max(int(row), 0), n_rows - 1)
        return (yield from book.evaluate((row, column),
                                         make(grids[0][row], grids[1][column])))

    def crossing(column, row_guess):
        """(row, J_D) where this amplitude column crosses the valley."""
        f = lambda r: value(r, column)  # noqa: E731
        if row_guess is None:
            row = yield from _golden_indices(f, 0, n_rows - 1)
        else:
            row = yield from _descend_indices(f, row_guess, 0, n_rows - 1)
        return row, book.cache[(row, column)]

    profile = {}
    if survey_columns:
        for column in survey_columns:
            profile[int(column)] = yield from crossing(int(column), None)
    else:
        row0 = min(max(int(start[0]), 0), n_rows - 1)
        column0 = min(max(int(start[1]), 0), n_columns - 1)
        profile[column0] = yield from crossing(column0, row0)
    best = min(profile, key=lambda c: (profile[c][1], c))
    direction = +1
    while True:
        for column in (best + direction, best - direction):
            if not 0 <= column < n_columns:
                continue
            if column not in profile:
                profile[column] = yield from crossing(column, profile[best][0])
            if profile[column][1] < profile[best][1]:
                direction = column - best
                best = column
                break
        else:
            break
    return book.outcome()


def _descend_indices(value, start: int, lo: int, hi: int):
    """
    Generate the search for the index of a minimum on lo..hi near start.

    Walk downhill with doubling steps until the criterion rises, then golden section inside
    that bracket.
    """
    x = min(max(int(start), lo), hi)
    f_x = yield from value(x)
    direction = 0
    for d in (+1, -1):
        if lo <= x + d <= hi:
            f_n = yield from value(x + d)
            if f_n < f_x:
                direction = d
                break
    if direction == 0:
        return x
    step, previous = 1, x
    while True:
        n = min(max(x + direction * step, lo), hi)
        if n == x:
            return x  # downhill up to the grid's end
        f_n = yield from value(n)
        if f_n >= f_x:
            a, b = sorted((previous, n))
            return (yield from _golden_indices(value, a, b))
        previous, x, f_x = x, n, f_n
        step *= 2


def _golden_indices(value, lo: int, hi: int):
    """
    Generate the search for the index of the minimum of a unimodal function on lo..hi.

    Golden section on integers; value(i) is a generator returning the criterion, cached by the
    caller.
    """
    a, b = lo, hi
    while b - a > 2:
        c = a + int(round(_GOLDEN * (b - a)))
        d = a + int(round((1.0 - _GOLDEN) * (b - a)))
        if d <= c:
            d = c + 1
        f_c = yield from value(c)
        f_d = yield from value(d)
        if f_c <= f_d:
            b = d
        else:
            a = c
    best, best_value = a, math.inf
    for i in range(a, b + 1):
        f_i = yield from value(i)
        if f_i < best_value:
            best, best_value = i, f_i
    return best


def bracket_search(make: Callable[[float], PulseSetting], center: float, step: float,
                   lower: float, upper: float, tolerance: float,
                   max_evaluations: int = 40) -> SearchGen:
    """
    Bounded 1-D minimisation of a unimodal criterion, warm-started at center.

    Brackets the minimum with center +- step (expanding, doubling, downhill up to the
    bounds), then refines by parabolic interpolation with golden-section fallback (Brent's
    idea). Ends when the bracket around the best point is within tolerance on both sides
    (then, for a unimodal criterion, the best point is within tolerance of the minimum), or
    when two successive parabolic vertices agree with the best point to half the tolerance:
    for a smooth criterion the model has converged, and this saves the last shrinking steps
    (on a cusp such as |x|^1.5 it can end up to about 1.2 tolerances off).
    max_evaluations only guards against criteria that are far from unimodal.
    """
    book = _Book()
    lower, upper = float(lower), float(upper)

    def value(x):
        x = min(max(float(x), lower), upper)
        return (yield from book.evaluate(x, make(x))), x

    f_b, b = yield from value(center)
    step = max(float(step), tolerance)
    # -- bracket: a <= b <= c with f(b) <= f(a), f(c); a == b or c == b only at a bound
    c, f_c = b, f_b
    if b < upper:
        f_c, c = yield from value(b + step)
    if c > b and f_c < f_b:
        a, f_a, b, f_b = b, f_b, c, f_c
        direction = +1.0
    else:
        a, f_a = b, f_b
        if b > lower:
            f_a, a = yield from value(b - step)
        direction = -1.0 if (a < b and f_a < f_b) else 0.0
        if direction < 0:
            c, f_c, b, f_b = b, f_b, a, f_a
    width = step
    while direction != 0.0:
        width *= _BRACKET_GROWTH
        if direction > 0:
            if b >= upper:
                c, f_c = b, f_b
                break
            f_n, n = yield from value(b + width)
            if f_n < f_b:
                a, f_a, b, f_b = b, f_b, n, f_n
            else:
                c, f_c = n, f_n
                break
        else:
            if b <= lower:
                a, f_a = b, f_b
                break
            f_n, n = yield from value(b - width)
            if f_n < f_b:
                c, f_c, b, f_b = b, f_b, n, f_n
            else:
                a, f_a = n, f_n
                break
    # -- refine
    previous_vertex = None
    while max(b - a, c - b) > tolerance and len(book.evaluations) < max_evaluations:
        vertex = _parabola_vertex(a, f_a, b, f_b, c, f_c)
        if vertex is not None and a < vertex < c:
            if previous_vertex is not None and abs(vertex - previous_vertex) <= 0.5 * tolerance \
                    and abs(vertex - b) <= 0.5 * tolerance:
                break
            previous_vertex = vertex
            u = vertex
            if abs(u - b) < 0.25 * tolerance:
                # a trial this close to b would tell nothing: step a quarter tolerance aside
                u = b + (0.25 * tolerance if c - b > b - a else -0.25 * tolerance)
        else:
            previous_vertex = None
            u = b + _GOLDEN * (c - b) if c - b > b - a else b - _GOLDEN * (b - a)
        f_u, u = yield from value(u)
        if u in (a, b, c):
            break  # clipped onto a known point: nothing left to learn here
        if f_u < f_b:
            if u < b:
                c, f_c = b, f_b
            else:
                a, f_a = b, f_b
            b, f_b = u, f_u
        elif u < b:
            a, f_a = u, f_u
        else:
            c, f_c = u, f_u
    return book.outcome()


def _parabola_vertex(a, fa, b, fb, c, fc):
    """Abscissa of the vertex of the parabola through three points, None if not a minimum."""
    if not (a < b < c) or not all(map(math.isfinite, (fa, fb, fc))):
        return None
    p = (b - a) ** 2 * (fb - fc) - (b - c) ** 2 * (fb - fa)
    q = (b - a) * (fb - fc) - (b - c) * (fb - fa)
    if q >= 0.0:
        return None  # collinear or concave (q < 0 for a convex parabola): nothing to aim at
    return b - 0.5 * p / q
