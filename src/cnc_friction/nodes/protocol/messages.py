"""
Lock-step messages, JSON states and the plant's reset answers: core values to ROS messages.

Layouts (SI units; architecture in docs/architecture.md):

* feedback ``joint_states`` (sensor_msgs/JointState): names ["x", "y"], position = grating
  scale (m), velocity = motor encoder as table velocity (m/s), header.stamp = simulated time
  of the sample;
* command ``current_command`` (sensor_msgs/JointState): names ["x", "y"], effort = current
  (A), header.stamp = the stamp of the feedback sample it answers;
* states and indicators (std_msgs/String): a JSON object; NaN is written as null.

The other layouts have a module each: programs.py (JointTrajectory), tables.py (servo
samples and reversals), diagnostics.py (/diagnostics), cdr.py (the serialized forms of
feedback, commands, /clock and programs), stamps.py (stamps and joint names).
"""
from __future__ import annotations

import array
import json
import math

from sensor_msgs.msg import JointState
from std_msgs.msg import String

# reliability/reliability.py sends programs through this module.
from .programs import program_info, program_to_trajectory  # noqa: F401
from .stamps import JOINT_NAMES, ns_to_time, time_to_ns
from ...core import strict_json
# Motion states of the slave and the supervisor (the ROS 2 "long task without actions"
# pattern: a Trigger starts, a latched state reports), in the states' fields.
from ...core.states import (ABORTED, CANCELED, EXECUTING, FINAL_STATES, IDLE,  # noqa: F401
                            LEARNING_FINAL_STATES, SUCCEEDED)


# ------------------------------------------------------------------ feedback and commands

def _axis_order(names) -> tuple[int, int] | None:
    """Return the indices of x and y in ``names``; None when they are not exactly x and y."""
    if len(names) != 2:
        return None
    if names[0] == 'x' and names[1] == 'y':
        return 0, 1
    if names[0] == 'y' and names[1] == 'x':
        return 1, 0
    return None


def _stamped(stamp_ns: int, msg: JointState | None) -> JointState:
    """Return ``msg`` (a new JointState of the two axes if None) stamped ``stamp_ns``."""
    if msg is None:
        msg = JointState()
        msg.name = JOINT_NAMES
    msg.header.stamp = ns_to_time(stamp_ns)
    return msg


def joint_state_sample(stamp_ns: int, px: float, vx: float, py: float, vy: float,
                       msg: JointState | None = None) -> JointState:
    """Feedback sample; pass ``msg`` to refill one message object (saves time in lock step)."""
    msg = _stamped(stamp_ns, msg)
    msg.position = array.array('d', (px, py))
    msg.velocity = array.array('d', (vx, vy))
    return msg


def read_joint_state_sample(msg: JointState) -> tuple[int, tuple[float, float, float, float]]:
    """(stamp ns, (x position, x velocity, y position, y velocity)); ValueError if malformed."""
    order = _axis_order(msg.name)
    if order is None:
        raise ValueError(f'joint_states names must be x and y, got {list(msg.name)}')
    if len(msg.position) != 2 or len(msg.velocity) != 2:
        raise ValueError('joint_states needs 2 positions and 2 velocities')
    ix, iy = order
    p, v = msg.position, msg.velocity
    return time_to_ns(msg.header.stamp), (p[ix], v[ix], p[iy], v[iy])


def current_command(stamp_ns: int, ix: float, iy: float,
                    msg: JointState | None = None) -> JointState:
    msg = _stamped(stamp_ns, msg)
    msg.effort = array.array('d', (ix, iy))
    return msg


def read_current_command(msg: JointState) -> tuple[int, tuple[float, float]]:
    """(stamp ns, (x current A, y current A)); ValueError if malformed."""
    order = _axis_order(msg.name)
    if order is None or len(msg.effort) != 2:
        raise ValueError('current_command needs names x, y and 2 efforts')
    e = msg.effort
    return time_to_ns(msg.header.stamp), finite_currents(e[order[0]], e[order[1]])


def finite_currents(ix: float, iy: float) -> tuple[float, float]:
    # A non-finite current is no command an amplifier can apply: refused, not clamped.
    if not (math.isfinite(ix) and math.isfinite(iy)):
        raise ValueError(f'non-finite current command ({ix}, {iy}) A')
    return ix, iy


def reset_answer(stamp_ns: int, clock_mode: str, position_m, feedback) -> str:
    """Return the message of the plant's ~/reset (Trigger) answer: a JSON object."""
    return to_json({'stamp_ns': int(stamp_ns), 'clock_mode': clock_mode,
                    'position_m': [float(v) for v in position_m],
                    'feedback': [float(v) for v in feedback]})


_RUNNING_REFUSAL = 'reset refused: {slave} is executing {motion_id}; stop it first (an empty ' \
                   'trajectory, or ~/emergency_stop)'


def reset_refusal_running(slave: str, motion_id: str) -> str:
    """Return the plant's ~/reset refusal message while the slave reports a motion running."""
    return _RUNNING_REFUSAL.format(slave=slave, motion_id=motion_id)


def running_in_reset_refusal(slave: str, message: str) -> str | None:
    """Return the motion id a ~/reset refusal says runs on ``slave``; None for another refusal."""
    head, tail = _RUNNING_REFUSAL.format(slave=slave, motion_id='\0').split('\0')
    if message.startswith(head) and message.endswith(tail) and len(message) > len(head + tail):
        return message[len(head):len(message) - len(tail)]
    return None


def start_stamp_after_reset(answer: str) -> int:
    """
    Return the stamp a program should start at after a reset.

    The reset sample's in lock step (so the motion repeats the core runner), 0 = the next
    sample in real time, where the plant moves on while the program travels.
    """
    obj = read_json(answer)
    return int(obj['stamp_ns']) if obj.get('clock_mode', 'lock_step') == 'lock_step' else 0


# ---------------------------------------------------------------------------------- JSON

def to_json(obj) -> str:
    """Strict JSON, compact (core.strict_json)."""
    return strict_json.dumps(obj, separators=(',', ':'))


def json_message(obj) -> String:
    return String(data=to_json(obj))


def read_json(msg_or_text) -> dict:
    text = msg_or_text.data if isinstance(msg_or_text, String) else msg_or_text
    obj = json.loads(text)
    if not isinstance(obj, dict):
        raise ValueError('expected a JSON object')
    return obj
