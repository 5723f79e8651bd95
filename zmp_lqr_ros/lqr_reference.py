"""
The reference path of ZmpLqr: Algorithms 1 and 2, corrected (doc/derivation.md, R1-R4).

Exact for segments of any length and for any closed loop (no eigenvectors):
s2's exponential is referenced at each segment's end and the COM is decoupled
from s2 by M (eq. D1), so every exponential is of the Hurwitz A + B K1 at a
non-negative time.  One ``scipy.linalg.expm`` per distinct segment duration;
queries use ``BatchedExpm``.  Also what both paths use: the particular
solutions' coefficient map (eq. 27 corrected) and a blocked matrix product.
A mixin of ZmpLqr.  Pure: numpy and scipy.
"""

import numpy as np
from scipy.linalg import expm

from zmp_lqr_ros.polynomials import segment_values
from zmp_lqr_ros.zmp_plan import ZmpPlan

#: Degree-13 Pade coefficients and their 1-norm bound (Higham 2005, as in scipy's expm).
PADE13 = np.array([64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                   1187353796428800.0, 129060195264000.0, 10559470521600.0,
                   670442572800.0, 33522128640.0, 1323241920.0, 40840800.0,
                   960960.0, 16380.0, 182.0, 1.0])
THETA13 = 5.371920351148152
#: Largest rows * inner * columns per matrix product: bigger products make OpenBLAS
#: start threads, which for these skinny products is much slower on a busy machine.
BLAS_BLOCK_ELEMENTS = 1 << 17


def blocked_product(mat: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Return mat @ cols for a small real ``mat`` and a wide real ``cols``, in column blocks."""
    n = cols.shape[1]
    block = max(64, BLAS_BLOCK_ELEMENTS // (mat.shape[0] * mat.shape[1]))
    if n <= block:
        return mat @ cols
    out = np.empty((mat.shape[0], n))
    for s in range(0, n, block):
        np.matmul(mat, cols[:, s:s + block], out=out[:, s:s + block])
    return out


class BatchedExpm:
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


def particular_solution_map(lhs: np.ndarray, rhs: np.ndarray, degree: int) -> np.ndarray:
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


class ReferencePathMixin:
    """ZmpLqr's expm-based solve (needs A_cl, M, _polynomial_maps of ZmpLqr)."""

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
        beta = blocked_product(maps['beta'], c_cols).T.reshape(n, k1, 4)   # eq. 27
        b = blocked_product(maps['b'], c_cols).T.reshape(n, k1, 8)         # Alg. 2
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
