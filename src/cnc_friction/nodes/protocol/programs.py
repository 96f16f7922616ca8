"""
Programs as trajectory_msgs/JointTrajectory, and back to core ``MotionProgram``.

joint_names a permutation of ["x", "y"], one point per servo sample or sparse points
(resampled by the core), header.stamp = stamp of the feedback sample to start at (0 = the
next unanswered sample), header.frame_id = a JSON object describing the program (name,
motion_id, circle centre and radius, ...). The serialized form is in cdr.py.
"""
from __future__ import annotations

import array
from collections.abc import Mapping
import json
import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from .stamps import JOINT_NAMES, ns_to_duration, ns_to_time, seconds_to_ns, time_to_ns
from ...core import trajectory as core_trajectory
from ...core import validation as core_validation
from ...core.record import AXES
from ...core.resampling import from_points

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
    columns are put in x, y order and ``resampling.from_points`` resamples them.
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
    program = from_points(np.asarray(t), pos, vel, acc, sample_period_s=sample_period_s,
                          name=str(info.get('name', 'program')))
    return program, info


class TrajectoryContent(NamedTuple):
    """
    What the slave needs of a JointTrajectory: header, names and the point arrays.

    Rows in the message's joint order; velocities / accelerations None when not given.
    """

    stamp_ns: int
    frame_id: str
    # Lists from a message object, arrays from the fast reader (cdr.read_trajectory_cdr).
    joint_names: list[str]
    time_s: ArrayLike
    positions: ArrayLike
    velocities: ArrayLike | None
    accelerations: ArrayLike | None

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
