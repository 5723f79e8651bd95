"""The shared validators (validation.py) and the polynomial evaluator (polynomials.py)."""

import numpy as np
import pytest

from zmp_lqr_ros.polynomials import segment_derivatives, segment_values
from zmp_lqr_ros.validation import finite_array, finite_float, positive_float, spd_matrix


def test_scalars():
    assert finite_float('2.5', 'x') == 2.5 and finite_float(np.float32(1.5), 'x') == 1.5
    assert positive_float(1e-300, 'x') == 1e-300
    for value, match in ((np.nan, 'x must be finite'), (np.inf, 'x must be finite'),
                         ('high', 'x must be a number'), (None, 'x must be a number'),
                         (True, 'x must be a number'), (np.True_, 'x must be a number'),
                         ([1.0], 'x must be a number')):
        with pytest.raises(ValueError, match=match):
            finite_float(value, 'x')
    for value in (0.0, -1.0, -0.0):
        with pytest.raises(ValueError, match='height must be > 0'):
            positive_float(value, 'height')


def test_arrays():
    assert finite_array([[1, 2]], 'a', (1, -1)).dtype == float
    for values, shape, match in (([1.0, np.nan], None, 'a contains non-finite'),
                                 ([[1.0, 2.0]], (2,), r'a must have shape \(2,\)'),
                                 ([1.0, 2.0], (-1, 2), r'shape \(.any., 2\)'),
                                 (['x'], None, 'a must be a numeric array')):
        with pytest.raises(ValueError, match=match):
            finite_array(values, 'a', shape)


def test_spd_matrix():
    m = spd_matrix([[2.0, 0.5], [0.5 + 1e-14, 1.0]], 'Q')
    assert np.array_equal(m, m.T) and m[0, 1] == pytest.approx(0.5 + 5e-15, abs=1e-16)
    for values, match in (([[1.0, 0.5], [0.0, 1.0]], 'Q must be symmetric'),
                          ([[1.0, 0.0], [0.0, 0.0]], 'Q must be positive definite'),
                          ([[1.0, 2.0], [2.0, 1.0]], 'Q must be positive definite'),
                          (np.eye(3), r'Q must have shape \(2, 2\)'),
                          ([[np.inf, 0.0], [0.0, 1.0]], 'Q contains non-finite')):
        with pytest.raises(ValueError, match=match):
            spd_matrix(values, 'Q')


def test_polynomial_derivatives_against_numpy():
    """Every derivative up to beyond the degree, against numpy's Polynomial.deriv."""
    rng = np.random.default_rng(0)
    coefs = rng.normal(size=(5, 4, 2))
    segment, tau = rng.integers(0, 5, 9), rng.uniform(-1, 2, 9)
    got = segment_derivatives(coefs, segment, tau, order=5)
    assert got.shape == (6, 9, 2)
    want = np.array([[[np.polynomial.Polynomial(coefs[s, :, d]).deriv(r)(t) for d in (0, 1)]
                      for s, t in zip(segment, tau)] for r in range(6)])
    assert np.max(np.abs(got - want)) < 1e-12 and np.max(np.abs(want[3])) > 1.0
    assert np.all(got[4:] == 0.0)                      # above the degree
    for r in range(6):                                 # the one-derivative Horner pass
        assert np.max(np.abs(segment_values(coefs, segment, tau, r) - want[r])) < 1e-12
