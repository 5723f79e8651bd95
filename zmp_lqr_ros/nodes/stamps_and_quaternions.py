"""Stamps and durations <-> integer nanoseconds, and the quaternion of a yaw."""

import math

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Quaternion

NS_PER_S = 1_000_000_000


def time_to_ns(stamp) -> int:
    """Return a builtin_interfaces Time/Duration as integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_time(ns: int) -> Time:
    """Return integer nanoseconds as builtin_interfaces/Time (ns >= 0)."""
    sec, nsec = divmod(int(ns), NS_PER_S)
    return Time(sec=sec, nanosec=nsec)


def ns_to_duration(ns: int) -> Duration:
    """Return integer nanoseconds as builtin_interfaces/Duration."""
    sec, nsec = divmod(int(ns), NS_PER_S)
    return Duration(sec=sec, nanosec=nsec)


def quaternion_from_yaw(yaw: float) -> Quaternion:
    """Return the quaternion of a pure rotation about z."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))
