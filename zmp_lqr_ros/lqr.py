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
from typing import List, NamedTuple, Optional, Tuple

import numpy as np
from scipy.linalg import expm, solve_continuous_are, solve_sylvester

from zmp_lqr_ros.polynomials import segment_values
from zmp_lqr_ros.validation import finite_array, positive_float, spd_matrix
from zmp_lqr_ros.zmp_plan import ArrayLike, PlanSamples, PointSamples, ZmpPlan

__all__ = ['ZmpLqr', 'ZmpPlan', 'PlanSamples', 'PointSamples', 'CHUNK_EXPONENT',
           'MAX_EIGENBASIS_CONDITION']

#: Largest |Re(lam)| * (time span) inside one chunk of the fast path's recurrences, so
#: every weight e^{lam (t - T_chunk)} lies in [e^-CHUNK_EXPONENT, 1] (no overflow).
CHUNK_EXPONENT = 200.0
#: Largest condition number of Z (the eigenbasis of Az) for which the fast path is used:
#: its results carry errors of about (condition) * 1e-16 relative to the plan's scale.
MAX_EIGENBASIS_CONDITION = 1e6
#: Largest |Z diag(lam, -lam) Z^-1 - Az|, relative to max(1, |Az|), accepted as a basis.
MAX_EIGENBASIS_RESIDUAL = 1e-9
#: Plans of at most this many segments fold the final-ZMP rows into the one product of
#: the particular solution (cheaper than a second call for small plans).
SMALL_PLAN_SEGMENTS = 256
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
    """Return mat @ cols for a small ``mat`` and a wide ``cols``, in column blocks."""
    n = cols.shape[1]
    if n > 256 and np.iscomplexobj(mat) and not np.iscomplexobj(cols):
        # complex @ real: two real products (numpy's mixed product avoids BLAS).
        out = np.empty((mat.shape[0], n), dtype=complex)
        out.real = _blocked_product(np.ascontiguousarray(mat.real), cols)
        out.imag = _blocked_product(np.ascontiguousarray(mat.imag), cols)
        return out
    block = max(64, BLAS_BLOCK_ELEMENTS // (mat.shape[0] * mat.shape[1]))
    if n <= block:
        return mat @ cols
    out = np.empty((mat.shape[0], n), dtype=np.result_type(mat, cols))
    for s in range(0, n, block):
        out[:, s:s + block] = mat @ cols[:, s:s + block]
    return out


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


class _Chunks(NamedTuple):
    """Time chunks of the fast path (doc/derivation.md, "Vectorisation and chunking")."""

    weights: np.ndarray
    """e^{lam (t_j - T_j)} at every break, T_j the start of t_j's chunk, (modes, n+1)."""
    start: Optional[np.ndarray]
    """T_j per break, None when the whole plan is one chunk (T_j = t_0)."""
    cuts: List[int]
    """Break indices where a new chunk starts (empty for one chunk)."""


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
        kept, weight = np.array(kept), np.array(weight)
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
        self._chunk_span = CHUNK_EXPONENT / float(np.max(np.abs(lam.real)))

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
        # [b; b(dt)] = b_end @ vec(dt^i c_{j,l}): rows i = 0 of the vector are c itself.
        b_pad = np.zeros((8 * k1, 2 * k1 * k1))
        b_pad[:, :2 * k1] = b_map
        maps['b_end'] = np.vstack([b_pad, maps['end']])
        # y_d(t_f) = sum_i dt^i c_{n-1,i} and b00 y_d(t_f) from the last column.
        pick = np.zeros((2, 2 * k1 * k1))
        for i in range(k1):
            pick[:, i * 2 * k1 + 2 * i:i * 2 * k1 + 2 * i + 2] = np.eye(2)
        maps['last'] = np.vstack([pick, maps['b00'] @ pick])
        maps['b_end_last'] = np.vstack([maps['b_end'], maps['last']])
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

        Arrays are laid out (component, segment) so that every product is a small
        matrix times a wide one.  Non-finite inputs are detected at the end (they
        reach the last forward coefficient), keeping the common path short.
        """
        dt = breaks[1:] - breaks[:-1]
        if not np.minimum.reduce(dt) > 0.0:
            self._check_values(breaks, coefs, x0)
        maps = self._polynomial_maps(coefs.shape[1] - 1)
        b, jumps, y_f, shift = self._particular_solution(maps, coefs, dt)
        nm = self._n_modes
        jumps_in_modes = (self._jumps_to_modes @ jumps if dt.size <= SMALL_PLAN_SEGMENTS
                          else _blocked_product(self._jumps_to_modes, jumps))
        chunks = self._chunk_weights(breaks)
        r, r_at_start = self._backward_unstable_pass(jumps_in_modes[nm:], chunks, breaks)
        q0 = maps['q0'] @ np.concatenate(
            (x0, y_f, coefs[0].ravel(), r_at_start.real, r_at_start.imag))
        q = self._forward_stable_pass(q0, jumps_in_modes[:nm], chunks, breaks)
        # Every input reaches q_n (through q_0 and the jumps), and a NaN or inf in any
        # mode makes the sum non-finite: one scalar test suffices.
        if not cmath.isfinite(np.add.reduce(q[:, -1])):
            self._raise_not_finite(breaks, coefs, x0, 'fast')
        return ZmpPlan(self, breaks, coefs, y_f, 'fast', (b, shift, q, r))

    def _particular_solution(self, maps: dict, coefs: np.ndarray, dt: np.ndarray
                             ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """
        Return b (eq. 37's polynomial part), its jumps g_j (eq. F2), y_d(t_f), the shift.

        b (8(k+1), n) holds b_{j,i} (rows i-major) for the raw coefficients; ybar_d's
        shift c_{j,0} - y_d(t_f) only moves b_{j,0}, by -shift = -b00 y_d(t_f).
        g_j = b_j(dt_j) - b_{j+1}(0) with b_n = 0 (nothing is driven after t_f); the
        shifts cancel for j < n-1.
        """
        n, k1 = coefs.shape[0], coefs.shape[1]
        c = coefs.reshape(n, 2 * k1).T                      # (2(k+1), n): c_{j,i} columns
        # Rows (i, l) of dt_j^i c_{j,l}, i-major: the particular solution is linear in them.
        rows = 2 * k1
        products = np.empty((k1 * rows, n))
        products[:rows] = c
        for i in range(1, k1):
            np.multiply(products[(i - 1) * rows:i * rows], dt,
                        out=products[i * rows:(i + 1) * rows])
        if n <= SMALL_PLAN_SEGMENTS:
            out = maps['b_end_last'] @ products
            last = out[8 * k1 + 8:, -1]
        else:
            out = _blocked_product(maps['b_end'], products)
            last = maps['last'] @ products[:, -1]
        y_f = last[:2].copy()                               # y_d(t_f) (eq. 6)
        b = out[:8 * k1]
        jumps = out[8 * k1:8 * k1 + 8]
        jumps[:, :-1] -= b[:8, 1:]
        jumps[:, -1] -= last[2:]
        return b, jumps, y_f, last[2:]

    def _chunk_weights(self, breaks: np.ndarray) -> _Chunks:
        """Return e^{lam (t_j - T_j)}, T_j the start of t_j's chunk (see _Chunks)."""
        t0 = breaks[0]
        if not breaks[-1] - t0 >= self._chunk_span:
            return _Chunks(np.exp(self._lam_col * (breaks - t0)), None, [])
        chunk = np.floor((breaks - t0) / self._chunk_span)
        start = t0 + self._chunk_span * chunk
        cuts = (np.flatnonzero(chunk[1:] != chunk[:-1]) + 1).tolist()
        return _Chunks(np.exp(self._lam_col * (breaks - start)), start, cuts)

    def _backward_unstable_pass(self, minus_jumps: np.ndarray, chunks: _Chunks,
                                breaks: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """
        Propagate s2's modes backward from s2(t_f) = 0 (eqs. 22, F3): r_j, e^{lam dt_0} r_0.

        On segment j the unstable modes are e^{-lam (t - t_{j+1})} r_j + p_j(t): r_j is
        referenced at the segment's end, so no factor grows.  Continuity at t_{j+1}
        gives r_j = e^{lam dt_{j+1}} r_{j+1} - g^u_j, r_{n-1} = -g^u_{n-1}, i.e.
        r_j e^{lam (t_{j+1} - T)} = sum_{m >= j} e^{lam (t_{m+1} - T)} (-g^u_m): a
        reversed cumulative sum per chunk (T its start), carried chunk to chunk.
        """
        weights_end = chunks.weights[:, 1:]                 # r_j lives at t_{j+1}
        weighted = minus_jumps * weights_end
        r = np.empty(weighted.shape, dtype=complex)
        n = r.shape[1]
        if not chunks.cuts:
            weighted[:, ::-1].cumsum(axis=1, out=r[:, ::-1])
            return r / weights_end, r[:, 0]                 # r[:, 0] = e^{lam dt_0} r_0
        # Chunks of r's index: one index before the breaks' chunks.
        starts = [cut - 1 for cut in chunks.cuts if cut > 1]
        bounds = list(zip([0] + starts, starts + [n]))
        ends = np.array([end for _, end in bounds[:-1]], dtype=int)
        # r_{e-1} gets e^{lam dt_e} r_e, in chunk weights: e^{lam (t_{e+1} - T_{e-1 chunk})}.
        carry = np.exp(self._lam_col * (breaks[ends + 1] - chunks.start[ends]))
        for index in range(len(bounds) - 1, -1, -1):
            s, e = bounds[index]
            if e < n:
                weighted[:, e - 1] += carry[:, index] * r[:, e]
            r_chunk = r[:, s:e]
            weighted[:, s:e][:, ::-1].cumsum(axis=1, out=r_chunk[:, ::-1])
            r_chunk /= weights_end[:, s:e]
        return r, np.exp(self._lam * (breaks[1] - breaks[0])) * r[:, 0]

    def _forward_stable_pass(self, q0: np.ndarray, jumps: np.ndarray, chunks: _Chunks,
                             breaks: np.ndarray) -> np.ndarray:
        """
        Propagate the COM's modes forward from x0 (eqs. 32, F4): q_j for j = 0..n.

        On segment j the stable modes are e^{lam (t - t_j)} q_j + p_j(t): q_j is
        referenced at the segment's start, so no factor grows.  Continuity at t_{j+1}
        gives q_{j+1} = e^{lam dt_j} q_j + g^s_j, i.e.
        q_j e^{-lam (t_j - T)} = q_0 e^{-lam (t_0 - T)} + sum_{m < j} e^{-lam (t_{m+1} - T)}
        g^s_m: a cumulative sum per chunk.  q_n is the closed-loop decay after t_f.
        """
        weights = chunks.weights
        weighted = np.empty(weights.shape, dtype=complex)
        weighted[:, 0] = q0
        np.divide(jumps, weights[:, 1:], out=weighted[:, 1:])
        q = np.empty(weights.shape, dtype=complex)
        if not chunks.cuts:
            weighted.cumsum(axis=1, out=q)
            q *= weights
            return q
        starts = np.array(chunks.cuts, dtype=int)
        # q_s gets e^{lam dt_{s-1}} q_{s-1}, in chunk weights: e^{lam (T_s - t_{s-1})}.
        carry = np.exp(self._lam_col * (chunks.start[starts] - breaks[starts - 1]))
        for index, (s, e) in enumerate(zip([0] + chunks.cuts, chunks.cuts + [q.shape[1]])):
            if s > 0:
                weighted[:, s] += carry[:, index - 1] * q[:, s - 1]
            q_chunk = q[:, s:e]
            weighted[:, s:e].cumsum(axis=1, out=q_chunk)
            q_chunk *= weights[:, s:e]
        return q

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
