"""
A learning's progress, one shape for every hop from the learner to the one who watches it.

The learner makes it (``Learner.progress``); a driver may put its own stage and the session's
count of trials begun from rest on it (``dataclasses.replace``). The learning supervisor
publishes ``to_dict`` as fields of its ``~/state``; a client reads them back with
``from_dict``; the CLI and the experiments print it. Paper's units inside (m, s, channels),
the state's on the wire (um, channel keys, null for what is not known).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
import math

from .types import Channel, channel_key, parse_channel_key

# The fields of to_dict, in its order (reset_trials only when told).
KEYS = ('stage', 'reverse_acceleration_m_s2', 'trial_count', 'expected_trials', 'fraction_done',
        'best_J_um', 'machine_time_s', 'reset_trials', 'notes')


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _nan_if_none(value) -> float:
    return math.nan if value is None else value


@dataclass(frozen=True)
class LearningProgress:
    stage: str = ''                     # one of STAGES, or "finished" / "failed"; a driver's own
    reverse_acceleration_m_s2: float = math.nan   # of the trial asked for (nan when none)
    trial_count: int = 0                # trials told so far, retries included
    machine_time_s: float = 0.0
    best_J_m: Mapping[Channel, float] = field(default_factory=dict)  # best at this
    #                                     acceleration (J_D in duration learning)
    fraction_done: float = math.nan     # estimate in [0, 1] (nan: not known)
    notes: tuple[str, ...] = ()
    expected_trials: int | None = None  # the learner's running estimate of the whole run
    reset_trials: int | None = None     # trials begun from a machine at rest (None: not told)

    def to_dict(self) -> dict:
        """Return the fields as the supervisor's state has them (JSON; in KEYS' order)."""
        out = {'stage': self.stage,
               'reverse_acceleration_m_s2': _finite_or_none(self.reverse_acceleration_m_s2),
               'trial_count': self.trial_count, 'expected_trials': self.expected_trials,
               'fraction_done': _finite_or_none(self.fraction_done),
               'best_J_um': {channel_key(ch): None if v is None or not math.isfinite(v)
                             else v * 1e6 for ch, v in self.best_J_m.items()},
               'machine_time_s': self.machine_time_s}
        if self.reset_trials is not None:
            out['reset_trials'] = self.reset_trials
        out['notes'] = list(self.notes)
        return out

    @classmethod
    def from_dict(cls, d: Mapping) -> 'LearningProgress':
        """
        Return the progress of a ``to_dict`` object, e.g. the supervisor's whole state.

        Other keys are not read; a missing one gives the field's value before any learning.
        """
        return cls(stage=d.get('stage', ''),
                   reverse_acceleration_m_s2=_nan_if_none(d.get('reverse_acceleration_m_s2')),
                   trial_count=d.get('trial_count', 0),
                   machine_time_s=d.get('machine_time_s', 0.0),
                   best_J_m={parse_channel_key(k): math.nan if v is None else v * 1e-6
                             for k, v in (d.get('best_J_um') or {}).items()},
                   fraction_done=_nan_if_none(d.get('fraction_done')),
                   notes=tuple(d.get('notes') or ()),
                   expected_trials=d.get('expected_trials'),
                   reset_trials=d.get('reset_trials'))
