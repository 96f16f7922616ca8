"""
The CDR codec: serialized lock-step messages and programs, written and read without rclpy.

Feedback, commands, /clock and programs have serialized forms (``*_cdr``): the plant, the
slave and the graph client publish and take the CDR bytes of the standard messages (rclpy's
message objects cost more than a servo step); other readers see the usual types.
"""
from __future__ import annotations

from collections.abc import Mapping
import json
import struct

import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from .messages import finite_currents, read_current_command, read_joint_state_sample
from .programs import program_info, trajectory_content, TrajectoryContent
from .stamps import JOINT_NAMES, NS_PER_S
from ...core import trajectory as core_trajectory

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
        return sec * NS_PER_S + nsec, finite_currents(*_TWO_DOUBLES.unpack_from(data, 52))
    return read_current_command(_deserialize(data))


def _deserialize(data: bytes) -> JointState:
    try:
        return deserialize_message(data, JointState)
    except Exception as exc:   # rclpy raises its own error types for bad bytes
        raise ValueError(f'not a sensor_msgs/JointState: {exc}') from None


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
