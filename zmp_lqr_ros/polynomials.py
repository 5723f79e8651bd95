"""
Piecewise polynomial evaluation: the one evaluator of the package (and re-expansion).

A piecewise polynomial is stored as ``coefs`` (n, k+1, d) with segment j's value
sum_i coefs[j, i] tau^i in local time tau = t - breaks[j].  ``taylor_shift``
re-expands a segment about another local time (to cut a reference at any
time).  Pure: numpy only.
"""

import functools
import math
from typing import Tuple

import numpy as np


def segment_derivatives(coefs: np.ndarray, segment: np.ndarray, tau: np.ndarray,
                        order: int = 0) -> np.ndarray:
    """
    Return the value and the first ``order`` derivatives at m queries, (order+1, m, d).

    Query q evaluates segment ``segment[q]`` at local time ``tau[q]``.  Horner's
    scheme for a polynomial and its derivatives together (one pass over the
    coefficients); the r-th derivative is the r-th Taylor coefficient times r!.
    """
    c = coefs[segment]                                   # (m, k+1, d)
    tau = np.asarray(tau, dtype=float)[:, None]
    top = c.shape[1] - 1
    out = np.zeros((order + 1,) + (c.shape[0], c.shape[2]))
    out[0] = c[:, top]
    for i in range(top - 1, -1, -1):
        for r in range(min(order, top - i), 0, -1):
            if r == top - i:             # first reached: it was 0, so 0 * tau + out[r - 1]
                out[r] = out[r - 1]
            else:
                out[r] *= tau
                out[r] += out[r - 1]
        out[0] *= tau
        out[0] += c[:, i]
    factorial = 1.0
    for r in range(2, min(order, top) + 1):  # above the degree the rows stay 0
        factorial *= r
        out[r] *= factorial
    return out


@functools.lru_cache(maxsize=32)
def _derivative_factors(order: int, derivative: int) -> tuple:
    """i! / (i - derivative)! for i = derivative .. order - 1: the derivative's coefficients."""
    return tuple(float(math.perm(i, derivative)) for i in range(derivative, order))


def segment_values(coefs: np.ndarray, segment: np.ndarray, tau: np.ndarray,
                   derivative: int = 0) -> np.ndarray:
    """
    Return the ``derivative``-th derivative of each query's segment at tau, (m, d).

    One Horner pass over that derivative's coefficients only (cheaper than
    segment_derivatives when one derivative is wanted).
    """
    c = coefs[segment]                                   # (m, k+1, d)
    order = c.shape[1]
    if derivative >= order:
        return np.zeros((c.shape[0], c.shape[2]))
    tau = np.asarray(tau, dtype=float)[:, None]
    if derivative == 0:
        out = c[:, order - 1]
        for i in range(order - 2, -1, -1):
            out = out * tau + c[:, i]
        return out
    factors = _derivative_factors(order, derivative)
    out = factors[-1] * c[:, order - 1]
    for i in range(order - 2, derivative - 1, -1):
        out = out * tau + factors[i - derivative] * c[:, i]
    return out


@functools.lru_cache(maxsize=8)
def _shift_tables(order: int) -> Tuple[np.ndarray, np.ndarray]:
    """C(i, m) and max(i - m, 0), (order, order) each, read-only (C zero for m > i)."""
    binomials = np.array([[math.comb(i, m) for i in range(order)] for m in range(order)], float)
    powers = np.maximum(np.arange(order)[None, :] - np.arange(order)[:, None], 0)
    binomials.flags.writeable = powers.flags.writeable = False
    return binomials, powers


def taylor_shift(coefs: np.ndarray, delta) -> np.ndarray:
    """
    Re-expand polynomial coefficients (..., k+1, d) about tau = delta (...).

    shifted[m] = sum_{i >= m} C(i, m) delta**(i - m) coefs[i].
    """
    coefs = np.asarray(coefs, dtype=float)
    binomials, powers = _shift_tables(coefs.shape[-2])
    delta = np.asarray(delta, dtype=float)[..., None, None]
    return (binomials * delta ** powers) @ coefs                     # (..., m, i) @ (..., i, d)
