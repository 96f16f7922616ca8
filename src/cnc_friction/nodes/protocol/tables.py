"""
Tables of numbers (std_msgs/Float64MultiArray): the servo record's sample blocks and reversals.

dim[0].label = what a row is (``samples`` or ``reversals``, ``/<motion id>`` for the rows of
one motion), dim[1].label = the comma-joined column names.
"""
from __future__ import annotations

import array
from collections.abc import Iterable

import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ...core.record_assembly import SAMPLE_COLUMNS

SAMPLE_ROW_LABEL = 'samples'
REVERSAL_ROW_LABEL = 'reversals'
# amplitude and duration of what the slave applied, in the mode's units: m/s and s for the
# velocity pulse, m and s for the position pulse, A of swing and m of build-up for the
# feed-forward.
REVERSAL_COLUMNS = ('k', 'axis_index', 'direction', 'reverse_acceleration_m_s2', 'amplitude',
                    'duration')


def table_message(rows: np.ndarray, row_label: str, columns: Iterable[str],
                  motion_id: str = '') -> Float64MultiArray:
    """
    Return a 2-D table: dim[0] = rows, dim[1] = the column names.

    The rows are labelled ``row_label``, or ``row_label/motion_id`` for the rows of one motion.
    """
    columns = tuple(columns)
    rows = np.ascontiguousarray(rows, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] != len(columns):
        raise ValueError(f'table of shape {rows.shape} for {len(columns)} columns')
    n, m = rows.shape
    msg = Float64MultiArray()
    label = f'{row_label}/{motion_id}' if motion_id else row_label
    msg.layout.dim = [MultiArrayDimension(label=label, size=n, stride=n * m),
                      MultiArrayDimension(label=','.join(columns), size=m, stride=m)]
    msg.layout.data_offset = 0
    data = array.array('d')
    data.frombytes(rows.tobytes())
    msg.data = data
    return msg


def read_table(msg: Float64MultiArray, row_label: str, columns: Iterable[str]) -> np.ndarray:
    """Rows with ``columns`` in that order, found by name; ValueError if something is off."""
    columns = tuple(columns)
    dims = msg.layout.dim
    if len(dims) != 2 or dims[0].label.partition('/')[0] != row_label:
        raise ValueError(f'expected a 2-D table of {row_label}')
    names = dims[1].label.split(',')
    n, m = int(dims[0].size), int(dims[1].size)
    if len(names) != m:
        raise ValueError('column labels do not match the column count')
    missing = [c for c in columns if c not in names]
    if missing:
        raise ValueError(f'table lacks columns {missing}')
    data = np.frombuffer(msg.data, dtype=np.float64) if len(msg.data) else np.zeros(0)
    offset = int(msg.layout.data_offset)
    if data.size < offset + n * m:
        raise ValueError('table data shorter than its layout')
    table = data[offset:offset + n * m].reshape(n, m)
    index = [names.index(c) for c in columns]
    return table[:, index] if index != list(range(m)) else table.copy()


def block_motion_id(msg: Float64MultiArray) -> str:
    """Return the motion a table's rows belong to ("" when the table does not say)."""
    return msg.layout.dim[0].label.partition('/')[2] if msg.layout.dim else ''


def samples_block(rows: np.ndarray, motion_id: str = '') -> Float64MultiArray:
    return table_message(rows, SAMPLE_ROW_LABEL, SAMPLE_COLUMNS, motion_id)


def read_samples_block(msg: Float64MultiArray) -> np.ndarray:
    return read_table(msg, SAMPLE_ROW_LABEL, SAMPLE_COLUMNS)


def reversals_block(rows: np.ndarray, motion_id: str = '') -> Float64MultiArray:
    return table_message(rows, REVERSAL_ROW_LABEL, REVERSAL_COLUMNS, motion_id)


def read_reversals_block(msg: Float64MultiArray) -> np.ndarray:
    return read_table(msg, REVERSAL_ROW_LABEL, REVERSAL_COLUMNS)
