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
  the errata, one ``scipy.linalg.expm`` per segment duration; queries use a
  batched scaling-and-squaring exponential (no Python loop per query time);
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

import cmath
from typing import NamedTuple, Tuple, Union

import numpy as np
from scipy.linalg import expm, solve_continuous_are, solve_sylvester

ArrayLike = Union[float, np.ndarray, list, tuple]

#: Largest |Re(rate)| * (time span) inside one cumulative-sum chunk of the fast path.
CHUNK_EXPONENT = 200.0
#: Largest rows * inner * columns per matrix product: bigger products make OpenBLAS
#: start threads, which for these skinny products is much slower on a busy machine.
WIDE_BLOCK = 1 << 17
#: Largest condition number of Z (the eigenbasis of Az) for which the fast path is used.
MAX_EIGENBASIS_CONDITION = 1e6
#: Degree-13 Pade coefficients and their 1-norm bound (Higham 2005, as in scipy's expm).
PADE13 = np.array([64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                   1187353796428800.0, 129060195264000.0, 10559470521600.0,
                   670442572800.0, 33522128640.0, 1323241920.0, 40840800.0,
                   960960.0, 16380.0, 182.0, 1.0])
THETA13 = 5.371920351148152


def _wide(mat: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Return mat @ cols for a small ``mat`` and a wide ``cols``, in column blocks."""
    n = cols.shape[1]
    if n > 256 and np.iscomplexobj(mat) and not np.iscomplexobj(cols):
        # complex @ real: two real products (numpy's mixed product avoids BLAS).
        out = np.empty((mat.shape[0], n), dtype=complex)
        out.real = _wide(np.ascontiguousarray(mat.real), cols)
        out.imag = _wide(np.ascontiguousarray(mat.imag), cols)
        return out
    block = max(64, WIDE_BLOCK // (mat.shape[0] * mat.shape[1]))
    if n <= block:
        return mat @ cols
    out = np.empty((mat.shape[0], n), dtype=np.result_type(mat, cols))
    for s in range(0, n, block):
        out[:, s:s + block] = mat @ cols[:, s:s + block]
    return out


class _ScaledExpm:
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
        self._expm_z = _ScaledExpm(self.Az)
        self._expm_cl = _ScaledExpm(self.A_cl)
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
        # Real A_cl: eigenvalues come in exact conjugate pairs with conjugate
        # eigenvectors, so only one mode per pair is propagated (weight 2 in
        # z = Re(Z zeta)).  Without exact pairing every mode is kept (weight 1).
        sel, weight = [], []
        i = 0
        while i < 4:
            if (lam[i].imag > 0 and i + 1 < 4 and lam[i + 1] == np.conj(lam[i])
                    and np.array_equal(V[:, i + 1], np.conj(V[:, i]))):
                sel.append(i)
                weight.append(2.0)
                i += 2
            elif lam[i].imag == 0:
                sel.append(i)
                weight.append(1.0)
                i += 1
            else:
                sel, weight = list(range(4)), [1.0] * 4
                break
        sel, weight = np.array(sel), np.array(weight)
        nm = sel.size
        modes = np.r_[sel, sel + 4]
        self._lam = lam[sel]
        self._lam_col = lam[sel][:, None]
        self._n_modes = nm
        Zw = Z[:, modes] * np.r_[weight, weight]
        self._Zw = Zw                                   # z = Re(Zw zeta), zeta selected
        Zs = Z_inv[modes]                                 # zeta = Zs z
        # Unstable rows negated: the backward sums then need no extra sign flip.
        self._Zs_g = np.vstack([Zs[:nm], -Zs[nm:]])
        self._Zs = Zs
        # Re(W_w eps) = L eps.view(float) for complex eps (interleaved re, im).
        Ww = Zw[4:, nm:]
        L = np.empty((4, 2 * nm))
        L[:, 0::2], L[:, 1::2] = Ww.real, -Ww.imag
        self._s2_from_eps = L
        self._span = CHUNK_EXPONENT / float(np.max(np.abs(lam.real)))

    def _poly_maps(self, degree: int) -> dict:
        """Return (cached) coefficient maps for polynomial references of ``degree``."""
        maps = self._maps.get(degree)
        if maps is None:
            k1 = degree + 1
            b_map = _poly_map(self.Az, self.Bz, degree)
            maps = {
                'beta': _poly_map(self.A2, self.B2, degree),
                'b': b_map,
                'b00': b_map[:8, :2].copy(),
                'powers': np.arange(k1)[:, None],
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
                nm = self._n_modes
                Zs, L = self._Zs, self._s2_from_eps
                Zx, Zv = Zs[:nm, :4], Zs[:nm, 4:]
                b0_map, b00 = b_map[:8], maps['b00']
                # zeta_s(t0) - P_{0,0} as a linear map of [x0; y_f; c_0; Re, Im of
                # e^{lam dt_0} r_0], through
                # zeta_u(t0) = e^{lam dt_0} r_0 + Zs_u (b_{0,0} - b00 y_f),
                # zeta_s(t0) = Zs_s [x0 - (y_f, 0); W zeta_u(t0)].
                K = Zv @ L

                def floats(mat):
                    out = np.empty((2 * mat.shape[0], mat.shape[1]))
                    out[0::2], out[1::2] = mat.real, mat.imag
                    return out
                maps['q0'] = np.hstack([
                    Zx,
                    -Zx[:, :2] + Zs[:nm] @ b00 - K @ floats(Zs[nm:] @ b00),
                    K @ floats(Zs[nm:] @ b0_map) - Zs[:nm] @ b0_map,
                    K[:, 0::2], K[:, 1::2],
                ])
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
        breaks, coefs, x0 = self._check_shapes(breaks, coefs, x0)
        if method == 'auto':
            method = 'fast' if self.fast_path_available else 'reference'
        if method == 'fast':
            if not self.fast_path_available:
                raise ValueError('fast path unavailable: eigenbasis condition %.3g'
                                 % self.eigenbasis_condition)
            return self._solve_fast(breaks, coefs, x0)
        if method == 'reference':
            self._check_values(breaks, coefs, x0)
            if not np.min(np.diff(breaks)) > 0.0:
                raise ValueError('breaks must be strictly increasing')
            return self._solve_reference(breaks, coefs, x0)
        raise ValueError("method must be 'auto', 'fast' or 'reference', got %r" % (method,))

    @staticmethod
    def _check_shapes(breaks: ArrayLike, coefs: ArrayLike,
                      x0: ArrayLike) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Convert the solve() inputs to float arrays and check their shapes."""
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
        """Raise ValueError naming the first input that holds a non-finite value."""
        for name, arr in (('breaks', breaks), ('coefs', coefs), ('x0', x0)):
            if not np.all(np.isfinite(arr)):
                raise ValueError('%s contains non-finite values' % name)

    # ------------------------------------------------------------------ fast path
    def _solve_fast(self, breaks: np.ndarray, coefs: np.ndarray,
                    x0: np.ndarray) -> 'ZmpPlan':
        """
        Eigen-coordinate solve, all segments at once (see the module docstring).

        Arrays are laid out (component, segment) so that every product is a small
        matrix times a wide one.  Non-finite inputs are detected at the end (they
        reach the last forward coefficient), keeping the common path short.
        """
        n, k1 = coefs.shape[0], coefs.shape[1]
        maps = self._poly_maps(k1 - 1)
        nm = self._n_modes
        dt = breaks[1:] - breaks[:-1]
        if not dt.min() > 0.0:
            self._check_values(breaks, coefs, x0)
            raise ValueError('breaks must be strictly increasing')
        c = coefs.reshape(n, 2 * k1).T                      # (2(k+1), n): c_{j,i} columns
        dt_pow = np.empty((k1, n))                          # (k+1, n): dt_j^i
        dt_pow[0] = 1.0
        if k1 > 1:
            dt_pow[1] = dt
            for i in range(2, k1):
                np.multiply(dt_pow[i - 1], dt, out=dt_pow[i])
        # b_{j,i} of eq. 37 (errata: top rows xbar, bottom rows beta) for the raw c;
        # ybar_d's shift c_{j,0} - y_d(t_f) only moves b_{j,0}, by -shift.
        U = np.multiply(dt_pow[:, None, :], c[None], order='C')  # dt_j^i c_{j,l}
        U2 = U.reshape(2 * k1 * k1, n)
        if n <= 256:
            # Small n: the extra rows [y_d(t_f); b00 y_d(t_f)] cost less than a call.
            R = maps['b_end_last'] @ U2
            last = R[8 * k1 + 8:, -1]
        else:
            R = _wide(maps['b_end'], U2)
            last = maps['last'] @ U2[:, -1]
        y_f = last[:2]                                      # y_d(t_f) (eq. 6)
        b = R[:8 * k1]                                      # (8(k+1), n)
        # Jump of the particular solution at t_{j+1}: g_j = b_j(dt_j) - b_{j+1,0}, with
        # b_{n,0} = 0 (nothing is driven after t_f); the shifts cancel for j < n-1.
        g = R[8 * k1:8 * k1 + 8]
        g[:, :-1] -= b[:8, 1:]
        g[:, -1] -= last[2:]
        gz = self._Zs_g @ g if n <= 256 else _wide(self._Zs_g, g)   # eigen-coords, unstable -g
        # e^{lam (t_j - T_j)}, T_j the start of t_j's time chunk.
        t0 = breaks[0]
        single = breaks[-1] - t0 < self._span
        if single:
            E = np.exp(self._lam_col * (breaks - t0 if t0 else breaks))
        else:
            ids = np.floor((breaks - t0) / self._span)
            ref = t0 + self._span * ids
            E = np.exp(self._lam_col * (breaks - ref))
            cuts = (np.flatnonzero(ids[1:] != ids[:-1]) + 1).tolist()
        E1 = E[:, 1:]
        q = np.empty((nm, n + 1), dtype=complex)
        r = np.empty((nm, n), dtype=complex)
        # Unstable modes (s2, eq. 22; rate -lam) backward from s2(t_f) = 0, referenced at
        # the segment end: zeta_u = e^{-lam (t - t_{j+1})} r_j + p_j(tau), hence
        # r_j = e^{lam dt_{j+1}} r_{j+1} - g_j = -sum_{m >= j} e^{lam (t_{m+1} - t_{j+1})} g_m.
        weighted = gz[nm:] * E1
        if single:
            weighted[:, ::-1].cumsum(axis=1, out=r[:, ::-1])
            er0 = r[:, 0]               # = e^{lam dt_0} r_0 before the division below
            v = np.concatenate((x0, y_f, c[:, 0], er0.real, er0.imag))
            r /= E1
        else:
            # r_j lives at t_{j+1}: its chunks start one index before the breaks' ones.
            starts = [c - 1 for c in cuts if c > 1]
            bounds = list(zip([0] + starts, starts + [n]))
            ends = np.array([e for _, e in bounds[:-1]], dtype=int)
            # carry r_e into [s, e): r_{e-1} += e^{lam dt_e} r_e (times the chunk weight)
            carry = np.exp(self._lam_col * (breaks[ends + 1] - ref[ends]))
            for ci in range(len(bounds) - 1, -1, -1):
                s, e = bounds[ci]
                if e < n:
                    weighted[:, e - 1] += carry[:, ci] * r[:, e]
                r_se = r[:, s:e]
                weighted[:, s:e][:, ::-1].cumsum(axis=1, out=r_se[:, ::-1])
                r_se /= E1[:, s:e]
            er0 = np.exp(self._lam * dt[0]) * r[:, 0]
            v = np.concatenate((x0, y_f, c[:, 0], er0.real, er0.imag))
        # Stable modes (xbar - M s2, eq. 32) start at zeta_s(t0) = [Z^-1 z(t0)]_s, with
        # s2(t0) = W zeta_u(t0), zeta_u(t0) = e^{lam dt_0} r_0 + P_{0,0} (folded in maps['q0']).
        weighted = np.empty((nm, n + 1), dtype=complex)
        weighted[:, 0] = maps['q0'] @ v
        # Forward: q_{j+1} = e^{lam dt_j} q_j + g_j, q_j the coefficient of e^{lam tau} on
        # segment j (q_n: the closed-loop decay after t_f), as a weighted cumulative sum.
        np.divide(gz[:nm], E1, out=weighted[:, 1:])
        if single:
            weighted.cumsum(axis=1, out=q)
            q *= E
        else:
            starts = np.array(cuts, dtype=int)
            # carry q_{s-1} into [s, e): q_s += e^{lam dt_{s-1}} q_{s-1} (times the weight)
            carry = np.exp(self._lam_col * (ref[starts] - breaks[starts - 1]))
            for ci, (s, e) in enumerate(zip([0] + cuts, cuts + [n + 1])):
                if s > 0:
                    weighted[:, s] += carry[:, ci - 1] * q[:, s - 1]
                q_se = q[:, s:e]
                weighted[:, s:e].cumsum(axis=1, out=q_se)
                q_se *= E[:, s:e]
        # Every input reaches q_n: one scalar test catches non-finite data or overflow
        if not cmath.isfinite(q[0, n]):   # NaN/inf reach every entry of q_n
            self._check_values(breaks, coefs, x0)
            raise ValueError('the solution overflowed: reference or x0 too large')
        return ZmpPlan(self, breaks, coefs, y_f, 'fast', (b, q, r))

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
        c_cols = cbar.reshape(n, -1).T
        beta = _wide(maps['beta'], c_cols).T.reshape(n, k1, 4)
        exp_cache = {}      # segments of equal duration share their matrix exponentials

        def exps(dt_j):
            if dt_j not in exp_cache:
                exp_cache[dt_j] = (expm(-self.A2 * dt_j), expm(self.Az * dt_j))
            return exp_cache[dt_j]
        alpha = np.zeros((n, 4))
        nxt = np.zeros(4)                                  # alpha_{j+1} + beta_{j+1,0}
        for j in range(n - 1, -1, -1):
            tail = np.polynomial.polynomial.polyval(dt[j], beta[j])   # sum_i beta dt^i
            alpha[j] = exps(dt[j])[0] @ (nxt - tail)
            nxt = alpha[j] + beta[j, 0]
        # Alg. 2: b_{j,i}, a_j, forward xbar(t_j).
        b = np.zeros((n + 1, k1, 8))
        b[:n] = _wide(maps['b'], c_cols).T.reshape(n, k1, 8)
        a = np.zeros((n + 1, 8))
        xbar = x0.copy()
        xbar[:2] -= y_f
        for j in range(n):
            a[j, :4] = xbar - b[j, 0, :4]
            a[j, 4:] = alpha[j]
            zend = exps(dt[j])[1] @ a[j] + np.polynomial.polynomial.polyval(dt[j], b[j])
            xbar = zend[:4]
        a[n, :4] = xbar                                    # closed-loop decay after t_f
        return ZmpPlan(self, breaks, coefs, y_f, 'reference', (alpha, beta, a, b))


class PlanSamples(NamedTuple):
    """A plan at m query times (ZmpPlan.evaluate); each field (m, d), or (d,) for a scalar."""

    com: np.ndarray
    com_velocity: np.ndarray
    com_acceleration: np.ndarray
    zmp: np.ndarray
    s2: np.ndarray
    k2: np.ndarray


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
            b, q, r = self._data
            lqr = self.lqr
            shift = lqr._poly_maps(k1 - 1)['b00'] @ self.zmp_final
            nm = lqr._n_modes
            t_next = np.append(self.breaks[1:], self.breaks[-1])
            arg = np.empty((2 * nm, t.size), dtype=complex)
            arg[:nm] = lqr._lam_col * tau
            arg[nm:] = -lqr._lam_col * np.minimum(t - t_next[j], 0.0)
            coef = np.empty((2 * nm, t.size), dtype=complex)
            coef[:nm] = q[:, j]
            coef[nm:] = r[:, jc]
            coef[nm:, ~inside] = 0.0                        # s2 = 0 after t_f
            zt = (lqr._Zw @ (np.exp(arg) * coef)).real      # (8, m)
            b3 = b.reshape(k1, 8, n)
            poly = b3[0][:, jc] - shift[:, None]
            for i in range(1, k1):
                poly += tau ** i * b3[i][:, jc]
            poly[:, ~inside] = 0.0
            zt += poly
            z = zt.T
        else:
            alpha, beta, a, b = self._data
            lqr = self.lqr
            z = np.zeros((t.size, 8))
            if np.any(inside):
                E = lqr._expm_z(tau[inside])
                z[inside] = (np.einsum('mrc,mc->mr', E, a[j[inside]])
                             + np.einsum('mi,mik->mk', tau_pow[inside], b[j[inside]]))
            if not np.all(inside):
                E = lqr._expm_cl(tau[~inside])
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
        return self._out(xbar @ self.lqr.K1.T + self._k2(s2, ybar), scalar)

    def com_state(self, t: ArrayLike) -> np.ndarray:
        """Nominal COM state [x, y, xd, yd], (m, 4)."""
        xbar, _, _, scalar = self._z(t)
        xbar[:, :2] += self.zmp_final
        return self._out(xbar, scalar)

    def evaluate(self, t: ArrayLike) -> PlanSamples:
        """Return COM, COM velocity, u (eq. 20), y_d, s2 and k2 at t from one closed-form pass."""
        xbar, s2, ybar, scalar = self._z(t)
        k2 = self._k2(s2, ybar)
        u = xbar @ self.lqr.K1.T + k2
        out = [xbar[:, :2] + self.zmp_final, xbar[:, 2:], u, ybar + self.zmp_final, s2, k2]
        return PlanSamples(*(self._out(v, scalar) for v in out))

    def s2(self, t: ArrayLike) -> np.ndarray:
        """Linear cost-to-go term s2 of eqs. 22 and 25, (m, 4)."""
        _, s2, _, scalar = self._z(t)
        return self._out(s2, scalar)

    def k2(self, t: ArrayLike) -> np.ndarray:
        """Feedforward k2 = -R1^-1 (B^T s2 / 2 - D Q ybar_d) (eq. 21), (m, 2)."""
        _, s2, ybar, scalar = self._z(t)
        return self._out(self._k2(s2, ybar), scalar)

    def _k2(self, s2: np.ndarray, ybar: np.ndarray) -> np.ndarray:
        """k2 = -R1^-1 (B^T s2 / 2 - D Q ybar_d) (eq. 21) from s2 and ybar_d rows."""
        return s2 @ self.lqr.K_s2.T + ybar @ self.lqr.K_y.T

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
        r = self._data[2]
        lqr = self.lqr
        nm = lqr._n_modes
        eps = np.exp(lqr._lam_col * np.diff(self.breaks)) * r
        return (lqr._Zw[4:, nm:] @ eps).real.T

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
