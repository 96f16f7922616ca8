"""
The learning supervisor's state: the latched ``~/state`` (JSON) and its ``/diagnostics`` entry.

One object holds the fields, so every part of the node (motions, learning, kept functions,
monitoring) writes the same state through ``publish`` and reads it by key.
"""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import String

from .. import DIAGNOSTICS_QOS, LATCHED_QOS
from ..protocol import messages
from ..protocol.diagnostics import diagnostic_array, learning_status, status_label
from ..protocol.messages import IDLE
from ...core.record import AXES


def initial_state(required_J_m: float) -> dict:
    """Return the state's fields before anything happened (docs/architecture.md)."""
    return {'state': IDLE, 'task': '', 'test': '', 'motion_id': '', 'program': '',
            'reason': '', 'slave_seen': False, 'peers_ready': {}, 'stage': '',
            'learning_id': '', 'learning_kind': '', 'learning_mode': '',
            'learner': '', 'reverse_acceleration_m_s2': None, 'trial_count': 0,
            'expected_trials': None, 'fraction_done': None, 'best_J_um': {},
            'machine_time_s': 0.0, 'resumed_trials': 0, 'notes': [],
            'learning_necessary': False, 'last_J_um': dict.fromkeys(AXES),
            'monitoring': {}, 'monitoring_reasons': [],
            'J_r_um': required_J_m * 1e6,
            'functions_file': '', 'functions_mode': None,
            'functions_learned_at': None, 'learned': None,
            'functions_refused': '', 'compensation_mode': None}


class SupervisorState:
    """The fields of ``~/state``, their publisher and the node's ``/diagnostics`` entry."""

    def __init__(self, node, required_J_m: float):
        self._node = node
        self._fields = initial_state(required_J_m)
        self._label = status_label(node.get_namespace())
        self._pub_state = node.create_publisher(String, '~/state', LATCHED_QOS)
        self._pub_diag = node.create_publisher(DiagnosticArray, '/diagnostics',
                                               DIAGNOSTICS_QOS)

    def __getitem__(self, key: str):
        return self._fields[key]

    def update(self, **fields) -> None:
        """Change fields without publishing (the next publish carries them)."""
        self._fields.update(fields)

    def publish(self, **fields) -> None:
        self._fields.update(fields)
        self._pub_state.publish(messages.json_message(self._fields))

    def publish_diagnostics(self) -> None:
        node = self._node
        status = learning_status(f'{self._label}: learning', node.get_fully_qualified_name(),
                                 self._fields)
        self._pub_diag.publish(diagnostic_array([status], node.get_clock().now().to_msg()))
