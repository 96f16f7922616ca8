"""
The learning supervisor's state: the latched ``~/state`` (JSON) and its ``/diagnostics`` entry.

``SupervisorFields`` is the state, typed: its fields in the order of the JSON on ``~/state``
(docs/architecture.md, "The supervisor's state"), ``to_dict`` its one serialiser and
``from_dict`` the way back. ``SupervisorState`` holds it for the node: every part (motions,
learning, kept functions, monitoring) writes the fields through ``publish``/``update`` by
name and reads them by key.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields as dataclass_fields
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import String

from .. import DIAGNOSTICS_QOS, LATCHED_QOS
from ..protocol import messages
from ..protocol.diagnostics import diagnostic_array, learning_status, status_label
from ..protocol.messages import IDLE
from ...core.record import AXES


class _Absent:
    """A field not written yet: not in the JSON until it is."""

    def __repr__(self) -> str:
        return 'ABSENT'


ABSENT: Any = _Absent()


@dataclass
class SupervisorFields:
    """
    The fields of ``~/state``, in the JSON's order, each with its value before anything happened.

    The last five (``LATE``) are absent until first written (the kept functions' Tm anchors
    at start-up, then by a motion or a learning) and then follow the others in the order
    they were first written, as they always have on the wire. Write through ``update`` so
    that order is kept.
    """

    state: str = IDLE
    task: str = ''                       # test, evaluate, learning, motion
    test: str = ''                       # the motion's label
    motion_id: str = ''
    program: str = ''
    reason: str = ''
    slave_seen: bool = False
    peers_ready: dict = field(default_factory=dict)
    # The learning (core LearningProgress.to_dict gives stage ... notes, reset_trials).
    stage: str = ''
    learning_id: str = ''
    learning_kind: str = ''
    learning_mode: str = ''
    learner: str = ''
    reverse_acceleration_m_s2: float | None = None
    trial_count: int = 0
    expected_trials: int | None = None
    fraction_done: float | None = None
    best_J_um: dict = field(default_factory=dict)
    machine_time_s: float = 0.0
    resumed_trials: int = 0
    notes: list = field(default_factory=list)
    # Online monitoring and J_r.
    learning_necessary: bool = False
    last_J_um: dict = field(default_factory=lambda: dict.fromkeys(AXES))
    monitoring: dict = field(default_factory=dict)
    monitoring_reasons: list = field(default_factory=list)
    J_r_um: float | None = None
    # The kept functions and the slave's mode.
    functions_file: str = ''
    functions_mode: str | None = None
    functions_learned_at: str | None = None
    learned: dict | None = None
    functions_refused: str = ''
    compensation_mode: str | None = None
    # LATE: absent until first written.
    monitoring_time_anchors: dict | None = ABSENT
    samples_done: int | None = ABSENT
    samples_total: int | None = ABSENT
    indicators: dict | None = ABSENT
    reset_trials: int = ABSENT

    def __post_init__(self) -> None:
        # LATE fields in the order they were first written (the JSON's order for them).
        self._written = [name for name in LATE if getattr(self, name) is not ABSENT]

    @classmethod
    def initial(cls, required_J_m: float) -> 'SupervisorFields':
        """Return the state before anything happened, with J_r = ``required_J_m``."""
        return cls(J_r_um=required_J_m * 1e6)

    def update(self, **values) -> None:
        """Change fields by name (KeyError for a name the state does not have)."""
        for name, value in values.items():
            if name not in NAMES:
                raise KeyError(f'the supervisor state has no field {name!r}')
            if name in LATE and value is not ABSENT and name not in self._written:
                self._written.append(name)
            setattr(self, name, value)

    def to_dict(self) -> dict:
        """Return the JSON object of ``~/state`` (the values themselves, not copies)."""
        out = {name: getattr(self, name) for name in NAMES if name not in LATE}
        written = self._written + [n for n in LATE if n not in self._written]
        out.update((n, getattr(self, n)) for n in written if getattr(self, n) is not ABSENT)
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> 'SupervisorFields':
        """Return the state of a ``to_dict`` object (missing fields: their initial values)."""
        unknown = [k for k in d if k not in NAMES]
        if unknown:
            raise ValueError(f'not fields of the supervisor state: {unknown}')
        out = cls()
        out.update(**d)
        return out


NAMES = tuple(f.name for f in dataclass_fields(SupervisorFields))
LATE = ('monitoring_time_anchors', 'samples_done', 'samples_total', 'indicators', 'reset_trials')


class SupervisorState:
    """The supervisor's ``SupervisorFields``, their publisher and its ``/diagnostics`` entry."""

    def __init__(self, node, required_J_m: float):
        self._node = node
        self.fields = SupervisorFields.initial(required_J_m)
        self._label = status_label(node.get_namespace())
        self._pub_state = node.create_publisher(String, '~/state', LATCHED_QOS)
        self._pub_diag = node.create_publisher(DiagnosticArray, '/diagnostics',
                                               DIAGNOSTICS_QOS)

    def __getitem__(self, key: str):
        value = getattr(self.fields, key) if key in NAMES else ABSENT
        if value is ABSENT:
            raise KeyError(key)
        return value

    def update(self, **fields) -> None:
        """Change fields without publishing (the next publish carries them)."""
        self.fields.update(**fields)

    def publish(self, **fields) -> None:
        self.fields.update(**fields)
        self._pub_state.publish(messages.json_message(self.fields.to_dict()))

    def publish_diagnostics(self) -> None:
        node = self._node
        status = learning_status(f'{self._label}: learning', node.get_fully_qualified_name(),
                                 self.fields.to_dict())
        self._pub_diag.publish(diagnostic_array([status], node.get_clock().now().to_msg()))
