"""
Time stamps and joint names: what the messages of the graph share.

Stamps are integer nanoseconds of simulated time in the nodes; ``builtin_interfaces`` Time and
Duration on the wire. Joint (axis) names are ["x", "y"].
"""
from __future__ import annotations

from builtin_interfaces.msg import Duration, Time

from ...core.record import AXES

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
