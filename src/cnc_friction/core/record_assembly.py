"""
A motion's ServoRecord rebuilt from the slave's streams, whatever order they arrive in.

The streams' contents: motion states as dicts, blocks of sample rows and reversal rows as
arrays. No message types: the node side (nodes/record_stream.py) decodes the messages and
hands the contents here.
"""
from __future__ import annotations

import numpy as np

from .record import AXES, AXIS_COLUMNS, Reversal, ServoRecord
from .states import EXECUTING, FINAL_STATES

# The columns of a sample row: k, then every axis' record columns.
SAMPLE_COLUMNS = ('k',) + tuple(f'{a}.{c}' for a in AXES for c in AXIS_COLUMNS)


class MotionAssembly:
    """The servo record of one motion as its blocks arrive (rows indexed by k)."""

    def __init__(self, motion_id: str, name: str, info: dict, total: int,
                 sample_period_s: float, mode: str = ''):
        self.motion_id = motion_id
        self.name = name
        self.mode = mode                        # the compensation mode the slave ran it in
        self.info = dict(info)
        self.sample_period_s = float(sample_period_s)
        self.total = int(total)                 # samples expected (final: samples done)
        self.data = np.full((self.total, len(SAMPLE_COLUMNS) - 1), np.nan)
        self.filled = np.zeros(self.total, dtype=bool)
        self.count = 0
        self.prefix = 0                         # rows 0..prefix-1 all present
        self.reversal_rows: dict[tuple[int, int], np.ndarray] = {}
        self.final: dict | None = None          # the SUCCEEDED / ABORTED state

    def _grow(self, total: int) -> None:
        if total > self.data.shape[0]:
            extra = total - self.data.shape[0]
            self.data = np.vstack([self.data, np.full((extra, self.data.shape[1]), np.nan)])
            self.filled = np.concatenate([self.filled, np.zeros(extra, dtype=bool)])
        self.total = total

    def accepts(self, rows: np.ndarray) -> np.ndarray:
        k = rows[:, 0].astype(np.int64)
        ok = (k >= 0) & (k < self.total)
        ok[ok] = ~self.filled[k[ok]]
        return ok

    def add_rows(self, rows: np.ndarray) -> None:
        k = rows[:, 0].astype(np.int64)
        self.data[k] = rows[:, 1:]
        self.filled[k] = True
        self.count = int(self.filled[:self.total].sum())
        while self.prefix < self.total and self.filled[self.prefix]:
            self.prefix += 1

    def accepts_reversal(self, row: np.ndarray) -> bool:
        key = (int(row[0]), int(row[1]))
        return 0 <= key[0] < self.total and key not in self.reversal_rows

    def add_reversal(self, row: np.ndarray) -> None:
        self.reversal_rows[(int(row[0]), int(row[1]))] = np.array(row, dtype=float)

    @property
    def complete(self) -> bool:
        if self.final is None:
            return False
        return (self.count == self.total
                and len(self.reversal_rows) >= int(self.final.get('reversals', 0)))

    def reversals(self) -> list[Reversal]:
        ts = self.sample_period_s
        out = [Reversal(AXES[int(r[1])], int(r[0]), int(r[0]) * ts, int(r[2]), float(r[3]))
               for r in self.reversal_rows.values()]
        return sorted(out, key=lambda r: (r.index, r.axis))

    def reversal_pulses(self) -> list[dict]:
        """Per reversal what the slave applied (amplitude, duration; units by mode)."""
        return [{'index': int(r[0]), 'axis': AXES[int(r[1])], 'direction': int(r[2]),
                 'reverse_acceleration_m_s2': float(r[3]), 'amplitude': float(r[4]),
                 'duration': float(r[5])}
                for r in sorted(self.reversal_rows.values(), key=lambda r: (r[0], r[1]))]

    def record(self, lo: int = 0, hi: int | None = None,
               reversals: list[Reversal] | None = None) -> ServoRecord:
        """Return samples lo..hi-1 as a ServoRecord (indices shifted to start at 0)."""
        hi = self.total if hi is None else hi
        ts = self.sample_period_s
        cols = {}
        j = 0
        for a in AXES:
            for c in AXIS_COLUMNS:
                cols[f'{a}.{c}'] = np.ascontiguousarray(self.data[lo:hi, j])
                j += 1
        if reversals is None:
            reversals = [r for r in self.reversals() if lo <= r.index < hi]
        if lo:
            reversals = [Reversal(r.axis, r.index - lo, (r.index - lo) * ts, r.direction,
                                  r.reverse_acceleration_m_s2) for r in reversals]
        return ServoRecord(ts, np.arange(hi - lo) * ts, cols, reversals)


class RecordAssembler:
    """
    Rebuilds the slave's ServoRecords from its sample, reversal and motion-state streams.

    The topics: ``~/servo_samples``, ``~/reversals`` and ``~/motion_state``.

    Motions run one after another, and the slave publishes a motion's blocks after its
    EXECUTING state and before its final state; a block that does not fit the open motion
    is kept for the next one, so messages of different topics may arrive in any order.
    Blocks that name their motion (``motion_id``) go to that motion only: those of a motion
    cut short (a slave killed before its final state) never fill the next one's rows.
    ``add_*`` return the assembly when it became complete.
    """

    MAX_PENDING = 10000

    def __init__(self):
        self.current: MotionAssembly | None = None
        self.completed: MotionAssembly | None = None
        # (motion id or "", rows) kept until their motion opens
        self._pending_rows: list[tuple[str, np.ndarray]] = []
        self._pending_reversals: list[tuple[str, np.ndarray]] = []

    def _start(self, state: dict, total: int) -> None:
        info = state.get('program_info') or {}
        self.current = MotionAssembly(str(state.get('motion_id')),
                                      str(state.get('program', info.get('name', ''))), info,
                                      total, float(state.get('sample_period_s', 1e-3)),
                                      str(state.get('motion_mode') or ''))
        self._adopt_pending()

    def _adopt_pending(self) -> None:
        rows, self._pending_rows = self._pending_rows, []
        revs, self._pending_reversals = self._pending_reversals, []
        for motion_id, r in rows:
            self._add_rows(r, motion_id)
        for motion_id, r in revs:
            self._add_reversal(r, motion_id)

    def _finished(self, motion_id: str) -> bool:
        """Rows named for the motion completed last: late repeats, for nobody."""
        return self.completed is not None and motion_id == self.completed.motion_id

    def _for_current(self, motion_id: str) -> MotionAssembly | None:
        """Return the open motion, if rows of ``motion_id`` ("": unnamed) may belong to it."""
        cur = self.current
        if cur is not None and (not motion_id or motion_id == cur.motion_id):
            return cur
        return None

    def add_state(self, state: dict) -> MotionAssembly | None:
        kind = state.get('state')
        motion_id = str(state.get('motion_id'))
        same = self.current is not None and self.current.motion_id == motion_id
        if kind == EXECUTING:
            if not same and not (self.completed is not None
                                 and self.completed.motion_id == motion_id):
                self._start(state, int(state.get('samples_total', 0)))
            return None
        if kind not in FINAL_STATES:
            return None
        done = int(state.get('samples_done', 0))
        if not same:
            if done == 0 or (self.completed is not None
                             and self.completed.motion_id == motion_id):
                return None   # refused before it started, or already complete
            self._start(state, done)
        cur = self.current
        if done < cur.total:
            # Aborted early: the record ends at the last sample done.
            cur.total = done
            cur.count = int(cur.filled[:done].sum())
            cur.prefix = min(cur.prefix, done)
        elif done > cur.total:
            # A controlled stop ran past the program's end: rows beyond the expected count
            # were kept aside until now.
            cur._grow(done)
            self._adopt_pending()
        cur.final = dict(state)
        return self._check_complete()

    def _add_rows(self, rows: np.ndarray, motion_id: str = '') -> None:
        cur = self._for_current(motion_id)
        if cur is None:
            if not self._finished(motion_id):
                self._pending_rows.append((motion_id, rows))
                del self._pending_rows[:-self.MAX_PENDING]
            return
        ok = cur.accepts(rows)
        if ok.any():
            cur.add_rows(rows[ok])
        if not ok.all():
            self._pending_rows.append((motion_id, rows[~ok]))
            del self._pending_rows[:-self.MAX_PENDING]

    def _add_reversal(self, row: np.ndarray, motion_id: str = '') -> None:
        cur = self._for_current(motion_id)
        if cur is not None and cur.accepts_reversal(row):
            cur.add_reversal(row)
        elif not self._finished(motion_id):
            self._pending_reversals.append((motion_id, row))
            del self._pending_reversals[:-self.MAX_PENDING]

    def add_samples(self, rows: np.ndarray, motion_id: str = '') -> MotionAssembly | None:
        """Rows of the servo record; ``motion_id``: the motion they belong to, if known."""
        self._add_rows(rows, motion_id)
        return self._check_complete()

    def add_reversals(self, rows: np.ndarray, motion_id: str = '') -> MotionAssembly | None:
        for row in rows:
            self._add_reversal(row, motion_id)
        return self._check_complete()

    def _check_complete(self) -> MotionAssembly | None:
        cur = self.current
        if cur is not None and cur.complete:
            self.completed, self.current = cur, None
            return cur
        return None
