"""
Conversions between core objects and ROS messages: the only module that knows the layouts.

Layouts (SI units; architecture in docs/architecture.md):

* feedback ``joint_states`` (sensor_msgs/JointState): names ["x", "y"], position = grating
  scale (m), velocity = motor encoder as table velocity (m/s), header.stamp = simulated time
  of the sample;
* command ``current_command`` (sensor_msgs/JointState): names ["x", "y"], effort = current
  (A), header.stamp = the stamp of the feedback sample it answers;
* program (trajectory_msgs/JointTrajectory): joint_names a permutation of ["x", "y"], one
  point per servo sample or sparse points (resampled by the core), header.stamp = stamp of
  the feedback sample to start at (0 = the next unanswered sample), header.frame_id = a JSON
  object describing the program (name, motion_id, circle centre and radius, ...);
* servo samples / reversals (std_msgs/Float64MultiArray): a table, dim[0].label = what a row
  is, dim[1].label = the comma-joined column names;
* states and indicators (std_msgs/String): a JSON object; NaN is written as null.

Feedback, commands, /clock and programs also have serialized forms (``*_cdr``): the plant,
the slave and the graph client publish and take the CDR bytes of these same messages
(rclpy's message objects cost more than a servo step); other readers see the usual types.
"""
from __future__ import annotations

import array
from collections.abc import Iterable, Mapping
import json
import math
import struct
from typing import Any, NamedTuple

from builtin_interfaces.msg import Duration, Time
import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

# Diagnostics live in diagnostics.py; their names stay reachable here for the nodes.
from .diagnostics import (axis_status, diagnostic_array, DIAGNOSTIC_KEYS,  # noqa: F401
                          diagnostic_value, LEVELS, node_status, read_axis_status)
from ..core import strict_json
from ..core import trajectory as core_trajectory
from ..core import validation as core_validation
from ..core.record import AXES
from ..core.record_assembly import MotionAssembly, RecordAssembler, SAMPLE_COLUMNS  # noqa: F401
# Motion states of the slave and the supervisor (the ROS 2 "long task without actions"
# pattern: a Trigger starts, a latched state reports), in the states' fields.
from ..core.states import (ABORTED, CANCELED, EXECUTING, FINAL_STATES,  # noqa: F401
                           IDLE, LEARNING_FINAL_STATES, SUCCEEDED)

JOINT_NAMES = list(AXES)
NS_PER_S = 1_000_000_000


# ------------------------------------------------------------------------------ time stamps

def seconds_to_ns(seconds: float) -> int:
    return int(round(seconds * NS_PER_S))


def ns_to_time(ns: int) -> Time:
    return Time(sec=int(ns // NS_PER_S), nanosec=int(ns % NS_PER_S))


def time_to_ns(stamp) -> int:
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_duration(ns: int) -> Duration:
    return Duration(sec=int(ns // NS_PER_S), nanosec=int(ns % NS_PER_S))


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


def joint_state_sample(stamp_ns: int, px: float, vx: float, py: float, vy: float,
                       msg: JointState | None = None) -> JointState:
    """Feedback sample; pass ``msg`` to refill one message object (saves time in lock step)."""
    if msg is None:
        msg = JointState()
        msg.name = JOINT_NAMES
    msg.header.stamp = ns_to_time(stamp_ns)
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
    if msg is None:
        msg = JointState()
        msg.name = JOINT_NAMES
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.effort = array.array('d', (ix, iy))
    return msg


def read_current_command(msg: JointState) -> tuple[int, tuple[float, float]]:
    """(stamp ns, (x current A, y current A)); ValueError if malformed."""
    order = _axis_order(msg.name)
    if order is None or len(msg.effort) != 2:
        raise ValueError('current_command needs names x, y and 2 efforts')
    e = msg.effort
    return time_to_ns(msg.header.stamp), _finite_currents(e[order[0]], e[order[1]])


def _finite_currents(ix: float, iy: float) -> tuple[float, float]:
    # A non-finite current is no command an amplifier can apply: refused, not clamped.
    if not (math.isfinite(ix) and math.isfinite(iy)):
        raise ValueError(f'non-finite current command ({ix}, {iy}) A')
    return ix, iy


# Lock step in serialized form. Building and parsing message objects costs more than the
# servo step itself (rclpy runs each message's Python __init__ and converts field by field), so
# the plant and the slave publish and subscribe the CDR bytes (raw=True) of the standard
# messages: what any other reader sees is an ordinary JointState. The layouts below are the
# XCDR1 little-endian encoding (encapsulation 00 01 00 00) rmw_fastrtps writes, for our
# exact shape (empty frame_id, names [x, y], two values per used array); anything else
# takes rclpy's deserializer, so other writers still work.
_CDR_LE = b'\x00\x01\x00\x00'
# frame_id "" (length 1: the NUL, then padding), names [x, y].
_NAMES_CDR = struct.pack('<I4sII4sI4s', 1, b'', 2, 2, b'x', 2, b'y')
# Feedback: stamp, names, position [px, py], velocity [vx, vy] (padded to 8), effort [].
_FEEDBACK = struct.Struct('<4siI28sIddI4xddI')
_FEEDBACK_MIDDLE = _NAMES_CDR + struct.pack('<I', 2)          # after the stamp
_FEEDBACK_VEL = struct.pack('<I', 2)
# Command: stamp, names, position [], velocity [], effort [ix, iy].
_COMMAND = struct.Struct('<4siI28sIIIdd')
_COMMAND_MIDDLE = _NAMES_CDR + struct.pack('<III', 0, 0, 2)
_STAMP = struct.Struct('<iI')
_TWO_DOUBLES = struct.Struct('<dd')
_CLOCK = struct.Struct('<4siI')


def feedback_cdr(stamp_ns: int, px: float, vx: float, py: float, vy: float) -> bytes:
    """Return the serialized feedback sample (sensor_msgs/JointState, as joint_state_sample)."""
    sec, nsec = divmod(stamp_ns, NS_PER_S)
    return _FEEDBACK.pack(_CDR_LE, sec, nsec, _NAMES_CDR, 2, px, py, 2, vx, vy, 0)


def command_cdr(stamp_ns: int, ix: float, iy: float) -> bytes:
    """Return the serialized current command (sensor_msgs/JointState, as current_command)."""
    sec, nsec = divmod(stamp_ns, NS_PER_S)
    return _COMMAND.pack(_CDR_LE, sec, nsec, _NAMES_CDR, 0, 0, 2, ix, iy)


def clock_cdr(stamp_ns: int) -> bytes:
    """Return the serialized rosgraph_msgs/Clock of a stamp."""
    sec, nsec = divmod(stamp_ns, NS_PER_S)
    return _CLOCK.pack(_CDR_LE, sec, nsec)


def read_feedback_cdr(data: bytes) -> tuple[int, tuple[float, float, float, float]]:
    """read_joint_state_sample of serialized bytes; ValueError if malformed."""
    if (len(data) >= 88 and data.startswith(_CDR_LE) and data.startswith(_FEEDBACK_MIDDLE, 12)
            and data.startswith(_FEEDBACK_VEL, 60)):
        sec, nsec = _STAMP.unpack_from(data, 4)
        px, py = _TWO_DOUBLES.unpack_from(data, 44)
        vx, vy = _TWO_DOUBLES.unpack_from(data, 68)
        return sec * NS_PER_S + nsec, (px, vx, py, vy)
    return read_joint_state_sample(_deserialize(data))


def read_command_cdr(data: bytes) -> tuple[int, tuple[float, float]]:
    """read_current_command of serialized bytes; ValueError if malformed."""
    if len(data) >= 68 and data.startswith(_CDR_LE) and data.startswith(_COMMAND_MIDDLE, 12):
        sec, nsec = _STAMP.unpack_from(data, 4)
        return sec * NS_PER_S + nsec, _finite_currents(*_TWO_DOUBLES.unpack_from(data, 52))
    return read_current_command(_deserialize(data))


def _deserialize(data: bytes) -> JointState:
    try:
        return deserialize_message(data, JointState)
    except Exception as exc:   # rclpy raises its own error types for bad bytes
        raise ValueError(f'not a sensor_msgs/JointState: {exc}') from None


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


# ---------------------------------------------------------------------------- programs

_SKIP = object()   # marks metadata that does not travel (nested structures)


def _json_safe_value(value: Any):
    if isinstance(value, (bool, str)) or value is None:
        return value
    if isinstance(value, (int, float, np.integer, np.floating)):
        v = float(value) if isinstance(value, (float, np.floating)) else int(value)
        return v if not isinstance(v, float) or math.isfinite(v) else None
    if isinstance(value, (list, tuple, np.ndarray)):
        items = [_json_safe_value(v) for v in value]
        if all(v is not _SKIP and not isinstance(v, list) for v in items):
            return items
    return _SKIP


def program_info(program: core_trajectory.MotionProgram, motion_id: str | None = None) -> dict:
    """
    Return what travels with a program: its name, optional motion id and the flat metadata.

    The metadata: circle centre and radius, feed, axis, ...; nested entries are left out.
    """
    info: dict[str, Any] = {'name': program.name}
    if motion_id is not None:
        info['motion_id'] = str(motion_id)
    for key, value in program.metadata.items():
        v = _json_safe_value(value)
        if v is not _SKIP and key not in info:
            info[key] = v
    return info


def program_to_trajectory(program: core_trajectory.MotionProgram, info: Mapping | None = None,
                          start_stamp_ns: int = 0) -> JointTrajectory:
    """One point per servo sample with positions, velocities and accelerations."""
    msg = JointTrajectory()
    msg.header.stamp = ns_to_time(start_stamp_ns)
    msg.header.frame_id = json.dumps(dict(info if info is not None else program_info(program)),
                                     separators=(',', ':'))
    msg.joint_names = JOINT_NAMES
    pos, vel, acc = program.position_m, program.velocity_m_s, program.acceleration_m_s2
    t0 = float(program.time_s[0])
    points = []
    for k in range(len(program)):
        pt = JointTrajectoryPoint()
        pt.positions = array.array('d', pos[k].tobytes())
        pt.velocities = array.array('d', vel[k].tobytes())
        pt.accelerations = array.array('d', acc[k].tobytes())
        pt.time_from_start = ns_to_duration(seconds_to_ns(float(program.time_s[k]) - t0))
        points.append(pt)
    msg.points = points
    return msg


def read_program_info(msg) -> dict:
    """
    Return the JSON descriptor in header.frame_id; a plain string is taken as the name.

    ``msg``: a JointTrajectory or a :class:`TrajectoryContent`.
    """
    text = msg.frame_id if isinstance(msg, TrajectoryContent) else msg.header.frame_id
    info: dict[str, Any] = {}
    if text.startswith('{'):
        try:
            parsed = json.loads(text)
        except ValueError:
            parsed = None
        if isinstance(parsed, dict):
            info = parsed
    elif text:
        info = {'name': text}
    info.setdefault('name', 'program')
    return info


def read_trajectory_points(msg: JointTrajectory):
    """
    Read the points of a JointTrajectory, as core ``validation.validate_points`` takes them.

    Returns (joint names, times s, position rows, velocity rows or None, acceleration rows or
    None), rows in the message's joint order.
    """
    points = msg.points
    t = [pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9 for pt in points]
    pos = [pt.positions.tolist() for pt in points]
    vel = [pt.velocities.tolist() for pt in points]
    acc = [pt.accelerations.tolist() for pt in points]
    return (list(msg.joint_names), t, pos, vel if any(vel) else None,
            acc if any(acc) else None)


def trajectory_to_program(msg, sample_period_s: float
                          ) -> tuple[core_trajectory.MotionProgram, dict]:
    """
    (MotionProgram at the servo period, descriptor); ValueError with the reasons.

    ``msg``: a JointTrajectory or a :class:`TrajectoryContent` (read_trajectory_cdr). The
    points pass the core's ``validate_points`` (names, counts, NaN, times), then the
    columns are put in x, y order and ``trajectory.from_points`` resamples them.
    """
    info = read_program_info(msg)
    if isinstance(msg, TrajectoryContent):
        names, t, pos, vel, acc = msg.points()
    else:
        names, t, pos, vel, acc = read_trajectory_points(msg)
    reasons = core_validation.validate_points(names, t, pos, vel, acc)
    if reasons:
        raise ValueError('; '.join(reasons))
    order = [names.index(a) for a in AXES]
    pos = np.asarray(pos, dtype=float)[:, order]
    vel = None if vel is None else np.asarray(vel, dtype=float)[:, order]
    acc = None if acc is None else np.asarray(acc, dtype=float)[:, order]
    program = core_trajectory.from_points(np.asarray(t), pos, vel, acc,
                                          sample_period_s=sample_period_s,
                                          name=str(info.get('name', 'program')))
    return program, info


# A program of one point per servo sample is ~10^4 points: as message objects it costs more
# to build, serialize and take than the whole lock-step motion takes to run. The host writes
# its CDR bytes directly (program_to_trajectory_cdr) and the slave reads them back with numpy
# (read_trajectory_cdr); both are the standard JointTrajectory encoding (XCDR1, little
# endian), so other writers and readers are unaffected. A message the fast reader does not
# recognise (another encoding, points of different shapes) goes through rclpy's deserializer.

def _align(offset: int, n: int) -> int:
    return (offset + n - 1) & ~(n - 1)


def _cdr_string(buf: bytearray, text: str) -> None:
    """Append a CDR string to ``buf`` (4-aligned first): length with NUL, bytes, NUL."""
    data = text.encode('utf-8')
    buf.extend(b'\0' * (_align(len(buf), 4) - len(buf)))
    buf.extend(struct.pack('<I', len(data) + 1))
    buf.extend(data)
    buf.extend(b'\0')


def _point_layout(start: int, shape: tuple[int, ...]) -> tuple[list, int, int]:
    """
    Return the offsets in one JointTrajectoryPoint at payload offset ``start``.

    Per double array (count offset, data offset), then the time_from_start offset and the end.
    """
    o = start
    fields = []
    for n in shape:
        o = _align(o, 4)
        count_at = o
        o += 4
        if n:
            o = _align(o, 8)   # doubles are 8-aligned; an empty array is only its count
        fields.append((count_at, o))
        o += 8 * n
    o = _align(o, 4)
    return fields, o, o + 8


def _points_offsets(start: int, count: int, shape: tuple[int, ...]):
    """
    Return the field offsets of ``count`` points of one shape from ``start``, as numpy arrays.

    Count offsets and data offsets per array, time offsets; and the end offset.

    A point's layout depends only on its start modulo 8 (everything inside is 4-aligned):
    two layouts, chained.
    """
    layouts = {r: _point_layout(r, shape) for r in (0, 4)}
    size = {r: layouts[r][2] - r for r in (0, 4)}
    starts = np.empty(count, dtype=np.int64)
    o = start
    residues = []
    for i in range(count):   # integers only: ~1 ms for 10^4 points
        r = o & 7
        residues.append(r)
        starts[i] = o
        o += size[r]
    res = np.asarray(residues, dtype=np.int64)
    base = starts - res
    counts, data = [], []
    for j in range(len(shape)):
        rel = {r: layouts[r][0][j] for r in (0, 4)}
        counts.append(base + np.where(res == 0, rel[0][0], rel[4][0]))
        data.append(base + np.where(res == 0, rel[0][1], rel[4][1]))
    times = base + np.where(res == 0, layouts[0][1], layouts[4][1])
    return counts, data, times, o


def program_to_trajectory_cdr(program: core_trajectory.MotionProgram,
                              info: Mapping | None = None, start_stamp_ns: int = 0) -> bytes:
    """program_to_trajectory serialized: the same message, ~50x faster to make and send."""
    frame_id = json.dumps(dict(info if info is not None else program_info(program)),
                          separators=(',', ':'))
    sec, nsec = divmod(int(start_stamp_ns), NS_PER_S)
    head = bytearray(struct.pack('<iI', sec, nsec))
    _cdr_string(head, frame_id)
    head.extend(b'\0' * (_align(len(head), 4) - len(head)))
    head.extend(struct.pack('<I', len(JOINT_NAMES)))
    for name in JOINT_NAMES:
        _cdr_string(head, name)
    head.extend(b'\0' * (_align(len(head), 4) - len(head)))
    m = len(program)
    head.extend(struct.pack('<I', m))
    columns = (program.position_m, program.velocity_m_s, program.acceleration_m_s2)
    shape = (2, 2, 2, 0)   # positions, velocities, accelerations, effort
    counts, data, times, end = _points_offsets(len(head), m, shape)
    payload = np.zeros(_align(end, 8) // 8, dtype='<f8')
    raw = payload.view(np.uint8)
    raw[:len(head)] = np.frombuffer(bytes(head), dtype=np.uint8)
    words = payload.view('<u4')
    for j, n in enumerate(shape):
        words[counts[j] // 4] = n
    for j, values in enumerate(columns):
        for c in range(2):
            payload[data[j] // 8 + c] = values[:, c]
    # As program_to_trajectory: seconds_to_ns of (t - t0), Python's round = numpy's rint.
    time_s = np.asarray(program.time_s, dtype=float)
    ns = np.rint((time_s - float(time_s[0])) * NS_PER_S).astype(np.int64)
    t_sec, t_nsec = ns // NS_PER_S, ns % NS_PER_S
    if m and not (0 <= t_sec.min() and t_sec.max() < 2 ** 31):
        raise ValueError('time_from_start out of the range of builtin_interfaces/Duration')
    words[times // 4] = t_sec.astype(np.uint32)
    words[times // 4 + 1] = t_nsec.astype(np.uint32)
    return _CDR_LE + raw[:end].tobytes()


class TrajectoryContent(NamedTuple):
    """
    What the slave needs of a JointTrajectory: header, names and the point arrays.

    Rows in the message's joint order; velocities / accelerations None when not given.
    """

    stamp_ns: int
    frame_id: str
    joint_names: list
    time_s: Any
    positions: Any
    velocities: Any
    accelerations: Any

    @property
    def point_count(self) -> int:
        return len(self.time_s)

    def points(self):
        """
        As read_trajectory_points, with rows as (points, joints) arrays from the fast reader.

        Returns (names, times, position rows, velocity rows or None, acceleration rows or None);
        core validation checks the arrays by shape.
        """
        return (list(self.joint_names), self.time_s, self.positions, self.velocities,
                self.accelerations)


def trajectory_content(msg: JointTrajectory) -> TrajectoryContent:
    names, t, pos, vel, acc = read_trajectory_points(msg)
    return TrajectoryContent(time_to_ns(msg.header.stamp), msg.header.frame_id, names, t, pos,
                             vel, acc)


def read_trajectory_cdr(data: bytes) -> TrajectoryContent:
    """Return the content of a serialized JointTrajectory; ValueError if it is not one."""
    try:
        content = _read_trajectory_fast(data)
    except (ValueError, IndexError, UnicodeDecodeError, struct.error):
        content = None
    if content is not None:
        return content
    try:
        msg = deserialize_message(data, JointTrajectory)
    except Exception as exc:   # rclpy raises its own error types for bad bytes
        raise ValueError(f'not a trajectory_msgs/JointTrajectory: {exc}') from None
    return trajectory_content(msg)


def _read_trajectory_fast(data: bytes) -> TrajectoryContent | None:
    """
    Read the common case with numpy; None for anything else (the caller falls back).

    The common case: XCDR1 little endian, every point of one shape (at most 16 joint names and
    values per array).
    """
    if not data.startswith(_CDR_LE) or len(data) < 4 + 24:
        return None
    mv = memoryview(data)[4:]
    size = len(mv)

    def string_at(o: int) -> tuple[str, int]:
        o = _align(o, 4)
        (n,) = struct.unpack_from('<I', mv, o)
        if n < 1 or o + 4 + n > size:
            raise ValueError('bad string')
        return bytes(mv[o + 4:o + 3 + n]).decode('utf-8'), o + 4 + n

    sec, nsec = struct.unpack_from('<iI', mv, 0)
    frame_id, o = string_at(8)
    o = _align(o, 4)
    (n_names,) = struct.unpack_from('<I', mv, o)
    o += 4
    if n_names > 16:
        return None
    names = []
    for _ in range(n_names):
        name, o = string_at(o)
        names.append(name)
    o = _align(o, 4)
    (m,) = struct.unpack_from('<I', mv, o)
    o += 4
    if m == 0 or m * 20 > size - o:   # 20 bytes: the smallest point
        return None
    # The shape of the first point, then every point checked against it.
    shape, p = [], o
    for _ in range(4):
        p = _align(p, 4)
        (n,) = struct.unpack_from('<I', mv, p)
        if n > 16:
            return None
        shape.append(n)
        p += 4
        if n:
            p = _align(p, 8) + 8 * n
    counts, offsets, times, end = _points_offsets(o, m, tuple(shape))
    if end > size:
        return None
    words = np.frombuffer(mv, dtype='<u4', count=size // 4)
    for j, n in enumerate(shape):
        if not np.all(words[counts[j] // 4] == n):
            return None
    doubles = np.frombuffer(mv, dtype='<f8', count=size // 8)
    arrays = []
    for j in range(3):   # positions, velocities, accelerations; effort is not used
        n = shape[j]
        if n == 0:
            arrays.append(None if j else np.zeros((m, 0)))
            continue
        idx = offsets[j][:, None] // 8 + np.arange(n)
        arrays.append(doubles[idx])
    t_sec = words[times // 4].view('<i4').astype(np.int64)
    t_nsec = words[times // 4 + 1].astype(np.int64)
    # As read_trajectory_points: sec + nanosec * 1e-9 in floating point.
    t = t_sec.astype(float) + t_nsec.astype(float) * 1e-9
    return TrajectoryContent(sec * NS_PER_S + nsec, frame_id, names, t, *arrays)


# --------------------------------------------------------------------- tables of numbers

SAMPLE_ROW_LABEL = 'samples'
REVERSAL_ROW_LABEL = 'reversals'
REVERSAL_COLUMNS = ('k', 'axis_index', 'direction', 'reverse_acceleration_m_s2', 'amplitude',
                    'duration_s')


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
