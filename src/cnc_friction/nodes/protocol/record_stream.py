"""
The slave's record streams: the slave's writer and the one reader.

``motion_state``, ``servo_samples`` and ``reversals``: the slave writes the blocks with a
``RecordSender``; on a node, a ``RecordStream`` rebuilds them into motions with a
``RecordAssembler``.

The supervisor, the monitor, the graph client and the test harness's MotionTap all read
the slave through it, so a record means the same everywhere.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np
from std_msgs.msg import Float64MultiArray, String

from . import messages, tables
from .. import LATCHED_READER_QOS, SLAVE, STREAM_QOS
from ...core.record_assembly import RecordAssembler


class RecordStream:
    """
    Subscribes ``node`` to the slave's three streams.

    ``on_state(state, completed)``: every motion state (a dict), after the assembler took it;
    completed is the MotionAssembly it completed, or None. ``on_block(completed)``: after
    every sample or reversal block, completed as above. ``wrap``: applied to every
    subscription callback (a node that may be destroyed under a shared executor guards
    them). ``logger``: where blocks that are no table of ours are reported (throttled);
    None: dropped silently (the record then stays incomplete and says so).
    """

    def __init__(self, node, on_state: Callable[[dict, object], None] | None = None,
                 on_block: Callable[[object], None] | None = None,
                 wrap: Callable = lambda callback: callback, logger=None):
        self.assembler = RecordAssembler()
        self._on_state_cb = on_state
        self._on_block_cb = on_block
        self._logger = logger
        node.create_subscription(String, f'{SLAVE}/motion_state', wrap(self._on_state),
                                 LATCHED_READER_QOS)
        node.create_subscription(Float64MultiArray, f'{SLAVE}/servo_samples',
                                 wrap(self._on_samples), STREAM_QOS)
        node.create_subscription(Float64MultiArray, f'{SLAVE}/reversals',
                                 wrap(self._on_reversals), STREAM_QOS)

    @property
    def current(self):
        """Return the motion being assembled (None between motions)."""
        return self.assembler.current

    def _on_state(self, msg: String) -> None:
        try:
            state = messages.read_json(msg)
        except ValueError:
            return
        completed = self.assembler.add_state(state)
        if self._on_state_cb is not None:
            self._on_state_cb(state, completed)

    def _on_samples(self, msg: Float64MultiArray) -> None:
        self._table(msg, 'sample', tables.read_samples_block, self.assembler.add_samples)

    def _on_reversals(self, msg: Float64MultiArray) -> None:
        self._table(msg, 'reversal', tables.read_reversals_block,
                    self.assembler.add_reversals)

    def _table(self, msg, kind: str, read, add) -> None:
        try:
            rows = read(msg)
        except ValueError as exc:
            if self._logger is not None:
                self._logger.warn(f'ignored a {kind} block: {exc}', throttle_duration_sec=5.0)
            return
        completed = add(rows, tables.block_motion_id(msg))
        if self._on_block_cb is not None:
            self._on_block_cb(completed)


class RecordSender:
    """
    Publishes the servo record of ``node`` (the slave) on ~/servo_samples and ~/reversals.

    Blocks of sample rows (``ServoController.rows``) and one row per detected reversal,
    labelled with the motion they belong to.
    """

    def __init__(self, node):
        self._pub_samples = node.create_publisher(Float64MultiArray, '~/servo_samples',
                                                  STREAM_QOS)
        self._pub_reversals = node.create_publisher(Float64MultiArray, '~/reversals',
                                                    STREAM_QOS)
        self.rows_sent = 0
        self.reversal_count = 0

    def start(self) -> None:
        """Start the record of a new motion."""
        self.rows_sent = 0
        self.reversal_count = 0

    def reader_counts(self) -> dict:
        return {'servo_samples_readers': self._pub_samples.get_subscription_count(),
                'reversals_readers': self._pub_reversals.get_subscription_count()}

    def send_reversals(self, servo, k: int, motion_id: str) -> None:
        """Send the reversals the servo detected at its sample ``k``."""
        for i, comp in enumerate(servo.comp):
            rev = comp.last_reversal
            if rev is not None and rev[0] == k:
                # rev = (index, new direction, reverse acceleration, amplitude, duration)
                row = np.array([[k, i, rev[1], rev[2], rev[3], rev[4]]], dtype=float)
                self._pub_reversals.publish(tables.reversals_block(row, motion_id))
                self.reversal_count += 1

    def send_samples(self, servo, stop: int, block_size: int, motion_id: str) -> None:
        """Send the rows not sent yet up to ``stop``, in blocks of ``block_size``."""
        while self.rows_sent < stop:
            end = min(stop, self.rows_sent + block_size)
            self._pub_samples.publish(tables.samples_block(servo.rows(self.rows_sent, end),
                                                           motion_id))
            self.rows_sent = end
