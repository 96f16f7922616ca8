"""Search strategies for one channel at one reverse acceleration, as generators.

Protocol: a search yields a candidate PulseSetting, is sent back the criterion value of that
candidate (J or J_D, in m), or None when the trial failed twice and the candidate is skipped,
and finally returns a SearchOutcome. A skipped candidate counts as +inf, so it can never become
the optimum. The learner runs the searches of all channels side by side, one trial per step.
"""
from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass

import numpy as np

from .types import PulseSetting

SearchGen = Generator[PulseSetting, "float | None", "SearchOutcome"]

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
        """Generator: the criterion at key (inf if skipped); repeated keys cost no trial."""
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
    """Every grid point of an index window, first grid outermost (the paper's sweeps).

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


def pattern_search(grids: Sequence[np.ndarray], start: Sequence[int], step: int,
                   make: Callable[..., PulseSetting]) -> SearchGen:
    """Compass search on an index grid: poll +-step along each grid, move on the first
    improvement (trying the last successful direction first), halve the step when no
    neighbour improves; ends at a point none of whose polled neighbours is better.

    For two grids, the finest poll adds the two anti-diagonal neighbours (+1, -1), (-1, +1):
    J_D has a valley along A * Td ~ constant (a longer pulse needs a smaller amplitude), and an
    axis-only poll can stall on the side of such a valley. The other diagonals would cost two
    more trials per poll for a direction the physics does not suggest.
    """
    book = _Book()
    sizes = [len(g) for g in grids]
    dims = len(grids)

    def clip(index):
        return tuple(min(max(int(i), 0), n - 1) for i, n in zip(index, sizes))

    def value(index):
        return (yield from book.evaluate(index, make(*(g[i] for g, i in zip(grids, index)))))

    x = clip(start)
    fx = yield from value(x)
    step = max(1, int(step))
    axis_moves = [tuple(s if k == d else 0 for k in range(dims)) for d in range(dims)
                  for s in (+1, -1)]
    diagonal_moves = [(+1, -1), (-1, +1)] if dims == 2 else []
    last = None
    while True:
        moves = [last] + [m for m in axis_moves if m != last] if last else list(axis_moves)
        if step == 1:
            moves += diagonal_moves  # only at the finest step, see above
        for move in moves:
            y = clip(tuple(xi + step * mi for xi, mi in zip(x, move)))
            if y == x:
                continue
            fy = yield from value(y)
            if fy < fx:
                x, fx, last = y, fy, move
                break
        else:
            if step == 1:
                break
            step = max(1, step // 2)
            last = None
    return book.outcome()


def bracket_search(make: Callable[[float], PulseSetting], center: float, step: float,
                   lower: float, upper: float, tolerance: float,
                   max_evaluations: int = 40) -> SearchGen:
    """Bounded 1-D minimisation of a unimodal criterion, warm-started at center.

    Brackets the minimum with center +- step (expanding, doubling, downhill up to the
    bounds), then refines by parabolic interpolation with golden-section fallback (Brent's
    idea). Ends when the bracket around the best point is within tolerance on both sides, or
    when two successive parabolic vertices agree with the best point to within tolerance
    (for a smooth criterion the model has then converged; this saves the last shrinking steps).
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
