"""
The plan returned by ZmpLqr.solve: s2, k2, the nominal COM and the policy at any time.

Evaluation of both solvers' closed forms (doc/derivation.md: eq. F1 for the fast
path, eq. R3 for the reference path, "After t_f" past the last break), vectorized
over query times.  Pure: numpy only.
"""

import cmath
from typing import TYPE_CHECKING, NamedTuple, Tuple, Union

import numpy as np

from zmp_lqr_ros.polynomials import segment_derivatives, segment_values

if TYPE_CHECKING:                                # only for annotations: no import cycle
    from zmp_lqr_ros.lqr import ZmpLqr

ArrayLike = Union[float, np.ndarray, list, tuple]


class PlanSamples(NamedTuple):
    """A plan at m query times (ZmpPlan.evaluate); each field (m, d), or (d,) for a scalar."""

    com: np.ndarray
    com_velocity: np.ndarray
    com_acceleration: np.ndarray
    zmp: np.ndarray
    s2: np.ndarray
    k2: np.ndarray


class PointSamples(NamedTuple):
    """A plan and its reference at m points (ZmpPlan.sample_points), each field (m, d)."""

    com: np.ndarray
    com_velocity: np.ndarray
    com_acceleration: np.ndarray
    zmp: np.ndarray
    zmp_velocity: np.ndarray
    zmp_acceleration: np.ndarray
    s2: np.ndarray
    k2: np.ndarray


#: Columns of ZmpPlan.sample_block: name -> (first, last + 1).
POINT_COLUMNS = {'com': (0, 2), 'com_velocity': (2, 4), 'com_acceleration': (4, 6),
                 'k2': (6, 8), 's2': (8, 12), 'zmp': (12, 14), 'zmp_velocity': (14, 16),
                 'zmp_acceleration': (16, 18)}
POINT_WIDTH = 18


def points_from_block(block: np.ndarray) -> PointSamples:
    """Return the PointSamples whose fields are views of a sample_block (m, 18)."""
    return PointSamples(*(block[:, a:b] for a, b in (
        POINT_COLUMNS[name] for name in PointSamples._fields)))


class ZmpPlan:
    """
    Result of ZmpLqr.solve: s2, k2, the nominal COM and the policy, at any time.

    Times may be scalars (results (d,)) or arrays of m times (results (m, d)).
    Times before breaks[0] are clamped to breaks[0]; after t_final the reference
    is held at zmp_final, s2 = k2 = 0 and the COM follows the closed loop
    xbar(t) = exp((A + B K1)(t - t_f)) xbar(t_f) exactly (doc/derivation.md,
    "After t_f").  breaks, coefs and zmp_final are read-only copies.
    """

    def __init__(self, lqr: 'ZmpLqr', breaks: np.ndarray, coefs: np.ndarray,
                 zmp_final: np.ndarray, method: str, data: tuple) -> None:
        for arr in (breaks, coefs, zmp_final):
            arr.setflags(write=False)           # cheaper than arr.flags.writeable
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
        self._point_data = None     # sample_points' stacked polynomial, built on first use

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
        inside = j < n
        jc = np.minimum(j, n - 1)
        ybar = segment_values(self.coefs, jc, tau) - self.zmp_final
        ybar[~inside] = 0.0
        if self.method == 'fast':
            z = self._z_fast(t, j, jc, tau, inside)
        else:
            z = self._z_reference(j, jc, tau, inside)
        return z[:, :4], z[:, 4:], ybar, scalar

    def _z_fast(self, t: np.ndarray, j: np.ndarray, jc: np.ndarray, tau: np.ndarray,
                inside: np.ndarray) -> np.ndarray:
        """Return z = [xbar; s2] from the eigen-modes (eq. F1), (m, 8)."""
        stacked, offset, modes, _ = self._data
        lqr = self.lqr
        nm = lqr._n_modes
        t_next = np.append(self.breaks[1:], self.breaks[-1])
        exponent = np.empty((2 * nm, t.size), dtype=complex)
        exponent[:nm] = lqr._lam_col * tau
        exponent[nm:] = -lqr._lam_col * np.minimum(t - t_next[j], 0.0)
        coef = modes[j].T                                   # row n: [q_n, r_n = 0]
        z = (lqr._to_z @ (np.exp(exponent) * coef)).real.T  # (m, 8)
        poly = segment_values(stacked, jc, tau)[:, :8] - offset[:8]
        poly[~inside] = 0.0
        return z + poly

    def _z_reference(self, j: np.ndarray, jc: np.ndarray, tau: np.ndarray,
                     inside: np.ndarray) -> np.ndarray:
        """Return z = [xbar; s2] from Algorithms 1 and 2 (eq. R3), (m, 8)."""
        alpha_end, beta, a, b = self._data
        lqr = self.lqr
        z = np.zeros((tau.size, 8))
        if np.any(inside):
            jin, tin = j[inside], tau[inside]
            m = tin.size
            E = lqr._expm_cl(np.r_[tin, np.diff(self.breaks)[jin] - tin])
            h = np.einsum('mcr,mc->mr', E[m:], alpha_end[jin])   # e^{A2 (t - t_{j+1})} alpha_end
            z[inside] = segment_values(b, jin, tin)
            z[inside, :4] += np.einsum('mrc,mc->mr', E[:m], a[jin]) + h @ lqr.M.T
            z[inside, 4:] += h
        if not np.all(inside):
            E = lqr._expm_cl(tau[~inside])
            z[~inside, :4] = np.einsum('mrc,c->mr', E, a[-1])
        return z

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

    def sample_points(self, t: np.ndarray, segment: np.ndarray) -> PointSamples:
        """
        Plan and reference at m sorted times inside [breaks[0], t_final], in one pass.

        A trusted internal path (no checks): ``segment`` (m,) is each time's
        segment (0..n-1; a time at a break may name either side, both give the
        same values to rounding).  The fields are views of ``sample_block``.
        """
        return points_from_block(self.sample_block(t, segment))

    def sample_block(self, t: np.ndarray, segment: np.ndarray) -> np.ndarray:
        """
        ``sample_points`` as one (m, 18) array, columns as in ``POINT_COLUMNS``.

        On the fast path the reference and the particular solution are one
        stacked piecewise polynomial (one Horner pass with two derivatives),
        the eigen-modes one exponential, and [u, k2] one product (eqs. 20, 21,
        F1); otherwise ``evaluate``.
        """
        tau = t - self.breaks[segment]
        block = np.empty((tau.size, POINT_WIDTH))
        if self.method != 'fast':
            block[:, 12:18] = segment_derivatives(self.coefs, segment, tau, 2).transpose(
                1, 0, 2).reshape(tau.size, 6)
            com, com_v, u, _, s2, k2 = self.evaluate(t)
            block[:, 0:2], block[:, 2:4], block[:, 4:6] = com, com_v, u
            block[:, 6:8], block[:, 8:12] = k2, s2
            return block
        stacked, offset, modes, dt, _ = self.point_data()
        lqr = self.lqr
        poly = segment_derivatives(stacked, segment, tau, 2)      # (3, m, 10)
        # stable modes referenced at t_j (tau), unstable ones at t_{j+1} (dt_j - tau)
        local = np.empty((tau.size, 2, 1))
        local[:, 0, 0] = tau
        np.subtract(dt[segment], tau, out=local[:, 1, 0])
        np.maximum(local[:, 1], 0.0, out=local[:, 1])
        # elementwise, not a product: a complex BLAS call here slows what follows it
        zeta = np.exp((local * lqr._lam).reshape(tau.size, -1))    # (m, 2 modes)
        zeta *= modes[segment]
        values = poly[0] - offset                                 # [xbar; s2; ybar] parts
        values[:, :8] += zeta.view(float) @ lqr._modes_to_z      # Re(Z zeta), real product
        np.add(values[:, :2], self.zmp_final, out=block[:, 0:2])  # COM
        block[:, 2:4] = values[:, 2:4]
        np.matmul(values, lqr._policy_map, out=block[:, 4:8])     # [u, k2]
        block[:, 8:12] = values[:, 4:8]
        block[:, 12:14] = poly[0, :, 8:]
        block[:, 14:16] = poly[1, :, 8:]
        block[:, 16:18] = poly[2, :, 8:]
        return block

    def free_response(self, start: float, x0: np.ndarray, tau: np.ndarray
                      ) -> Tuple[np.ndarray, np.ndarray]:
        """
        Return this plan at ``start`` and how the plan from ``x0`` at ``start`` differs.

        On the same reference the plan from the COM state x0 at ``start`` has the
        same s2, k2 and y_d (s2 depends on the reference only, eq. 22); its xbar
        differs by the closed loop's free response e^{(A + B K1) tau} d with
        d = x0 - x(start) (eq. 32 without input), and u by K1 times that.
        Returns this plan's ``sample_block`` row at start (18,) and the change
        of [COM, COM velocity, u] at start + tau (m, 6).  ``start`` must lie
        in [breaks[0], t_final).
        """
        segment = min(int(np.searchsorted(self.breaks, start, side='right')) - 1,
                      self.coefs.shape[0] - 1)
        lqr = self.lqr
        if self.method != 'fast':
            row = self.sample_block(np.array([start]), np.array([segment]))[0]
            change = np.empty((tau.size, 6))
            change[:, :4] = lqr._expm_cl(tau) @ (x0 - row[0:4])
            change[:, 4:] = change[:, :4] @ lqr.K1.T
            return row, change
        row = self._fast_row(start, segment)
        return row, free_response_change(lqr, row, x0, tau)

    def _fast_row(self, t: float, segment: int) -> np.ndarray:
        """Return the sample_block row (18,) at one time t of ``segment`` (few numpy calls)."""
        return fast_row(self.lqr, self.breaks, self.point_data(), t, segment)

    def point_data(self) -> tuple:
        """Return the fast path's point data (see _stack_point_data), built on first use."""
        if self._point_data is None:
            self._point_data = self._stack_point_data()
        return self._point_data

    def _stack_point_data(self) -> tuple:
        """
        Return [b | coefs] as one (n, k+1, 10) polynomial, its offsets, rows [q_j, r_j], dt.

        And the constant part (18,) of a sample_block row from them (fast_row).  The
        first four are the solve's own arrays (lqr_kernel.solve_segments).
        """
        stacked, offset, modes, dt = self._data
        row_offset = -offset @ self.lqr._values_to_row
        row_offset[:2] += self.zmp_final
        return stacked, offset, modes[:-1], dt, row_offset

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
        n = self.coefs.shape[0]
        inside = j < n
        out = segment_values(self.coefs, np.minimum(j, n - 1), tau, derivative)
        out[~inside] = self.zmp_final if derivative == 0 else 0.0
        return self._out(out, scalar)

    # ------------------------------------------------------- segment parameters
    @property
    def alpha(self) -> np.ndarray:
        """alpha_j of eq. 25 (s2's exponential coefficient at each t_j), (n, 4)."""
        dt = np.diff(self.breaks)
        lqr = self.lqr
        if self.method == 'reference':
            alpha_end = self._data[0]
            # alpha_j = e^{-A2 dt_j} alpha_end_j = e^{(A + B K1) dt_j}^T alpha_end_j
            return np.einsum('mcr,mc->mr', lqr._expm_cl(dt), alpha_end)
        r = self._data[2][:-1, lqr._n_modes:].T
        return (lqr._to_s2 @ (np.exp(lqr._lam_col * dt) * r)).real.T

    @property
    def beta(self) -> np.ndarray:
        """beta_{j,i} of eq. 25 (s2's polynomial coefficients), (n, k+1, 4)."""
        if self.method == 'reference':
            return self._data[1].copy()
        stacked, offset = self._data[:2]
        b = stacked[:, :, 4:8].copy()
        b[:, 0] -= offset[4:8]                              # the shift of ybar_d
        return b

    @property
    def gamma(self) -> np.ndarray:
        """gamma_{j,i} of eqs. 28-29 (k2's polynomial coefficients), (n, k+1, 2)."""
        cbar = self.coefs.copy()
        cbar[:, 0] -= self.zmp_final
        return cbar @ self.lqr.K_y.T + self.beta @ self.lqr.K_s2.T


def fast_row(lqr: 'ZmpLqr', breaks: np.ndarray, point_data: tuple, t: float,
             segment: int) -> np.ndarray:
    """
    Return the sample_block row (18,) at one time t of ``segment`` (eq. F1, few numpy calls).

    ``point_data`` is a fast-path plan's (ZmpPlan.point_data), or any linear
    combination of such data of plans on the same breaks (plan_responses).
    """
    stacked, _, modes, dt, row_offset = point_data
    tau = t - float(breaks[segment])
    k1 = stacked.shape[1]
    powers = [[tau ** i for i in range(k1)],               # d^r/dtau^r tau^i at tau
              [i * tau ** (i - 1) if i else 0.0 for i in range(k1)],
              [i * (i - 1) * tau ** (i - 2) if i > 1 else 0.0 for i in range(k1)]]
    ahead = max(float(dt[segment]) - tau, 0.0)
    zeta = [cmath.exp(lam * tau) for lam in lqr._lam_list]
    zeta += [cmath.exp(lam * ahead) for lam in lqr._lam_list]
    features = np.empty(lqr._row_map.shape[0])      # [poly (3, 10), weighted modes]
    np.dot(powers, stacked[segment], out=features[:30].reshape(3, 10))
    np.multiply(zeta, modes[segment], out=features[30:].view(complex))
    return features @ lqr._row_map + row_offset


def free_response_change(lqr: 'ZmpLqr', row: np.ndarray, x0: np.ndarray,
                         tau: np.ndarray) -> np.ndarray:
    """
    Return the change (m, 6) of [COM, COM velocity, u] at tau after a restart from x0.

    ``row`` is the plan's sample_block row at the restart (fast path only): the
    deviation d = x0 - x(start) excites the closed loop's stable modes only
    (e^{(A + B K1) tau} d, eq. 32 without input; u changes by K1 times that).
    """
    # the stable modes of the deviation d = x0 - x(start); s2's modes are zero
    zeta = (lqr._stable_modes_of_state @ (x0 - row[0:4])).view(complex)
    modes = np.exp(np.multiply.outer(tau, lqr._lam))
    modes *= zeta
    return modes.view(float) @ lqr._free_response_map
