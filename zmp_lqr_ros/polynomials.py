"""
Piecewise polynomial evaluation: the one evaluator of the package.

A piecewise polynomial is stored as ``coefs`` (n, k+1, d) with segment j's value
sum_i coefs[j, i] tau^i in local time tau = t - breaks[j].  Pure: numpy only.
"""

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
    out = np.zeros((order + 1,) + (c.shape[0], c.shape[2]))
    for i in range(c.shape[1] - 1, -1, -1):
        for r in range(min(order, c.shape[1] - 1 - i), 0, -1):
            out[r] = out[r] * tau + out[r - 1]
        out[0] = out[0] * tau + c[:, i]
    factorial = 1.0
    for r in range(2, order + 1):
        factorial *= r
        out[r] *= factorial
    return out


def segment_values(coefs: np.ndarray, segment: np.ndarray, tau: np.ndarray,
                   derivative: int = 0) -> np.ndarray:
    """Return the ``derivative``-th derivative of each query's segment at tau, (m, d)."""
    return segment_derivatives(coefs, segment, tau, derivative)[derivative]
