"""
The fast path of ZmpLqr (doc/derivation.md, "The fast path", eqs. F1-F5).

Az = Z diag(lam, -lam) Z^-1 is diagonalised once; in those eigen-coordinates
the unstable modes (s2) obey a backward first-order recurrence over the
segments and the stable ones (the COM) a forward one, with coefficients
e^{lam dt_j} of modulus below 1, so nothing grows for plans or segments of any
length.  The solve itself is one call of the compiled kernel of lqr_kernel.py.
A mixin of ZmpLqr: it reads the paper's matrices of lqr.py.  Pure: numpy and
numba.
"""

import numpy as np

from zmp_lqr_ros.lqr_kernel import INVALID_INPUT, solve_segments
from zmp_lqr_ros.zmp_plan import ZmpPlan

#: Largest condition number of Z (the eigenbasis of Az) for which the fast path is used:
#: its results carry errors of about (condition) * 1e-16 relative to the plan's scale.
MAX_EIGENBASIS_CONDITION = 1e6
#: Largest |Z diag(lam, -lam) Z^-1 - Az|, relative to max(1, |Az|), accepted as a basis.
MAX_EIGENBASIS_RESIDUAL = 1e-9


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
        # recurrences' coefficients e^{lam dt_j}: the kernel computes them once per
        # distinct eigenvalue (``_mode_group[m]`` is kept mode m's).
        distinct = []
        for i in kept:
            if not any(lam[i] == value for value in distinct):
                distinct.append(lam[i])
        self._distinct_lam = np.array(distinct)
        self._mode_group = np.array(
            [next(d for d, value in enumerate(distinct) if lam[i] == value) for i in kept],
            dtype=np.int64)
        kept, weight = np.array(kept), np.array(weight)
        nm = kept.size
        modes = np.r_[kept, kept + 4]
        self._n_modes = nm
        self._lam = lam[kept]
        self._lam_col = lam[kept][:, None]
        self._to_z = Z[:, modes] * np.r_[weight, weight]  # z = Re(_to_z zeta)
        self._from_z = Z_inv[modes]                         # zeta = _from_z z
        self._to_s2 = np.ascontiguousarray(self._to_z[4:, nm:])  # s2 = Re(_to_s2 r) + poly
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

    def _solve_fast(self, breaks: np.ndarray, coefs: np.ndarray,
                    x0: np.ndarray) -> ZmpPlan:
        """
        Eigen-coordinate solve of all segments in one kernel call (doc/derivation.md, F1-F5).

        ``lqr_kernel.solve_segments`` computes the particular solutions b_j, the
        jumps in modes (F2), the backward (F3) and forward (F4) recurrences and
        q_0 (F5), checks the inputs and the result, and returns the plan's
        arrays (copies of the inputs included).  Float64 arrays of the shapes
        that ``solve`` checks; raises ValueError like ``_check_values`` on
        invalid input and ``_raise_not_finite`` on a non-finite solution.
        """
        status, breaks, coefs_copy, dt, stacked, offset, modes = solve_segments(
            breaks, coefs, x0, self._polynomial_maps(coefs.shape[1] - 1)['b'], self._from_z,
            self._to_s2, self._distinct_lam, self._mode_group)
        if status:
            if status == INVALID_INPUT:
                self._check_values(breaks, coefs, x0)
            self._raise_not_finite(breaks, coefs, x0, 'fast')
        return ZmpPlan(self, breaks, coefs_copy, offset[8:], 'fast', (stacked, offset, modes, dt))
