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

* the reference path (``method='reference'``, doc section "Algorithms 1 and 2,
  corrected"): one ``scipy.linalg.expm`` of the closed loop per distinct
  segment duration, s2's exponential referenced at each segment's end so that
  no exponential grows;
* the fast path (``method='fast'``, the default whenever the eigenbasis of Az is
  well conditioned; doc section "The fast path"): eight scalar eigen-modes, a
  backward pass over the four unstable ones (s2) and a forward pass over the
  four stable ones (the COM), each a first-order linear recurrence over all
  segments at once, evaluated in time chunks.
"""

import cmath
from typing import Tuple

import numpy as np
from scipy.linalg import expm, solve_continuous_are, solve_sylvester
from scipy.linalg.lapack import ztbtrs

from zmp_lqr_ros.polynomials import segment_values
from zmp_lqr_ros.validation import finite_array, positive_float, spd_matrix
from zmp_lqr_ros.zmp_plan import ArrayLike, PlanSamples, PointSamples, ZmpPlan

__all__ = ['ZmpLqr', 'ZmpPlan', 'PlanSamples', 'PointSamples', 'MAX_EIGENBASIS_CONDITION']

#: Largest condition number of Z (the eigenbasis of Az) for which the fast path is used:
#: its results carry errors of about (condition) * 1e-16 relative to the plan's scale.
MAX_EIGENBASIS_CONDITION = 1e6
#: Largest |Z diag(lam, -lam) Z^-1 - Az|, relative to max(1, |Az|), accepted as a basis.
MAX_EIGENBASIS_RESIDUAL = 1e-9
#: Largest rows * inner * columns per matrix product: bigger products make OpenBLAS
#: start threads, which for these skinny products is much slower on a busy machine.
BLAS_BLOCK_ELEMENTS = 1 << 17
#: Degree-13 Pade coefficients and their 1-norm bound (Higham 2005, as in scipy's expm).
PADE13 = np.array([64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                   1187353796428800.0, 129060195264000.0, 10559470521600.0,
                   670442572800.0, 33522128640.0, 1323241920.0, 40840800.0,
                   960960.0, 16380.0, 182.0, 1.0])
THETA13 = 5.371920351148152


def _blocked_product(mat: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Return mat @ cols for a small real ``mat`` and a wide real ``cols``, in column blocks."""
    n = cols.shape[1]
    block = max(64, BLAS_BLOCK_ELEMENTS // (mat.shape[0] * mat.shape[1]))
    if n <= block:
        return mat @ cols
    out = np.empty((mat.shape[0], n))
    for s in range(0, n, block):
        np.matmul(mat, cols[:, s:s + block], out=out[:, s:s + block])
    return out


def _unit_bidiagonal_solve(band: np.ndarray, rhs: np.ndarray, trans: str) -> None:
    """
    Solve U x = rhs ('N') or U^T x = rhs ('T') in place, U unit upper bidiagonal.

    ``band`` (2, m) is U in LAPACK band storage (U[j, j+1] at band[0, j+1]; the
    diagonal is not read), ``rhs`` (m, k) Fortran-ordered.  This is the first-order
    recurrence x_j = rhs_j - U[j, j+1] x_{j+1} (or its transpose, forward), run
    in compiled code (LAPACK ztbtrs).
    """
    x, _ = ztbtrs(band, rhs, uplo='U', trans=trans, diag='U', overwrite_b=1)
    if x.ctypes.data != rhs.ctypes.data:        # not in place (f2py copied): copy back
        rhs[...] = x


class _BatchedExpm:
    """
    exp(A tau) of one fixed matrix A for many scalars tau at once.

    Scaling and squaring with the degree-13 Pade approximant: tau A / 2^s has
    1-norm <= THETA13 and all its powers are tau^p / 2^(s p) A^p, so the Pade
    numerators of every query are one product of precomputed powers of A.  The
    Python loop runs over squaring steps (log2 of the largest |tau|), never over
    the queries.
    """

    def __init__(self, mat: np.ndarray) -> None:
        d = mat.shape[0]
        powers = [np.eye(d)]
        for _ in range(13):
            powers.append(powers[-1] @ mat)
        powers = np.array(powers).reshape(14, d * d)
        self._even = PADE13[0::2, None] * powers[0::2]        # V = sum even terms
        self._odd = PADE13[1::2, None] * powers[1::2]         # U = sum odd terms
        self._norm = float(np.max(np.sum(np.abs(mat), axis=0)))
        self._d = d

    def __call__(self, tau: np.ndarray) -> np.ndarray:
        """Return exp(A tau_i) for the times tau (m,), shape (m, d, d)."""
        tau = np.asarray(tau, dtype=float)
        d = self._d
        with np.errstate(divide='ignore'):
            s = np.ceil(np.log2(np.abs(tau) * self._norm / THETA13))
        s = np.maximum(s, 0.0).astype(int)
        c = np.ldexp(tau, -s)
        c2 = (c * c)[:, None] ** np.arange(7)                 # c^(2p)
        V = (c2 @ self._even).reshape(-1, d, d)
        U = ((c2 * c[:, None]) @ self._odd).reshape(-1, d, d)
        E = np.linalg.solve(V - U, V + U)
        for step in range(int(s.max(initial=0))):
            more = np.flatnonzero(s > step)
            E[more] = E[more] @ E[more]
        return E


def _particular_solution_map(lhs: np.ndarray, rhs: np.ndarray, degree: int) -> np.ndarray:
    """
    Map input coefficients to the polynomial particular solution's (eq. 27 corrected).

    For p(tau) = sum_i P_i tau^i solving p' = lhs p + rhs c(tau) with
    c(tau) = sum_i c_i tau^i: P_k = -lhs^-1 rhs c_k and
    P_i = lhs^-1 ((i+1) P_{i+1} - rhs c_i) (doc/derivation.md, "Particular solutions").
    Returns the matrix T with vec(P) = T vec(c), vec stacking i-major.
    """
    rows, cols = rhs.shape
    lhs_inv = np.linalg.inv(lhs)
    blocks = [[np.zeros((rows, cols), dtype=np.result_type(lhs, rhs))
               for _ in range(degree + 1)] for _ in range(degree + 1)]
    for i in range(degree, -1, -1):
        blocks[i][i] = -lhs_inv @ rhs
        for col in range(i + 1, degree + 1):
            blocks[i][col] = (i + 1) * (lhs_inv @ blocks[i + 1][col])
    return np.block(blocks)


def _interleave_real_imag(mat: np.ndarray) -> np.ndarray:
    """Return the real (2 rows, cols) matrix [Re row 0; Im row 0; Re row 1; ...]."""
    out = np.empty((2 * mat.shape[0], mat.shape[1]))
    out[0::2], out[1::2] = mat.real, mat.imag
    return out


class ZmpLqr:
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
        self._expm_cl = _BatchedExpm(self.A_cl)
        self._setup_eigenbasis()
        self._maps = {}

    def _setup_eigenbasis(self) -> None:
        """Diagonalise Az = Z diag(lam, -lam) Z^-1 (doc/derivation.md, "The fast path")."""
        lam, V = np.linalg.eig(self.A_cl)
        self.eigenvalues = lam
        """Closed-loop eigenvalues lam of A + B K1 (A2 has -lam)."""
        try:
            V_inv = np.linalg.inv(V)
            M = self.M
            W = V_inv.T
            Z = np.block([[V, M @ W], [np.zeros((4, 4)), W]])
            Z_inv = np.block([[V_inv, -V_inv @ M], [np.zeros((4, 4)), V.T]])
            cond = np.linalg.norm(Z, 2) * np.linalg.norm(Z_inv, 2)
            residual = np.max(np.abs(Z @ np.diag(np.r_[lam, -lam]) @ Z_inv - self.Az))
            ok = (np.isfinite(cond) and cond < MAX_EIGENBASIS_CONDITION
                  and residual < MAX_EIGENBASIS_RESIDUAL * max(1.0, np.max(np.abs(self.Az))))
        except (np.linalg.LinAlgError, ValueError):
            cond, ok = np.inf, False
        self.eigenbasis_condition = float(cond)
        """Condition number of the eigenbasis Z of Az (fast path iff below the limit)."""
        self.fast_path_available = bool(ok)
        """True when solve() uses the eigen-coordinate fast path by default."""
        if not ok:
            return
        # Real A_cl: eigenvalues come in exact conjugate pairs with conjugate
        # eigenvectors, so only one mode per pair is propagated (weight 2 in
        # z = Re(Z zeta)).  Without exact pairing every mode is kept (weight 1).
        kept, weight = [], []
        i = 0
        while i < 4:
            if (lam[i].imag > 0 and i + 1 < 4 and lam[i + 1] == np.conj(lam[i])
                    and np.array_equal(V[:, i + 1], np.conj(V[:, i]))):
                kept.append(i)
                weight.append(2.0)
                i += 2
            elif lam[i].imag == 0:
                kept.append(i)
                weight.append(1.0)
                i += 1
            else:
                kept, weight = list(range(4)), [1.0] * 4
                break
        # Kept modes with equal eigenvalues (x and y for an isotropic cost) share the
        # recurrences' coefficients e^{lam dt_j}: ordered by eigenvalue, so that each
        # distinct eigenvalue is one banded solve per pass over contiguous modes.
        distinct = []
        for i in kept:
            if not any(lam[i] == value for value in distinct):
                distinct.append(lam[i])
        group = [next(d for d, value in enumerate(distinct) if lam[i] == value) for i in kept]
        order = np.argsort(group, kind='stable')
        kept, weight = np.array(kept)[order], np.array(weight)[order]
        counts = np.bincount(group).tolist()
        bounds = np.cumsum([0] + counts).tolist()
        self._mode_groups = list(zip(bounds[:-1], bounds[1:]))
        self._distinct_lam_col = np.array(distinct)[:, None]
        nm = kept.size
        modes = np.r_[kept, kept + 4]
        self._n_modes = nm
        self._lam = lam[kept]
        self._lam_col = lam[kept][:, None]
        self._to_z = Z[:, modes] * np.r_[weight, weight]  # z = Re(_to_z zeta)
        self._from_z = Z_inv[modes]                         # zeta = _from_z z
        # Unstable rows negated: the backward pass sums -g^u (eq. F3) without a sign flip.
        self._jumps_to_modes = np.vstack([self._from_z[:nm], -self._from_z[nm:]])
        # s2's exponential part Re(W_kept eps) = L [Re eps_0, Im eps_0, ...] for complex eps.
        W_kept = self._to_z[4:, nm:]
        L = np.empty((4, 2 * nm))
        L[:, 0::2], L[:, 1::2] = W_kept.real, -W_kept.imag
        self._s2_from_unstable = L
        # ZmpPlan.sample_points: Re(_to_z zeta) = [Re zeta_0, Im zeta_0, ...] @ _modes_to_z
        self._modes_to_z = np.empty((4 * nm, 8))
        self._modes_to_z[0::2], self._modes_to_z[1::2] = self._to_z.T.real, -self._to_z.T.imag
        # ZmpPlan.free_response: [Re, Im of the stable modes] -> [xbar, u = K1 xbar]
        self._free_response_map = np.empty((2 * nm, 6))
        self._free_response_map[0::2, :4] = self._to_z[:4, :nm].T.real
        self._free_response_map[1::2, :4] = -self._to_z[:4, :nm].T.imag
        self._free_response_map[:, 4:] = self._free_response_map[:, :4] @ self.K1.T
        # [Re, Im] of the stable modes of a state deviation d (s2 unchanged): zeta = Z^-1 [d; 0]
        self._stable_modes_of_state = _interleave_real_imag(self._from_z[:nm, :4])
        self._lam_list = [complex(value) for value in self._lam]
        # zmp_plan.fast_row: the sample_block row = [poly (3, 10) ravelled, Re/Im of the
        # weighted modes] @ _row_map + (a plan constant: -offset @ values_to_row + y_f)
        values_to_row = np.zeros((10, 18))   # [xbar; s2; ybar] -> [x, xd, u, k2, s2]
        values_to_row[:4, :4] = values_to_row[4:8, 8:12] = np.eye(4)
        values_to_row[:, 4:8] = self._policy_map
        self._values_to_row = values_to_row
        self._row_map = np.zeros((30 + 4 * nm, 18))
        self._row_map[:10] = values_to_row
        for order in range(3):              # y_d and its derivatives -> columns 12..17
            self._row_map[10 * order + 8:10 * order + 10, 12 + 2 * order:14 + 2 * order] = \
                np.eye(2)
        self._row_map[30:] = self._modes_to_z @ values_to_row[:8]

    def _polynomial_maps(self, degree: int) -> dict:
        """Return (cached) coefficient maps for polynomial references of ``degree``."""
        maps = self._maps.get(degree)
        if maps is not None:
            return maps
        k1 = degree + 1
        b_map = _particular_solution_map(self.Az, self.Bz, degree)
        maps = {
            'beta': _particular_solution_map(self.A2, self.B2, degree),     # Alg. 1
            'b': b_map,                                                      # Alg. 2
            'b00': b_map[:8, :2].copy(),         # b_{j,0} per unit of c_{j,0}: the shift
            # sum_i dt^i b_{j,i} = end @ vec(dt^i c_{j,l})  (b's value at t_{j+1}).
            'end': np.ascontiguousarray(
                b_map.reshape(k1, 8, 2 * k1).transpose(1, 0, 2).reshape(8, 2 * k1 * k1)),
        }
        if self.fast_path_available:
            # q_0 (eq. F5) as one linear map of [x0; y_f; c_0; Re, Im of e^{lam dt_0} r_0]:
            # q_0 = [Z^-1]_s (z(t0) - b_0(0)) with z(t0) = [x0 - (y_f, 0); s2(t0)],
            # b_0(0) = b00 c_0 - b00 y_f and s2(t0) = W e^{lam dt_0} r_0 + [b_0(0)]_s2.
            nm = self._n_modes
            Zs = self._from_z
            Zx, Zv = Zs[:nm, :4], Zs[:nm, 4:]
            b0_map, b00 = b_map[:8], maps['b00']
            K = Zv @ self._s2_from_unstable
            maps['q0'] = np.hstack([
                Zx,
                -Zx[:, :2] + Zs[:nm] @ b00 - K @ _interleave_real_imag(Zs[nm:] @ b00),
                K @ _interleave_real_imag(Zs[nm:] @ b0_map) - Zs[:nm] @ b0_map,
                K[:, 0::2], K[:, 1::2],
            ])
            maps['q0'] = _interleave_real_imag(maps['q0'])     # real product, complex view
            # One real product of the features (see _solve_fast) gives b_j, the modes of
            # b_j(dt_j) and those of b_j(0): rows [b; Re, Im end; Re, Im start].
            ends = self._jumps_to_modes @ maps['end']
            starts = np.zeros_like(ends)
            starts[:, :2 * k1] = self._jumps_to_modes @ b0_map
            b_pad = np.zeros((8 * k1, 2 * k1 * k1))      # b_{j,i} from the rows dt^0 c_j
            b_pad[:, :2 * k1] = b_map
            maps['features'] = np.vstack([b_pad, ends.real, ends.imag, starts.real, starts.imag])
            # y_d(t_f) = sum_i dt_{n-1}^i c_{n-1,i}: the held column [y_d(t_f); 0] (eq. 6)
            maps['held'] = np.zeros((2 * k1 * k1, 2 * k1 * k1))
            for i in range(k1):
                maps['held'][:2, i * 2 * k1 + 2 * i:i * 2 * k1 + 2 * i + 2] = np.eye(2)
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
        breaks, coefs, x0 = self._copy_inputs(breaks, coefs, x0)
        if method == 'fast':
            if not self.fast_path_available:
                raise ValueError('fast path unavailable: eigenbasis condition %.3g'
                                 % self.eigenbasis_condition)
            return self._solve_fast(breaks, coefs, x0)
        self._check_values(breaks, coefs, x0)
        return self._solve_reference(breaks, coefs, x0)

    def solve_trusted(self, breaks: np.ndarray, coefs: np.ndarray,
                      x0: np.ndarray) -> ZmpPlan:
        """
        Solve like ``solve`` (method 'auto') for inputs the caller hands over.

        For internal callers whose arrays are float64, of the right shapes,
        with finite, increasing breaks (a ZmpReference from footsteps) and
        never written again: no copies, no shape checks (the plan makes them
        read-only).  A non-finite solution still raises ValueError.
        """
        if self.fast_path_available:
            return self._solve_fast(breaks, coefs, x0)
        self._check_values(breaks, coefs, x0)
        return self._solve_reference(breaks, coefs, x0)

    @staticmethod
    def _copy_inputs(breaks: ArrayLike, coefs: ArrayLike,
                     x0: ArrayLike) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Copy the solve() inputs to float arrays and check their shapes."""
        try:
            breaks = np.array(breaks, dtype=float)
            coefs = np.array(coefs, dtype=float)
            x0 = np.array(x0, dtype=float)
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

    # ------------------------------------------------------------------ fast path
    def _solve_fast(self, breaks: np.ndarray, coefs: np.ndarray,
                    x0: np.ndarray) -> ZmpPlan:
        """
        Eigen-coordinate solve of all segments at once (doc/derivation.md, "The fast path").

        One product maps every segment's coefficients to b_j and to its jump in
        modes (F2); two unit bidiagonal solves per distinct eigenvalue run the
        backward (F3) and forward (F4) recurrences.  Arrays are laid out
        (component, segment).  Non-finite inputs are detected at the end (they
        reach the last forward coefficient), keeping the common path short.
        """
        n, k1 = coefs.shape[0], coefs.shape[1]
        dt = breaks[1:] - breaks[:-1]
        if not np.minimum.reduce(dt) > 0.0:
            self._check_values(breaks, coefs, x0)
        maps = self._polynomial_maps(k1 - 1)
        # Column j: dt_j^i c_{j,l}, rows i-major (the particular solution is linear in
        # them); column n: the reference held at y_d(t_f) after t_f (eq. 6), so that
        # b_n(0) is the shift b00 y_d(t_f) that the last jump subtracts.
        rows = 2 * k1
        features = np.empty((k1 * rows, n + 1))
        features[:rows, :n] = coefs.reshape(n, rows).T
        for i in range(1, k1):
            np.multiply(features[(i - 1) * rows:i * rows, :n], dt,
                        out=features[i * rows:(i + 1) * rows, :n])
        np.matmul(maps['held'], features[:, n - 1], out=features[:, n])
        out = _blocked_product(maps['features'], features)
        nb, nm = 8 * k1, self._n_modes
        m2 = 2 * nm
        # zeta[:, j+1] = g_j = b_j(dt_j) - b_{j+1}(0) in modes (eq. F2; unstable rows
        # negated); column 0 becomes [q_0; e^{lam dt_0} r_0].
        zeta = np.empty((m2, n + 1), dtype=complex)
        np.subtract(out[nb:nb + m2, :n], out[nb + 2 * m2:nb + 3 * m2, 1:],
                    out=zeta.real[:, 1:])
        np.subtract(out[nb + m2:nb + 2 * m2, :n], out[nb + 3 * m2:, 1:], out=zeta.imag[:, 1:])
        zeta[nm:, 0] = 0.0
        # Per distinct eigenvalue, the band of the unit upper bidiagonal U with
        # U[j, j+1] = -e^{lam dt_j} (LAPACK band storage: row 0, column j+1).
        bands = np.empty((len(self._mode_groups), n + 1, 2), dtype=complex)
        np.negative(np.exp(self._distinct_lam_col * dt), out=bands[:, 1:, 0])
        for band, (s, e) in zip(bands, self._mode_groups):
            # F3 backward: U [e^{lam dt_0} r_0; r_0; ...; r_{n-1}] = [0; -g^u_0; ...]
            _unit_bidiagonal_solve(band.T, zeta[nm + s:nm + e].T, 'N')
        y_f = features[:2, n]                               # y_d(t_f) (eq. 6)
        zeta[:nm, 0] = (maps['q0'] @ np.concatenate(
            (x0, y_f, coefs[0].ravel(), zeta.real[nm:, 0], zeta.imag[nm:, 0]))).view(complex)
        for band, (s, e) in zip(bands, self._mode_groups):
            # F4 forward: U^T [q_0; ...; q_n] = [q_0; g^s_0; ...; g^s_{n-1}]
            _unit_bidiagonal_solve(band.T, zeta[s:e].T, 'T')
        # Every input reaches q_n (through q_0 and the jumps) or the b_j, and a NaN or inf
        # (or an overflow) in any of them makes the sum non-finite: one scalar test.
        if not cmath.isfinite(np.add.reduce(zeta[:nm, -1]) + np.add.reduce(out[:nb].ravel())):
            self._raise_not_finite(breaks, coefs, x0, 'fast')
        return ZmpPlan(self, breaks, coefs, y_f, 'fast',
                       (out[:nb, :n], out[:8, n], zeta[:nm], zeta[nm:, 1:]))

    # ------------------------------------------------------------- reference path
    def _solve_reference(self, breaks: np.ndarray, coefs: np.ndarray,
                         x0: np.ndarray) -> ZmpPlan:
        """
        Algorithms 1 and 2, corrected, with one expm per segment duration (eqs. 25-37).

        s2 on segment j is e^{A2 (t - t_{j+1})} alpha_end_j + sum_i beta_{j,i} tau^i
        (eq. R1: alpha_end_j = e^{A2 dt_j} alpha_j, referenced at the segment's end)
        and z = [xbar; s2] is [e^{(A + B K1) tau} a_j + M h_j(t); h_j(t)] + sum_i
        b_{j,i} tau^i with h_j(t) = e^{A2 (t - t_{j+1})} alpha_end_j (eq. R3): every
        exponential decays, for segments of any length.
        """
        n, k1 = coefs.shape[0], coefs.shape[1]
        maps = self._polynomial_maps(k1 - 1)
        dt = np.diff(breaks)
        y_f = segment_values(coefs, [n - 1], dt[-1:])[0]    # y_d(t_f) (eq. 6)
        cbar = coefs.copy()
        cbar[:, 0] -= y_f                                  # ybar_d coefficients (eq. 6)
        c_cols = cbar.reshape(n, -1).T
        beta = _blocked_product(maps['beta'], c_cols).T.reshape(n, k1, 4)   # eq. 27
        b = _blocked_product(maps['b'], c_cols).T.reshape(n, k1, 8)         # Alg. 2
        expm_cache = {}     # segments of equal duration share their exponential

        def closed_loop_expm(duration: float) -> np.ndarray:
            """e^{(A + B K1) duration}; e^{-A2 duration} is its transpose."""
            if duration not in expm_cache:
                expm_cache[duration] = expm(self.A_cl * duration)
            return expm_cache[duration]
        # Algorithm 1 (eq. R2), backward: s2(t_{j+1}) = alpha_end_j + beta_j(dt_j).
        beta_end = segment_values(beta, np.arange(n), dt)   # sum_i beta_{j,i} dt_j^i
        alpha_end = np.zeros((n, 4))
        s2_next = np.zeros(4)                              # s2(t_{j+1}); s2(t_f) = 0
        for j in range(n - 1, -1, -1):
            alpha_end[j] = s2_next - beta_end[j]
            s2_next = closed_loop_expm(dt[j]).T @ alpha_end[j] + beta[j, 0]
        # Algorithm 2 (eq. R4), forward from xbar(t_0) = x0 - [y_d(t_f); 0].
        b_end = segment_values(b[:, :, :4], np.arange(n), dt)
        a = np.zeros((n + 1, 4))
        xbar = x0.copy()
        xbar[:2] -= y_f
        for j in range(n):
            E = closed_loop_expm(dt[j])
            a[j] = xbar - b[j, 0, :4] - self.M @ (E.T @ alpha_end[j])
            xbar = E @ a[j] + self.M @ alpha_end[j] + b_end[j]
        a[n] = xbar                                        # closed-loop decay after t_f
        if not (np.isfinite(xbar).all() and np.isfinite(s2_next).all()):
            self._raise_not_finite(breaks, coefs, x0, 'reference')
        return ZmpPlan(self, breaks, coefs, y_f, 'reference', (alpha_end, beta, a, b))
