"""
Input validation shared by the pure core and the nodes: one place for each check.

Every function returns the value converted to float (array) or raises ValueError
with a message that names the input (``what``) and says what is wrong.  Pure:
numpy only.
"""

import math
from typing import Optional, Sequence

import numpy as np


def finite_float(value: object, what: str) -> float:
    """Return ``value`` as a finite float, or raise ValueError naming ``what``."""
    if isinstance(value, (bool, np.bool_)):  # True is not a number a user meant
        raise ValueError('%s must be a number, got %r' % (what, value))
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError('%s must be a number, got %r' % (what, value)) from None
    if not math.isfinite(number):
        raise ValueError('%s must be finite, got %r' % (what, number))
    return number


def positive_float(value: object, what: str) -> float:
    """Return ``value`` as a finite float > 0, or raise ValueError naming ``what``."""
    number = finite_float(value, what)
    if not number > 0.0:
        raise ValueError('%s must be > 0, got %r' % (what, number))
    return number


def finite_array(values: object, what: str,
                 shape: Optional[Sequence[int]] = None) -> np.ndarray:
    """
    Return ``values`` as a finite float array, or raise ValueError naming ``what``.

    ``shape``, if given, is the required shape; -1 entries match any length.
    """
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError('%s must be a numeric array: %s' % (what, err)) from None
    if shape is not None and (arr.ndim != len(shape) or any(
            want not in (-1, got) for want, got in zip(shape, arr.shape))):
        wanted = tuple('any' if s == -1 else s for s in shape)
        raise ValueError('%s must have shape %s, got %s' % (what, wanted, arr.shape))
    if not np.isfinite(arr).all():
        raise ValueError('%s contains non-finite values (NaN or inf)' % what)
    return arr


def spd_matrix(values: object, what: str, size: int = 2) -> np.ndarray:
    """
    Return ``values`` as a symmetric positive definite (size, size) float array.

    Symmetric means equal to its transpose to 1e-12 of its largest entry (the
    result is the exact symmetric part); raises ValueError naming ``what``.
    """
    mat = finite_array(values, what, (size, size))
    scale = max(1.0, float(np.max(np.abs(mat))))
    if np.max(np.abs(mat - mat.T)) > 1e-12 * scale:
        raise ValueError('%s must be symmetric, got %s' % (what, mat.tolist()))
    mat = 0.5 * (mat + mat.T)
    if not np.linalg.eigvalsh(mat).min() > 0.0:
        raise ValueError('%s must be positive definite, got %s' % (what, mat.tolist()))
    return mat
