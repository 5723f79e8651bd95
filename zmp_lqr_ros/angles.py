"""Planar angles: wrapping and the yaw of a quaternion (one place for both)."""

import math


def wrap_angle(angle):
    """Wrap an angle (a float or a numpy array, rad) to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Return the yaw (rotation about world z) of a unit quaternion."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
