"""
The fast path of ZmpLqr (doc/derivation.md, "The fast path", eqs. F1-F5).

Az = Z diag(lam, -lam) Z^-1 is diagonalised once; in those eigen-coordinates
the unstable modes (s2) obey a backward first-order recurrence over the
segments and the stable ones (the COM) a forward one.  Each pass is one unit
bidiagonal triangular solve per distinct eigenvalue (LAPACK ``ztbtrs``, compiled:
no Python loop over segments, no chunks), with coefficients e^{lam dt_j} of
modulus below 1, so nothing grows for plans or segments of any length.  A mixin
of ZmpLqr: it reads the paper's matrices of lqr.py.  Pure: numpy and scipy.
"""

import cmath

import numpy as np
from scipy.linalg.lapack import ztbtrs

from zmp_lqr_ros.lqr_reference import blocked_product
from zmp_lqr_ros.zmp_plan import ZmpPlan

#: Largest condition number of Z (the eigenbasis of Az) for which the fast path is used:
#: its results carry errors of about (condition) * 1e-16 relative to the plan's scale.
MAX_EIGENBASIS_CONDITION = 1e6
#: Largest |Z diag(lam, -lam) Z^-1 - Az|, relative to max(1, |Az|), accepted as a basis.
MAX_EIGENBASIS_RESIDUAL = 1e-9


def _unit_bidiagonal_solve(band: np.ndarray, rhs: np.ndarray, trans: str) -> None:
    """
    Solve U x = rhs ('N') or U^T x = rhs ('T') in place, U unit upper bidiagonal.

    ``band`` (2, m) is U in LAPACK band storage (U[j, j+1] at band[0, j+1]; the
    diagonal is not read), ``rhs`` (m, k) Fortran-ordered.  This is the first-order
    recurrence x_j = rhs_j - U[j, j+1] x_{j+1} (or its transpose, forward), run
    in compiled code (LAPACK ztbtrs).
    """
    x, _ = ztbtrs(band, rhs, 'U', trans, 'U', 1)    # uplo, trans, diag, overwrite_b
    if x is not rhs:                            # f2py copied rhs: not in place
        rhs[...] = x


def _interleave_real_imag(mat: np.ndarray) -> np.ndarray:
    """Return the real (2 rows, cols) matrix [Re row 0; Im row 0; Re row 1; ...]."""
    out = np.empty((2 * mat.shape[0], mat.shape[1]))
    out[0::2], out[1::2] = mat.real, mat.imag
    return out


class FastPathMixin:
    """ZmpLqr's eigen-coordinate solve (needs A_cl, Az, M, K1 and _policy_map of ZmpLqr)."""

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

    def _add_fast_maps(self, maps: dict, b_map: np.ndarray, k1: int) -> None:
        """Add the fast path's maps for references of k1 coefficients to ``maps``."""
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
        out = blocked_product(maps['features'], features)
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
