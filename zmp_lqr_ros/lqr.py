"""
Closed-form ZMP tracking LQR (Tedrake, Kuindersma, Deits, Miura, Humanoids 2015).

The linear inverted pendulum x = [c; c_dot], u = c_ddot, y = C x + D u (eqs. 1-2)
tracks a piecewise polynomial ZMP reference y_d(t) with the infinite-horizon cost
(4).  S1 solves the algebraic Riccati equation (17) once per (height, Q, R); the
time-varying linear term s2 (eq. 22, backward) and the nominal COM (eq. 32,
forward) have closed forms per segment (eqs. 25, 37).  The derivation, the
corrections to the printed Algorithms 1 and 2 and the fast path are written out
in doc/derivation.md; section names below refer to it.  The plan it returns is
zmp_plan.ZmpPlan.

Two solvers produce the same plan, both exact for segments of any length:

* the reference path (``method='reference'``, lqr_reference.py, doc section
  "Algorithms 1 and 2, corrected"): one ``scipy.linalg.expm`` of the closed
  loop per distinct segment duration, s2's exponential referenced at each
  segment's end so that no exponential grows;
* the fast path (``method='fast'``, lqr_fast.py, the default whenever the
  eigenbasis of Az is well conditioned; doc section "The fast path"): scalar
  eigen-modes, a backward recurrence over the unstable ones (s2) and a forward
  one over the stable ones (the COM), the whole solve one call of a compiled
  numba kernel (lqr_kernel.py).

This module holds the paper's matrices (computed once per (height, Q, R)), the
input checks and the choice of path.
"""

from typing import Tuple

import numpy as np
from scipy.linalg import solve_continuous_are, solve_sylvester

from zmp_lqr_ros.lqr_fast import FastPathMixin, MAX_EIGENBASIS_CONDITION
from zmp_lqr_ros.lqr_reference import BatchedExpm, particular_solution_map, ReferencePathMixin
from zmp_lqr_ros.validation import finite_array, positive_float, spd_matrix
from zmp_lqr_ros.zmp_plan import ArrayLike, PlanSamples, PointSamples, ZmpPlan

__all__ = ['ZmpLqr', 'ZmpPlan', 'PlanSamples', 'PointSamples', 'MAX_EIGENBASIS_CONDITION']


class ZmpLqr(FastPathMixin, ReferencePathMixin):
    """
    Closed-form ZMP tracking LQR for one COM height and cost (Q, R).

    Everything that depends only on (com_height, Q, R, gravity) is computed here
    once: S1, K1, A2, B2, the coupling M, the eigendecomposition used by the fast
    path.  ``solve`` never re-solves the Riccati equation.
    """

    def __init__(self, com_height: float, Q: ArrayLike, R: ArrayLike,
                 gravity: float = 9.81) -> None:
        self.com_height = positive_float(com_height, 'com_height')
        self.gravity = positive_float(gravity, 'gravity')
        self.Q = spd_matrix(Q, 'Q')
        self.R = spd_matrix(R, 'R')
        eye2, zero2 = np.eye(2), np.zeros((2, 2))
        Q, R = self.Q, self.R
        self.A = np.block([[zero2, eye2], [zero2, zero2]])
        """LIPM dynamics matrix A (eq. 1)."""
        self.B = np.vstack([zero2, eye2])
        """LIPM input matrix B (eq. 1)."""
        self.C = np.hstack([eye2, zero2])
        """ZMP output matrix C (eq. 2)."""
        self.D = -self.com_height / self.gravity * eye2
        """ZMP feedthrough D = -z_com / g I (eq. 2, z_com_ddot = 0)."""
        A, B, C, D = self.A, self.B, self.C, self.D
        self.Q1 = C.T @ Q @ C
        """Quadratic state cost Q1 = C^T Q C (eq. 9)."""
        self.R1 = R + D.T @ Q @ D
        """Quadratic input cost R1 = R + D^T Q D (eq. 12)."""
        self.N = C.T @ Q @ D
        """Cross cost N = C^T Q D (eq. 14)."""
        R1_inv = np.linalg.inv(self.R1)
        self.R1_inv = 0.5 * (R1_inv + R1_inv.T)
        S1 = solve_continuous_are(A, B, self.Q1, self.R1, s=self.N)
        self.S1 = 0.5 * (S1 + S1.T)
        """Quadratic cost-to-go S1: steady state of the Riccati equation (17)."""
        self.N_B = self.N.T + B.T @ self.S1
        """N_B = N^T + B^T S1 (below eq. 16)."""
        self.K1 = -self.R1_inv @ self.N_B
        """Constant feedback K1 = -R1^-1 N_B (eqs. 16, 20)."""
        self.A2 = self.N_B.T @ self.R1_inv @ B.T - A.T
        """s2 dynamics A2 = N_B^T R1^-1 B^T - A^T = -(A + B K1)^T (eq. 23)."""
        self.B2 = 2.0 * (C.T - self.N_B.T @ self.R1_inv @ D) @ Q
        """s2 input B2 = 2 (C^T - N_B^T R1^-1 D) Q (eq. 24)."""
        self.A_cl = A + B @ self.K1
        """Closed loop A + B K1 (eq. 32)."""
        self.K_s2 = -0.5 * self.R1_inv @ B.T
        """k2 = K_s2 s2 + K_y ybar_d with K_s2 = -R1^-1 B^T / 2 (eq. 21)."""
        self.K_y = self.R1_inv @ D @ Q
        """k2 = K_s2 s2 + K_y ybar_d with K_y = R1^-1 D Q (eqs. 21, 29)."""
        self.Az = np.block([[self.A_cl, B @ self.K_s2], [np.zeros((4, 4)), self.A2]])
        """Joint dynamics of z = [xbar; s2] (eq. 35)."""
        self.Bz = np.vstack([B @ self.K_y, self.B2])
        """Joint input matrix of z = [xbar; s2] (eq. 36)."""
        self._policy_map = np.zeros((10, 4))
        """[xbar, s2, ybar_d] @ _policy_map = [u, k2] (eqs. 20, 21): the sampling product."""
        self._policy_map[:4, :2] = self.K1.T
        self._policy_map[4:8, :2] = self._policy_map[4:8, 2:] = self.K_s2.T
        self._policy_map[8:, :2] = self._policy_map[8:, 2:] = self.K_y.T
        self.M = solve_sylvester(self.A_cl, -self.A2, -B @ self.K_s2)
        """Coupling M: (A + B K1) M - M A2 = -B K_s2, so Az [M; I] = [M; I] A2 (eq. D1)."""
        self._expm_cl = BatchedExpm(self.A_cl)
        self._setup_eigenbasis()
        self._maps = {}

    def _polynomial_maps(self, degree: int) -> dict:
        """Return (cached) coefficient maps for polynomial references of ``degree``."""
        maps = self._maps.get(degree)
        if maps is not None:
            return maps
        maps = {
            'beta': particular_solution_map(self.A2, self.B2, degree),     # Alg. 1
            'b': particular_solution_map(self.Az, self.Bz, degree),        # Alg. 2
        }
        self._maps[degree] = maps
        return maps

    def solve(self, breaks: ArrayLike, coefs: ArrayLike, x0: ArrayLike,
              method: str = 'auto') -> ZmpPlan:
        """
        Solve for s2, k2 and the nominal COM of a piecewise polynomial ZMP reference.

        breaks: (n+1,) strictly increasing; coefs: (n, k+1, 2) with
        y_d(t) = sum_i coefs[j, i] (t - breaks[j])**i on [breaks[j], breaks[j+1]);
        x0: (4,) COM state [x, y, xd, yd] at breaks[0].  ``method`` is 'auto'
        (fast path if the eigenbasis is well conditioned), 'fast' or 'reference'.
        The plan keeps read-only copies of breaks and coefs.  Raises ValueError on
        invalid input and when the solution is not finite (never returns garbage).
        """
        if method == 'auto':
            method = 'fast' if self.fast_path_available else 'reference'
        elif method not in ('fast', 'reference'):
            raise ValueError("method must be 'auto', 'fast' or 'reference', got %r"
                             % (method,))
        breaks, coefs, x0 = self._input_arrays(breaks, coefs, x0)
        if method == 'fast':
            if not self.fast_path_available:
                raise ValueError('fast path unavailable: eigenbasis condition %.3g'
                                 % self.eigenbasis_condition)
            return self._solve_fast(breaks, coefs, x0)          # the kernel copies them
        self._check_values(breaks, coefs, x0)
        return self._solve_reference(breaks.copy(), coefs.copy(), x0)

    def solve_trusted(self, breaks: np.ndarray, coefs: np.ndarray,
                      x0: np.ndarray) -> ZmpPlan:
        """
        Solve like ``solve`` (method 'auto') for inputs the caller hands over.

        For internal callers whose arrays are float64, of the right shapes,
        with finite, increasing breaks (a ZmpReference from footsteps): no
        conversions, no shape checks; the reference path keeps them (made
        read-only), the fast path's kernel copies them.  Invalid values and a
        non-finite solution still raise ValueError.
        """
        if self.fast_path_available:
            return self._solve_fast(breaks, coefs, x0)
        self._check_values(breaks, coefs, x0)
        return self._solve_reference(breaks, coefs, x0)

    @staticmethod
    def _input_arrays(breaks: ArrayLike, coefs: ArrayLike,
                      x0: ArrayLike) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the solve() inputs as float arrays (not copied) and check their shapes."""
        try:
            breaks = np.asarray(breaks, dtype=float)
            coefs = np.asarray(coefs, dtype=float)
            x0 = np.asarray(x0, dtype=float)
        except (TypeError, ValueError) as err:
            raise ValueError('breaks, coefs and x0 must be numeric arrays: %s' % err) from None
        shape = coefs.shape
        if len(shape) != 3 or shape[0] < 1 or shape[1] < 1 or shape[2] != 2:
            raise ValueError('coefs must have shape (n, k+1, 2) with n >= 1, got %s' % (shape,))
        if breaks.shape != (shape[0] + 1,):
            raise ValueError('breaks must have shape (%d,) for %d segments, got %s'
                             % (shape[0] + 1, shape[0], breaks.shape))
        if x0.shape != (4,):
            raise ValueError('x0 must have shape (4,), got %s' % (x0.shape,))
        return breaks, coefs, x0

    @staticmethod
    def _check_values(breaks: np.ndarray, coefs: np.ndarray, x0: np.ndarray) -> None:
        """Raise ValueError naming the first non-finite input or unordered breaks."""
        for name, arr in (('breaks', breaks), ('coefs', coefs), ('x0', x0)):
            finite_array(arr, name)
        if not np.min(np.diff(breaks)) > 0.0 or not np.isfinite(breaks[-1] - breaks[0]):
            raise ValueError('breaks must be strictly increasing (with a finite span)')

    def _raise_not_finite(self, breaks: np.ndarray, coefs: np.ndarray, x0: np.ndarray,
                          path: str) -> None:
        """Raise ValueError for a non-finite solution: name the input, else overflow."""
        self._check_values(breaks, coefs, x0)
        raise ValueError('the %s solve is not finite (overflow): reference or x0 too large '
                         '(max |coefs| %.3g, max |x0| %.3g)'
                         % (path, np.max(np.abs(coefs)), np.max(np.abs(x0))))
