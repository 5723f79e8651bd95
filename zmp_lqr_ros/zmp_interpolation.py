"""
The interpolations of the desired ZMP through its knots: eq. 5's coefficients.

The reference passes through the sole centres of the stance feet in sequence
(the knots, placed by ``footsteps.build_zmp_reference``), with one of the
``INTERPOLATIONS``:

- ``linear``: piecewise linear (Fig. 1 left of the paper), k = 1.
- ``cubic``: a shape-preserving C1 cubic (Fig. 1 right), k = 3: on each
  segment the cubic Hermite with zero slope at both knots,
  y = p_j + (3 s**2 - 2 s**3) (p_{j+1} - p_j) with s = (t - t_j) / h_j. It
  moves monotonically along the straight line between consecutive knots, so
  it never leaves the support polygon the linear reference stays in. Every
  interior knot borders a hold (single support, final settle), where the
  Fritsch-Carlson slope is zero, so this is exactly Drake's
  ``PiecewisePolynomial.CubicShapePreserving(t, y, zero_end_point_derivatives
  =True)`` and scipy's ``PchipInterpolator`` away from the two end knots.
- ``cubic_clamped``: scipy's C2 ``CubicSpline`` with zero end slopes through
  the same knots. Knots that repeat during each hold make it loop outside the
  soles by up to 5 cm between steps (``support_polygon_violations`` reports
  it, the planner warns): kept only to show why the paper's cubic is not a
  C2 spline; a robot that keeps its centre of pressure in its soles falls.

Every interpolation is linear in the knot points (what
``footsteps.placement_coefs`` relies on).
"""

from typing import Optional

import numpy as np
from scipy.interpolate import CubicSpline

__all__ = ['INTERPOLATIONS', 'INTERPOLATION_HELP', 'check_interpolation', 'interpolate_knots']

INTERPOLATIONS = ('linear', 'cubic', 'cubic_clamped')
INTERPOLATION_HELP = ("'linear' or 'cubic' (shape-preserving C1, stays in the soles), or "
                      "'cubic_clamped' (C2 spline, leaves the soles between steps)")


def check_interpolation(interpolation) -> str:
    """Return interpolation if it is one of INTERPOLATIONS, else raise ValueError."""
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f'unknown interpolation {interpolation!r}: use {INTERPOLATION_HELP}')
    return interpolation


def interpolate_knots(times: np.ndarray, points: np.ndarray, interpolation: str,
                      durations: Optional[np.ndarray] = None) -> np.ndarray:
    """
    Coefficients (n, k+1, 2) of eq. 5 through the knots (see the module docstring).

    ``durations``: the segment durations as a column (n, 1), if known (a layout's).
    """
    if interpolation == 'cubic_clamped':
        spline = CubicSpline(times, points, bc_type='clamped', axis=0)
        return np.transpose(spline.c[::-1], (1, 0, 2)).copy()
    dt = np.diff(times)[:, None] if durations is None else durations
    order = 2 if interpolation == 'linear' else 4
    coefs = np.empty((dt.shape[0], order, 2))
    coefs[:, 0] = points[:-1]
    change = coefs[:, 1]
    np.subtract(points[1:], points[:-1], out=change)
    if interpolation == 'linear':
        change /= dt
        return coefs
    # Hermite with zero slopes: p + (3 s^2 - 2 s^3) change
    np.divide(3.0 * change, dt ** 2, out=coefs[:, 2])
    np.divide(-2.0 * change, dt ** 3, out=coefs[:, 3])
    change[:] = 0.0
    return coefs
