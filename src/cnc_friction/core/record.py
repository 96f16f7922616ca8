"""
The servo record: what one motion leaves behind, sample by sample.

The same structure comes out of the core runner and out of the node graph (the slave
controller streams these columns in blocks), so indicators are computed from one type.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

AXES = ('x', 'y')

# Columns recorded per axis and sample, SI units; the name carries the unit.
AXIS_COLUMNS = (
    'position_command_m',      # interpolated position command (without position pulse)
    'velocity_command_m_s',    # velocity feedforward of the program
    'acceleration_command_m_s2',
    'position_feedback_m',     # grating scale on the table
    'velocity_feedback_m_s',   # motor encoder, as table-side linear velocity
    'velocity_pulse_m_s',      # trapezoidal pulse added to the velocity command
    'position_pulse_m',        # rectangular pulse added to the position command
    'current_command_A',       # current command sent to the amplifier
    'current_feedforward_A',   # the friction current feed-forward inside it (feed-forward modes)
)


@dataclass(frozen=True)
class Reversal:
    """One axis reversal detected from the position command."""

    axis: str             # "x" or "y"
    index: int            # sample index at which the reversal was detected
    time_s: float
    direction: int        # +1 or -1: the new direction of motion
    reverse_acceleration_m_s2: float  # estimated from the position command


@dataclass
class ServoRecord:
    """Samples k = 0..N-1 at t = k * Ts, feedback measured at t, command applied over [t, t+Ts)."""

    sample_period_s: float
    time_s: np.ndarray
    columns: dict = field(default_factory=dict)   # "<axis>.<column>" -> np.ndarray (N,)
    reversals: list = field(default_factory=list)  # list[Reversal], in time order

    def __len__(self) -> int:
        return int(self.time_s.shape[0])

    def get(self, axis: str, column: str) -> np.ndarray:
        return self.columns[f'{axis}.{column}']

    def tracking_error_m(self, axis: str) -> np.ndarray:
        """Position command minus grating-scale feedback (the paper's tracking error)."""
        return self.get(axis, 'position_command_m') - self.get(axis, 'position_feedback_m')

    def reversals_of(self, axis: str) -> list:
        return [r for r in self.reversals if r.axis == axis]

    @classmethod
    def empty(cls, n: int, sample_period_s: float) -> 'ServoRecord':
        cols = {f'{a}.{c}': np.zeros(n) for a in AXES for c in AXIS_COLUMNS}
        return cls(sample_period_s, np.arange(n) * sample_period_s, cols, [])
