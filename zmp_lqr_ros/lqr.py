"""
Closed-form ZMP tracking LQR (Tedrake, Kuindersma, Deits, Miura, Humanoids 2015).

The linear inverted pendulum x = [c; c_dot], u = c_ddot, y = C x + D u (eqs. 1-2)
tracks a piecewise polynomial ZMP reference y_d(t) with the infinite-horizon cost
(4).  S1 solves the algebraic Riccati equation (17) once per (height, Q, R); the
time-varying linear term s2 (eq. 22, backward) and the nominal COM (eq. 32,
forward) have closed forms per segment (eqs. 25, 37), computed here with the
corrected recursions of ../shared/reference/ERRATA.md.

Two solvers produce the same plan:

* the reference path (``method='reference'``): Algorithms 1 and 2 as printed in
  the errata, one ``scipy.linalg.expm`` per segment, evaluated with batched
  ``expm``;
* the fast path (``method='fast'``, the default whenever the eigenbasis is well
  conditioned): Az = [[A + B K1, -B R1^-1 B^T / 2], [0, A2]] is block upper
  triangular with A2 = -(A + B K1)^T, so with A + B K1 = V diag(lam) V^-1 and the
  Sylvester solution M of (A + B K1) M - M A2 = B R1^-1 B^T / 2 it diagonalises
  as Az = Z diag(lam, -lam) Z^-1, Z = [[V, M W], [0, W]], W = V^-T.  In these
  eight eigen-coordinates zeta = Z^-1 z every mode is a scalar ODE; the four
  stable ones are solved forward from x0, the four unstable ones (s2) backward
  from s2(t_f) = 0.  Both recursions over segments are elementwise first-order
  linear recurrences, evaluated for all segments at once as exponentially
  weighted cumulative sums, in time chunks short enough that no exponential
  leaves [e^-CHUNK_EXPONENT, e^CHUNK_EXPONENT].
"""

from typing import Tuple, Union

import numpy as np
from scipy.linalg import expm, solve_continuous_are, solve_sylvester

ArrayLike = Union[float, np.ndarray, list, tuple]

#: Largest |Re(rate)| * (time span) inside one cumulative-sum chunk of the fast path.
CHUNK_EXPONENT = 64.0
#: Largest condition number of Z (the eigenbasis of Az) for which the fast path is used.
MAX_EIGENBASIS_CONDITION = 1e6


def _check_spd(name: str, mat: ArrayLike) -> np.ndarray:
    """Return ``mat`` as a symmetric positive definite (2, 2) array or raise ValueError."""
    mat = np.array(mat, dtype=float)
    if mat.shape != (2, 2):
        raise ValueError('%s must have shape (2, 2), got %s' % (name, mat.shape))
    if not np.all(np.isfinite(mat)):
        raise ValueError('%s must be finite, got %s' % (name, mat.tolist()))
    scale = max(1.0, float(np.max(np.abs(mat))))
    if np.max(np.abs(mat - mat.T)) > 1e-12 * scale:
        raise ValueError('%s must be symmetric, got %s' % (name, mat.tolist()))
    mat = 0.5 * (mat + mat.T)
    if np.min(np.linalg.eigvalsh(mat)) <= 0.0:
        raise ValueError('%s must be positive definite, got %s' % (name, mat.tolist()))
    return mat


def _check_positive(name: str, value: float) -> float:
    """Return ``value`` as a finite float > 0 or raise ValueError."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError('%s must be a number, got %r' % (name, value)) from None
    if not np.isfinite(value) or value <= 0.0:
        raise ValueError('%s must be finite and > 0, got %r' % (name, value))
    return value


def _poly_map(lhs: np.ndarray, rhs: np.ndarray, degree: int) -> np.ndarray:
    """
    Map polynomial input coefficients to the particular solution's coefficients.

    For p(tau) = sum_i P_i tau^i solving p' = lhs p + rhs c(tau) with
    c(tau) = sum_i c_i tau^i: P_k = -lhs^-1 rhs c_k and
    P_i = lhs^-1 ((i+1) P_{i+1} - rhs c_i) (eq. 27 and Alg. 1, 2 as corrected).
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


class ZmpLqr:
    """
    Closed-form ZMP tracking LQR for one COM height and cost (Q, R).

    Everything that depends only on (com_height, Q, R, gravity) is computed here
    once: S1, K1, A2, B2, the eigendecompositions used by the fast path and the
    Sylvester coupling M.  ``solve`` never re-solves the Riccati equation.
    """

    def __init__(self, com_height: float, Q: ArrayLike, R: ArrayLike,
                 gravity: float = 9.81) -> None:
        self.com_height = _check_positive('com_height', com_height)
        self.gravity = _check_positive('gravity', gravity)
        self.Q = _check_spd('Q', Q)
        self.R = _check_spd('R', R)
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
        self._setup_eigenbasis()
        self._maps = {}

    def _setup_eigenbasis(self) -> None:
        """Diagonalise Az = Z diag(lam, -lam) Z^-1 (fast path, see module docstring)."""
        lam, V = np.linalg.eig(self.A_cl)
        self.eigenvalues = lam
        """Closed-loop eigenvalues lam of A + B K1 (A2 has -lam)."""
        try:
            V_inv = np.linalg.inv(V)
            M = solve_sylvester(self.A_cl, -self.A2, -self.B @ self.K_s2)
            self.M = M
            """Coupling M: (A + B K1) M - M A2 = -B K_s2, so xbar - M s2 is decoupled."""
            W = V_inv.T
            Z = np.block([[V, M @ W], [np.zeros((4, 4)), W]])
            Z_inv = np.block([[V_inv, -V_inv @ M], [np.zeros((4, 4)), V.T]])
            cond = np.linalg.norm(Z, 2) * np.linalg.norm(Z_inv, 2)
            residual = np.max(np.abs(Z @ np.diag(np.r_[lam, -lam]) @ Z_inv - self.Az))
            ok = (np.isfinite(cond) and cond < MAX_EIGENBASIS_CONDITION
                  and residual < 1e-9 * max(1.0, np.max(np.abs(self.Az))))
        except (np.linalg.LinAlgError, ValueError):
            cond, ok = np.inf, False
        self.eigenbasis_condition = float(cond)
        """Condition number of the eigenbasis Z of Az (fast path iff below the limit)."""
        self.fast_path_available = bool(ok)
        """True when solve() uses the eigen-coordinate fast path by default."""
        if not ok:
            return
        self._lam = lam
        self._rates = np.r_[lam, -lam]
        self._Z = Z
        self._V_inv = V_inv
        self._VinvMW = V_inv @ M @ W
        self._Bz_eig = Z_inv @ self.Bz
        self._span = CHUNK_EXPONENT / float(np.max(np.abs(lam.real)))

    def _poly_maps(self, degree: int) -> dict:
        """Return (cached) coefficient maps for polynomial references of ``degree``."""
        maps = self._maps.get(degree)
        if maps is None:
            maps = {
                'beta': _poly_map(self.A2, self.B2, degree),
                'b': _poly_map(self.Az, self.Bz, degree),
                'powers': np.arange(degree + 1),
            }
            if self.fast_path_available:
                eig = _poly_map(np.diag(self._rates), self._Bz_eig, degree)
                maps['eig_T'] = np.ascontiguousarray(eig.T)
                maps['eig_T0'] = np.ascontiguousarray(eig.T[:2])
            self._maps[degree] = maps
        return maps

    def solve(self, breaks: ArrayLike, coefs: ArrayLike, x0: ArrayLike,
              method: str = 'auto') -> 'ZmpPlan':
        """
        Solve for s2, k2 and the nominal COM of a piecewise polynomial ZMP reference.

        breaks: (n+1,) strictly increasing; coefs: (n, k+1, 2) with
        y_d(t) = sum_i coefs[j, i] (t - breaks[j])**i on [breaks[j], breaks[j+1]);
        x0: (4,) COM state [x, y, xd, yd] at breaks[0].  ``method`` is 'auto'
        (fast path if the eigenbasis is well conditioned), 'fast' or 'reference'.
        """
        breaks, coefs, x0 = self._validate(breaks, coefs, x0)
        if method == 'auto':
            method = 'fast' if self.fast_path_available else 'reference'
        if method == 'fast':
            if not self.fast_path_available:
                raise ValueError('fast path unavailable: eigenbasis condition %.3g'
                                 % self.eigenbasis_condition)
            return self._solve_fast(breaks, coefs, x0)
        if method == 'reference':
            return self._solve_reference(breaks, coefs, x0)
        raise ValueError("method must be 'auto', 'fast' or 'reference', got %r" % (method,))

    @staticmethod
    def _validate(breaks: ArrayLike, coefs: ArrayLike,
                  x0: ArrayLike) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Check shapes, finiteness and ordering of the solve() inputs."""
        try:
            breaks = np.asarray(breaks, dtype=float)
            coefs = np.asarray(coefs, dtype=float)
            x0 = np.asarray(x0, dtype=float)
        except (TypeError, ValueError) as err:
            raise ValueError('breaks, coefs and x0 must be numeric arrays: %s' % err) from None
        if coefs.ndim != 3 or coefs.shape[0] < 1 or coefs.shape[1] < 1 or coefs.shape[2] != 2:
            raise ValueError('coefs must have shape (n, k+1, 2) with n >= 1, got %s'
                             % (coefs.shape,))
        n = coefs.shape[0]
        if breaks.shape != (n + 1,):
            raise ValueError('breaks must have shape (%d,) for %d segments, got %s'
                             % (n + 1, n, breaks.shape))
        if x0.shape != (4,):
            raise ValueError('x0 must have shape (4,), got %s' % (x0.shape,))
        # One reduction per array; the element-wise check only runs if it fails.
        if not np.isfinite(breaks.sum() + x0.sum() + coefs.sum()):
            for name, arr in (('breaks', breaks), ('coefs', coefs), ('x0', x0)):
                if not np.all(np.isfinite(arr)):
                    raise ValueError('%s contains non-finite values' % name)
        if n > 0 and not (breaks[1:] - breaks[:-1]).min() > 0.0:
            raise ValueError('breaks must be strictly increasing')
        return breaks, coefs, x0

    # ------------------------------------------------------------------ fast path
    def _solve_fast(self, breaks: np.ndarray, coefs: np.ndarray,
                    x0: np.ndarray) -> 'ZmpPlan':
        """Eigen-coordinate solve: all segments at once (see module docstring)."""
        n, k1 = coefs.shape[0], coefs.shape[1]
        maps = self._poly_maps(k1 - 1)
        dt = breaks[1:] - breaks[:-1]
        dt_pow = dt[:, None] ** maps['powers']
        # y_d(t_f) (eq. 6): the reference is held there after t_f.
        y_f = dt_pow[-1] @ coefs[-1]
        # Eigen-coordinate coefficients P_{j,i} = Z^-1 b_{j,i} of ybar_d's particular
        # solution (eq. 37, b as corrected); only c_{j,0} is shifted by -y_d(t_f).
        P = np.zeros((n + 1, k1, 8), dtype=complex)
        P_flat = P[:n].reshape(n, k1 * 8)
        np.matmul(coefs.reshape(n, k1 * 2), maps['eig_T'], out=P_flat)
        P_flat -= y_f @ maps['eig_T0']
        # Jump g_j = p_j(dt_j) - P_{j+1,0} of the particular solution at t_{j+1}.
        g = np.einsum('ji,jim->jm', dt_pow, P[:n])
        g[:-1] -= P[1:n, 0]
        lam = self._lam
        span = self._span
        t0 = breaks[0]
        QR = np.empty((n + 1, 8), dtype=complex)
        QR[n, 4:] = 0.0
        # Unstable modes (s2, eq. 22; rates mu = -lam) backward from s2(t_f) = 0, with
        # the exponential referenced at the segment end: zeta_u = e^{mu (t - t_{j+1})} r_j
        # + p_j(tau), so r_j = e^{-mu dt_{j+1}} r_{j+1} - g_j, r_n = 0.
        t_end = breaks[1:]
        if breaks[-1] - t0 < span:
            ref_u = t0
            chunks_u = ((0, n),)
        else:
            ids = np.floor((t_end - t0) / span)
            ref_u = t0 + span * ids
            cuts = (np.flatnonzero(ids[1:] != ids[:-1]) + 1).tolist()
            chunks_u = tuple(zip([0] + cuts, cuts + [n]))
        # mu = -lam: prefactor e^{mu (t_{j+1} - T)} = e^{-lam (t_{j+1} - T)}.
        grow_u = np.exp(np.multiply.outer(t_end - ref_u, -lam))
        weighted = g[:, 4:] / -grow_u
        r = QR[:n, 4:]
        for s, e in reversed(chunks_u):
            if e < n:
                # r_{e-1} = e^{-mu dt_e} r_e - g_{e-1}: carry r_e into chunk [s, e).
                ref = ref_u if np.ndim(ref_u) == 0 else ref_u[e - 1]
                weighted[e - 1] += np.exp(lam * (t_end[e] - ref)) * r[e]
            np.cumsum(weighted[s:e][::-1], axis=0, out=r[s:e][::-1])
            r[s:e] *= grow_u[s:e]
        # zeta_u(t0) = e^{-mu dt_0} r_0 + P_{0,0} gives s2(t0) = W zeta_u(t0).
        eps0 = np.exp(lam * dt[0]) * r[0] + P[0, 0, 4:]
        # Stable modes (xbar - M s2, eq. 32) forward from zeta_s(t0) = V^-1 xbar0 - V^-1 M s2_0:
        # q_{j+1} = e^{lam dt_j} q_j + g_j, q_j the homogeneous coefficient on segment j.
        xbar0 = x0.copy()
        xbar0[:2] -= y_f
        q0 = self._V_inv @ xbar0 - self._VinvMW @ eps0 - P[0, 0, :4]
        if breaks[-1] - t0 < span:
            ref_s = t0
            chunks_s = ((0, n + 1),)
        else:
            ids = np.floor((breaks - t0) / span)
            ref_s = t0 + span * ids
            cuts = (np.flatnonzero(ids[1:] != ids[:-1]) + 1).tolist()
            chunks_s = tuple(zip([0] + cuts, cuts + [n + 1]))
        decay_s = np.exp(np.multiply.outer(breaks - ref_s, lam))
        weighted = np.empty((n + 1, 4), dtype=complex)
        weighted[0] = q0
        np.divide(g[:, :4], decay_s[1:], out=weighted[1:])
        q = QR[:, :4]
        for s, e in chunks_s:
            if s > 0:
                # q_s = e^{lam dt_{s-1}} q_{s-1} + g_{s-1}: carry q_{s-1} into chunk [s, e).
                weighted[s] += np.exp(lam * (ref_s[s] - breaks[s - 1])) * q[s - 1]
            np.cumsum(weighted[s:e], axis=0, out=q[s:e])
            q[s:e] *= decay_s[s:e]
        return ZmpPlan(self, breaks, coefs, y_f, 'fast', (P, QR))

    # ------------------------------------------------------------- reference path
    def _solve_reference(self, breaks: np.ndarray, coefs: np.ndarray,
                         x0: np.ndarray) -> 'ZmpPlan':
        """Algorithms 1 and 2 (as corrected in the errata), one expm per segment."""
        n, k1 = coefs.shape[0], coefs.shape[1]
        k = k1 - 1
        maps = self._poly_maps(k)
        dt = np.diff(breaks)
        y_f = np.polynomial.polynomial.polyval(dt[-1], coefs[-1])
        cbar = coefs.copy()
        cbar[:, 0] -= y_f                                  # ybar_d coefficients (eq. 6)
        # Alg. 1: beta_{j,i} (eq. 27 corrected) for all segments.
        beta = (cbar.reshape(n, -1) @ maps['beta'].T).reshape(n, k1, 4)
        alpha = np.zeros((n, 4))
        nxt = np.zeros(4)                                  # alpha_{j+1} + beta_{j+1,0}
        for j in range(n - 1, -1, -1):
            tail = np.polynomial.polynomial.polyval(dt[j], beta[j])   # sum_i beta dt^i
            alpha[j] = expm(-self.A2 * dt[j]) @ (nxt - tail)
            nxt = alpha[j] + beta[j, 0]
        # Alg. 2: b_{j,i}, a_j, forward xbar(t_j).
        b = np.zeros((n + 1, k1, 8))
        b[:n] = (cbar.reshape(n, -1) @ maps['b'].T).reshape(n, k1, 8)
        a = np.zeros((n + 1, 8))
        xbar = x0.copy()
        xbar[:2] -= y_f
        for j in range(n):
            a[j, :4] = xbar - b[j, 0, :4]
            a[j, 4:] = alpha[j]
            zend = expm(self.Az * dt[j]) @ a[j] + np.polynomial.polynomial.polyval(
                dt[j], b[j])
            xbar = zend[:4]
        a[n, :4] = xbar                                    # closed-loop decay after t_f
        return ZmpPlan(self, breaks, coefs, y_f, 'reference', (alpha, beta, a, b))


class ZmpPlan:
    """
    Result of ZmpLqr.solve: s2, k2, the nominal COM and the policy, at any time.

    Times may be scalars (results (d,)) or arrays of m times (results (m, d)).
    Times before breaks[0] are clamped to breaks[0]; after t_final the reference
    is held at zmp_final, s2 = k2 = 0 and the COM follows the closed loop
    xbar(t) = exp((A + B K1)(t - t_f)) xbar(t_f) exactly.
    """

    def __init__(self, lqr: ZmpLqr, breaks: np.ndarray, coefs: np.ndarray,
                 zmp_final: np.ndarray, method: str, data: tuple) -> None:
        self.lqr = lqr
        self.breaks = breaks
        """Segment boundaries t_0 < ... < t_n."""
        self.coefs = coefs
        """Reference coefficients (n, k+1, 2) relative to each segment start."""
        self.zmp_final = zmp_final
        """y_d(t_f), where the reference is held after t_final (eq. 6)."""
        self.t_final = float(breaks[-1])
        """t_f = breaks[-1]."""
        self.method = method
        """'fast' (eigen-coordinates) or 'reference' (Algorithms 1, 2 with expm)."""
        self._data = data

    # ---------------------------------------------------------------- evaluation
    def _locate(self, t: ArrayLike) -> Tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """Return (times, segment index 0..n with n = after t_f, tau, scalar?)."""
        t = np.asarray(t, dtype=float)
        scalar = t.ndim == 0
        t = np.atleast_1d(t)
        if t.ndim != 1:
            raise ValueError('t must be a scalar or a 1-D array, got shape %s' % (t.shape,))
        if not np.all(np.isfinite(t)):
            raise ValueError('t contains non-finite values')
        t = np.maximum(t, self.breaks[0])
        j = np.searchsorted(self.breaks, t, side='right') - 1
        return t, j, t - self.breaks[j], scalar

    def _z(self, t: ArrayLike) -> Tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """Return (xbar (m, 4), s2 (m, 4), ybar_d (m, 2), scalar?) at times t."""
        t, j, tau, scalar = self._locate(t)
        n = self.coefs.shape[0]
        k1 = self.coefs.shape[1]
        inside = j < n
        jc = np.minimum(j, n - 1)
        tau_pow = tau[:, None] ** np.arange(k1)
        ybar = np.einsum('mi,mid->md', tau_pow, self.coefs[jc]) - self.zmp_final
        ybar[~inside] = 0.0
        if self.method == 'fast':
            P, QR = self._data
            lqr = self.lqr
            t_next = np.append(self.breaks[1:], self.breaks[-1])
            arg = np.empty((t.size, 8), dtype=complex)
            arg[:, :4] = np.multiply.outer(tau, lqr._lam)
            arg[:, 4:] = np.multiply.outer(np.minimum(t - t_next[j], 0.0), -lqr._lam)
            zeta = np.exp(arg) * QR[j] + np.einsum('mi,mik->mk', tau_pow, P[j])
            z = (zeta @ lqr._Z.T).real
        else:
            alpha, beta, a, b = self._data
            lqr = self.lqr
            z = np.zeros((t.size, 8))
            if np.any(inside):
                ti = tau[inside]
                E = expm(lqr.Az[None] * ti[:, None, None])
                z[inside] = (np.einsum('mrc,mc->mr', E, a[j[inside]])
                             + np.einsum('mi,mik->mk', tau_pow[inside], b[j[inside]]))
            if not np.all(inside):
                E = expm(lqr.A_cl[None] * tau[~inside][:, None, None])
                z[~inside, :4] = np.einsum('mrc,c->mr', E, a[n, :4])
        return z[:, :4], z[:, 4:], ybar, scalar

    @staticmethod
    def _out(values: np.ndarray, scalar: bool) -> np.ndarray:
        """Return (d,) for a scalar query, else (m, d)."""
        return values[0] if scalar else values

    def com(self, t: ArrayLike) -> np.ndarray:
        """Nominal COM position (eq. 37 top, shifted back by y_d(t_f)), (m, 2)."""
        xbar, _, _, scalar = self._z(t)
        return self._out(xbar[:, :2] + self.zmp_final, scalar)

    def com_velocity(self, t: ArrayLike) -> np.ndarray:
        """Nominal COM velocity (eq. 37 top), (m, 2)."""
        xbar, _, _, scalar = self._z(t)
        return self._out(xbar[:, 2:], scalar)

    def com_acceleration(self, t: ArrayLike) -> np.ndarray:
        """Nominal COM acceleration u = K1 xbar + k2 (eq. 20), (m, 2)."""
        xbar, s2, ybar, scalar = self._z(t)
        lqr = self.lqr
        u = xbar @ lqr.K1.T + s2 @ lqr.K_s2.T + ybar @ lqr.K_y.T
        return self._out(u, scalar)

    def com_state(self, t: ArrayLike) -> np.ndarray:
        """Nominal COM state [x, y, xd, yd], (m, 4)."""
        xbar, _, _, scalar = self._z(t)
        xbar[:, :2] += self.zmp_final
        return self._out(xbar, scalar)

    def s2(self, t: ArrayLike) -> np.ndarray:
        """Linear cost-to-go term s2 of eqs. 22 and 25, (m, 4)."""
        _, s2, _, scalar = self._z(t)
        return self._out(s2, scalar)

    def k2(self, t: ArrayLike) -> np.ndarray:
        """Feedforward k2 = -R1^-1 (B^T s2 / 2 - D Q ybar_d) (eq. 21), (m, 2)."""
        _, s2, ybar, scalar = self._z(t)
        lqr = self.lqr
        return self._out(s2 @ lqr.K_s2.T + ybar @ lqr.K_y.T, scalar)

    def control(self, t: ArrayLike, x: ArrayLike) -> np.ndarray:
        """Optimal policy u = K1 (x - [y_f; 0]) + k2(t) (eq. 20) for states x (4,) or (m, 4)."""
        x = np.asarray(x, dtype=float)
        if x.shape[-1:] != (4,) or x.ndim > 2:
            raise ValueError('x must have shape (4,) or (m, 4), got %s' % (x.shape,))
        xbar = x.copy()
        xbar[..., :2] -= self.zmp_final
        return xbar @ self.lqr.K1.T + self.k2(t)

    def zmp(self, t: ArrayLike, derivative: int = 0) -> np.ndarray:
        """Desired ZMP y_d(t) or its ``derivative``-th time derivative (eq. 3), (m, 2)."""
        if int(derivative) != derivative or derivative < 0:
            raise ValueError('derivative must be an integer >= 0, got %r' % (derivative,))
        derivative = int(derivative)
        t, j, tau, scalar = self._locate(t)
        n, k1 = self.coefs.shape[0], self.coefs.shape[1]
        inside = j < n
        jc = np.minimum(j, n - 1)
        out = np.zeros((t.size, 2))
        if derivative < k1:
            i = np.arange(derivative, k1)
            factor = np.ones(i.size)
            for d in range(derivative):
                factor *= i - d
            tau_pow = tau[:, None] ** (i - derivative) * factor
            out = np.einsum('mi,mid->md', tau_pow, self.coefs[jc][:, derivative:])
        out[~inside] = self.zmp_final if derivative == 0 else 0.0
        return self._out(out, scalar)

    # ------------------------------------------------------- segment parameters
    @property
    def alpha(self) -> np.ndarray:
        """alpha_j of eq. 25 (s2's exponential coefficient at each t_j), (n, 4)."""
        if self.method == 'reference':
            return self._data[0]
        P, QR = self._data
        lam = self.lqr._lam
        dt = np.diff(self.breaks)
        n = dt.size
        eps = np.exp(np.multiply.outer(dt, lam)) * QR[:n, 4:]
        return (eps @ self.lqr._Z[4:, 4:].T).real

    @property
    def beta(self) -> np.ndarray:
        """beta_{j,i} of eq. 25 (s2's polynomial coefficients), (n, k+1, 4)."""
        if self.method == 'reference':
            return self._data[1]
        n, k1 = self.coefs.shape[0], self.coefs.shape[1]
        cbar = self.coefs.copy()
        cbar[:, 0] -= self.zmp_final
        return (cbar.reshape(n, -1) @ self.lqr._poly_maps(k1 - 1)['beta'].T).reshape(n, k1, 4)

    @property
    def gamma(self) -> np.ndarray:
        """gamma_{j,i} of eqs. 28-29 (k2's polynomial coefficients), (n, k+1, 2)."""
        cbar = self.coefs.copy()
        cbar[:, 0] -= self.zmp_final
        return cbar @ self.lqr.K_y.T + self.beta @ self.lqr.K_s2.T
