"""
Which contour error a motion is judged by: the one rule for the core and the graph.

A circle program (motion "circle", or any program with a radius) is judged against its
nominal circle (centre and radius from the program's metadata); an S-curve moves one axis,
so its contour error is the other axis' deviation (the indicators' contour=None); anything
else against the commanded path. A descriptor may name one explicitly with ``contour``:
"circle", "path" or "axis".

The contour errors themselves: the radial error against a circle, and the signed distance to
the commanded path (contour_error_path_m).
"""
from __future__ import annotations

from collections.abc import Mapping
import itertools

import numpy as np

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


def contour_error_circle_m(x_m, y_m, center_m, radius_m: float) -> np.ndarray:
    """Radial contour error r - R against the nominal circle; positive outside."""
    x = np.asarray(x_m, dtype=float)
    y = np.asarray(y_m, dtype=float)
    return np.hypot(x - center_m[0], y - center_m[1]) - float(radius_m)


def _unit_rows(d: np.ndarray) -> np.ndarray:
    """Return the unit vectors of the rows of d; zero rows stay zero."""
    length = np.hypot(d[:, 0], d[:, 1])
    safe = np.where(length > 0.0, length, 1.0)
    return d / safe[:, None]


def contour_error_path_m(x_ref_m, y_ref_m, x_m, y_m, window_samples: int = 200) -> np.ndarray:
    """
    Signed distance from each actual point to the reference polyline, m.

    Sign convention: positive to the RIGHT of the reference direction of travel, so that on a
    counter-clockwise circle the result equals r - R (outside positive); on a clockwise circle
    it equals R - r. Sample k is compared only with segments j in [k - W, k + W] (W =
    window_samples) of the time-synchronous reference, so the nearest point cannot jump to
    another part of the path. Exact point-to-segment distances; zero-length segments
    (standstill) are skipped, and a sample whose window holds no segment of nonzero length
    gets NaN. At a vertex the side is taken from the bisector of the two adjacent segments.

    Of the window's segments only those that can be nearest are measured (PathGeometry); the
    result is that of measuring them all (test_indicators compares with that brute force).
    """
    ref = np.column_stack([np.asarray(x_ref_m, dtype=float), np.asarray(y_ref_m, dtype=float)])
    act = np.column_stack([np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float)])
    if ref.shape != act.shape:
        raise ValueError('reference and actual paths must be sampled synchronously')
    n = ref.shape[0]
    if n < 2:
        raise ValueError('the reference polyline needs at least two points')
    w = int(window_samples)
    if w < 0:
        raise ValueError('window_samples must be >= 0')
    path = PathGeometry(ref)
    k, j = path.candidates(act, w)
    return path.signed_distance_m(act, k, j)


class PathGeometry:
    """
    The reference polyline of contour_error_path_m: segments, tangents, and the search.

    Segment j runs from ref[j] to ref[j + 1]. For each actual point the search keeps the
    segments of its window that can be nearest: with U the distance to one segment of the
    window and L the longest segment, the nearest segment starts within U + L of the point
    (triangle inequality), so a k-d tree of the segments' starts finds every candidate. U is
    the distance to the segment with a length nearest the sample's own; a small window is
    measured in full.
    """

    # Margin on the search radius for rounding: distances are exact to a few ulp.
    _RADIUS_MARGIN = 1e-9
    # Windows this small are measured in full: cheaper than the search.
    SMALL_WINDOW = 16

    def __init__(self, ref: np.ndarray):
        self.ref = ref
        self.start = ref[:-1]
        self.dir = ref[1:] - ref[:-1]
        self.len2 = np.einsum('ij,ij->i', self.dir, self.dir)
        unit = _unit_rows(self.dir)
        # Tangent at vertex v: sum of the unit directions of the segments meeting there.
        unit_padded = np.vstack([np.zeros((1, 2)), unit, np.zeros((1, 2))])
        self.vertex_tangent = unit_padded[:-1] + unit_padded[1:]   # (n, 2)

    def _measure(self, act, k, j):
        """Return t, the actual point minus its nearest point on segment j, and dist^2."""
        p, a, d, l2 = act[k], self.start[j], self.dir[j], self.len2[j]
        valid = l2 > 0.0
        t = np.einsum('kx,kx->k', p - a, d) / np.where(valid, l2, 1.0)
        t = np.clip(t, 0.0, 1.0)
        diff = p - (a + t[:, None] * d)
        dist2 = np.where(valid, np.einsum('kx,kx->k', diff, diff), np.inf)
        return t, diff, dist2

    def candidates(self, act: np.ndarray, w: int):
        """
        Return (sample, segment) pairs, grouped by sample in order.

        Every segment that can be nearest, at least one per sample listed; a sample not listed
        has none (NaN).
        """
        n = act.shape[0]
        last = n - 2
        k_all = np.arange(n)
        lo = np.clip(k_all - w, 0, last)
        hi = np.clip(k_all + w, 0, last)
        finite = np.isfinite(act).all(axis=1)
        if w <= self.SMALL_WINDOW or not np.isfinite(self.ref).all():
            kf = k_all[finite]
            spans = hi[kf] - lo[kf] + 1
            kk = np.repeat(kf, spans)
            first = np.repeat(np.cumsum(spans) - spans, spans)
            return kk, lo[kk] + np.arange(kk.size) - first
        # U: the distance to the window's segment with a length nearest its own sample.
        valid = self.len2 > 0.0
        seg = np.arange(n - 1)
        after = np.minimum.accumulate(np.where(valid, seg, n)[::-1])[::-1]
        before = np.maximum.accumulate(np.where(valid, seg, -1))
        j0 = np.clip(k_all, 0, last)
        bound = np.full(n, np.inf)
        for j in (after[j0], before[j0]):
            inside = finite & (j >= lo) & (j <= hi)
            _, _, d2 = self._measure(act, k_all[inside], j[inside])
            bound[inside] = np.minimum(bound[inside], np.sqrt(d2))
        fast = np.isfinite(bound)            # the others have no segment with a length
        longest = float(np.sqrt(self.len2.max()))
        radius = (bound[fast] + longest) * (1.0 + self._RADIUS_MARGIN) + 1e-300
        from scipy.spatial import cKDTree  # lazy: nodes start 0.6 s sooner
        found = cKDTree(self.start).query_ball_point(act[fast], radius, return_sorted=False)
        counts = np.fromiter(map(len, found), dtype=np.intp, count=len(found))
        jj = np.fromiter(itertools.chain.from_iterable(found), dtype=np.intp,
                         count=int(counts.sum()))
        kk = np.repeat(k_all[fast], counts)
        keep = (jj >= lo[kk]) & (jj <= hi[kk])
        return kk[keep], jj[keep]

    def signed_distance_m(self, act: np.ndarray, k: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Return the signed distance to each sample's nearest candidate (lowest on a tie)."""
        out = np.full(act.shape[0], np.nan)
        if k.size == 0:
            return out
        _, _, dist2 = self._measure(act, k, j)
        starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
        group = np.repeat(np.arange(starts.size), np.diff(np.r_[starts, k.size]))
        best = np.minimum.reduceat(dist2, starts)[group]
        # As argmin: the first NaN if any, else the lowest segment of the smallest.
        is_best = (dist2 == best) | (np.isnan(best) & np.isnan(dist2))
        jb = np.minimum.reduceat(np.where(is_best, j, np.iinfo(np.intp).max), starts)
        kb = k[starts]
        tb, diffb, dist2b = self._measure(act, kb, jb)
        distb = np.sqrt(dist2b)

        tangent = self.dir[jb].copy()
        at_vertex = (tb <= 0.0) | (tb >= 1.0)
        vertex = np.where(tb >= 1.0, jb + 1, jb)
        vt = self.vertex_tangent[vertex]
        use_vt = at_vertex & (np.hypot(vt[:, 0], vt[:, 1]) > 1e-12)  # not at a 180 deg fold
        tangent[use_vt] = vt[use_vt]
        cross = tangent[:, 0] * diffb[:, 1] - tangent[:, 1] * diffb[:, 0]   # > 0: left
        signed = np.where(cross > 0.0, -distb, distb)
        out[kb] = np.where(np.isfinite(distb), signed, np.nan)
        return out
