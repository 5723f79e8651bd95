"""
3-vectors and 3x3 rotations as plain float tuples, for per-tick kinematics.

A rotation is a row-major 9-tuple, a vector a 3-tuple. The leg and trunk
forward kinematics run every control tick on a handful of joints, where
numpy's per-call overhead costs more than the arithmetic (the estimator's
trunk kinematics went from 230 to 18 us on these). Elsewhere use numpy.
"""

import math
from typing import Sequence, Tuple

Vector3 = Tuple[float, float, float]
Rotation9 = Tuple[float, float, float, float, float, float, float, float, float]

ROTATION_IDENTITY: Rotation9 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


def rotation_product(a: Sequence[float], b: Sequence[float]) -> Rotation9:
    """Return the product a b of two rotations."""
    return (a[0] * b[0] + a[1] * b[3] + a[2] * b[6], a[0] * b[1] + a[1] * b[4] + a[2] * b[7],
            a[0] * b[2] + a[1] * b[5] + a[2] * b[8],
            a[3] * b[0] + a[4] * b[3] + a[5] * b[6], a[3] * b[1] + a[4] * b[4] + a[5] * b[7],
            a[3] * b[2] + a[4] * b[5] + a[5] * b[8],
            a[6] * b[0] + a[7] * b[3] + a[8] * b[6], a[6] * b[1] + a[7] * b[4] + a[8] * b[7],
            a[6] * b[2] + a[7] * b[5] + a[8] * b[8])


def rotate(a: Sequence[float], v: Sequence[float]) -> Vector3:
    """Return the rotation a applied to the vector v."""
    return (a[0] * v[0] + a[1] * v[1] + a[2] * v[2], a[3] * v[0] + a[4] * v[1] + a[5] * v[2],
            a[6] * v[0] + a[7] * v[1] + a[8] * v[2])


def vector_sum(a: Sequence[float], b: Sequence[float]) -> Vector3:
    """Return a + b."""
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def vector_scaled(factor: float, v: Sequence[float]) -> Vector3:
    """Return factor v."""
    return (factor * v[0], factor * v[1], factor * v[2])


def axis_rotation(axis: Sequence[float], angle: float) -> Rotation9:
    """Return the rotation by ``angle`` about the unit vector ``axis`` (Rodrigues)."""
    x, y, z = axis
    s, c = math.sin(angle), math.cos(angle)
    t = 1.0 - c
    return (c + t * x * x, t * x * y - s * z, t * x * z + s * y,
            t * x * y + s * z, c + t * y * y, t * y * z - s * x,
            t * x * z - s * y, t * y * z + s * x, c + t * z * z)
