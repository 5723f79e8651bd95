"""
Reconstruct a published reference between its points (pure numpy, no ROS).

The planner publishes the COM and ZMP reference as points (time, position,
velocity, acceleration) at every ZMP break (and 1 us before it) and at most
``sample_period`` apart, and the gains (k2, s2, ...) as plain values on the
same grid.  A consumer rebuilds the continuous signals with the functions
here:

- COM and ZMP: quintic Hermite interpolation from position, velocity and
  acceleration at both ends of each interval.  The interpolant matches p, v
  and a at every point (so it is C2 across points) and reproduces every
  polynomial of degree <= 5 exactly.  Error bound on an interval of length h
  for a signal f that is C6 on it (Hermite remainder,
  f - H = f^(6)(xi) / 6! * (t - t_a)^3 (t - t_b)^3):

      |f(t) - H(t)| <= h^6 / 46080 * max |f^(6)|

  Because the planner puts a point at every ZMP break, each interval lies
  inside one polynomial segment of the ZMP (reproduced exactly: degree <= 3)
  and the COM is analytic there (an exponential mode e^{Az tau} plus a
  polynomial), so |f^(6)| <= rho^6 * (mode amplitude) with rho the spectral
  radius of Az (about sqrt(g / z_com) ~ 3.1 1/s for Atlas): with h = 0.05 s
  the bound is about 3e-10 m per metre of mode amplitude.
- k2: from the COM, not from its own points.  The published COM
  acceleration is the nominal input u = K1 xbar + k2 (eq. 20), so
  k2 = u - K1 xbar with u and xbar from the quintic Hermite of the COM; its
  error is that of u plus |K1| times that of xbar, far below what linear
  interpolation of the k2 points gives (measured below).
- s2 and the rest of the gains: linear interpolation between points.  Their
  time derivatives are not published (JointTrajectory positions only);
  linear interpolation never overshoots or extrapolates; error
  |e| <= h^2 / 8 * max |f''|.

Measured (test_trajectory_interpolation.py, the paper plan replanned
mid-walk from an off-nominal state, Q = I, R = 1e-3 I, z = 1.14 m, at
1 kHz against ZmpPlan evaluated exactly), with the planner's default
sample_period 0.2 s (126 points for 21 s): COM 5e-7 m, COM velocity 1e-5
m/s, u and k2 3.5e-4 m/s^2 (a ZMP offset of z / g u = 0.04 mm), ZMP exact
(1e-15 m: every interval lies inside one ZMP segment), s2 0.5 % of its
largest value; linear interpolation of the k2 points would be off by
0.12 m/s^2.  With 0.05 s: COM 3e-11 m, u 3e-7 m/s^2.

Outside the published time span every function evaluates at the nearest end
point (no extrapolation).

:class:`MessagePlan` puts both together: the plan of one ``com_reference`` +
``lqr_gains`` pair (as decoded by ``nodes.plan_messages``) with the query
methods of the core's plan, which is all a whole-body controller needs.
"""

import bisect
from typing import NamedTuple, Tuple

import numpy as np

from zmp_lqr_ros.polynomials import segment_values
from zmp_lqr_ros.validation import finite_array

__all__ = [
    'QuinticHermite', 'quintic_hermite', 'linear_interpolate', 'interval_index',
    'quintic_error_bound', 'linear_error_bound', 'MessagePlan', 'PlanPoint',
]


def interval_index(times: np.ndarray, t: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """
    Locate query times in a strictly increasing grid.

    Returns (j, tau): interval index j in [0, m - 2] with times[j] <= t <
    times[j + 1] (the last interval is closed) and tau = t - times[j], with
    t clamped to [times[0], times[-1]].
    """
    times = np.asarray(times, dtype=float)
    t = np.clip(np.asarray(t, dtype=float), times[0], times[-1])
    j = np.searchsorted(times, t, side='right') - 1
    j = np.clip(j, 0, times.size - 2)
    return j, t - times[j]


def _locate(times: list, t: float) -> Tuple[int, float]:
    """interval_index for one time on a grid given as a list (the per-tick path)."""
    t = min(max(float(t), times[0]), times[-1])
    j = min(max(bisect.bisect_right(times, t) - 1, 0), len(times) - 2)
    return j, t - times[j]


def _validate(times: np.ndarray, *arrays: np.ndarray) -> Tuple[np.ndarray, ...]:
    times = np.asarray(times, dtype=float)
    if times.ndim != 1 or times.size < 2:
        raise ValueError('times must be a 1-D array of at least 2 points, got shape %s'
                         % (times.shape,))
    finite_array(times, 'times')
    if np.any(np.diff(times) <= 0.0):
        raise ValueError('times must be strictly increasing')
    out = [times]
    for name, a in zip(('positions', 'velocities', 'accelerations'), arrays):
        a = np.asarray(a, dtype=float)
        if a.ndim == 1:
            a = a[:, None]
        if a.ndim != 2 or a.shape[0] != times.size:
            raise ValueError('%s must have shape (%d, d), got %s'
                             % (name, times.size, a.shape))
        finite_array(a, name)
        out.append(a)
    if len(out) > 2 and any(a.shape != out[1].shape for a in out[2:]):
        raise ValueError('positions, velocities and accelerations must have the same shape')
    return tuple(out)


class QuinticHermite:
    """
    C2 piecewise quintic through points with position, velocity, acceleration.

    Coefficients of all intervals are computed once (vectorized); evaluation
    is one searchsorted plus a Horner scheme, for any number of query times.
    """

    def __init__(self, times: np.ndarray, positions: np.ndarray,
                 velocities: np.ndarray, accelerations: np.ndarray):
        """Build the interpolant; arrays have shape (m,) or (m, d)."""
        self.times, p, v, a = _validate(times, positions, velocities, accelerations)
        self._squeeze = np.asarray(positions).ndim == 1
        h = np.diff(self.times)[:, None]
        p0, p1, v0, v1, a0, a1 = p[:-1], p[1:], v[:-1], v[1:], a[:-1], a[1:]
        delta = p1 - p0 - v0 * h - 0.5 * a0 * h * h
        dv = (v1 - v0 - a0 * h) * h
        da = (a1 - a0) * h * h
        c = np.empty((h.shape[0], 6, p.shape[1]))
        c[:, 0] = p0
        c[:, 1] = v0
        c[:, 2] = 0.5 * a0
        c[:, 3] = (10.0 * delta - 4.0 * dv + 0.5 * da) / h ** 3
        c[:, 4] = (-15.0 * delta + 7.0 * dv - da) / h ** 4
        c[:, 5] = (6.0 * delta - 3.0 * dv + 0.5 * da) / h ** 5
        self.coefs = c  # (m - 1, 6, d): f = sum_i c[j, i] tau^i
        self._time_list = self.times.tolist()

    def __call__(self, t, derivative: int = 0) -> np.ndarray:
        """Evaluate (derivative 0, 1 or 2) at scalar or array t: shape (q, d) or (d,)."""
        if derivative not in (0, 1, 2):
            raise ValueError('derivative must be 0, 1 or 2, got %r' % (derivative,))
        scalar = np.ndim(t) == 0
        j, tau = interval_index(self.times, np.atleast_1d(t))
        out = segment_values(self.coefs, j, tau, derivative)
        if self._squeeze:
            out = out[:, 0]
        return out[0] if scalar else out

    def values_at(self, t: float) -> np.ndarray:
        """
        Return position, velocity and acceleration at one time t as rows of a (3, d) array.

        The per-tick path: one bisection and one (3, 6) x (6, d) product instead of
        three vectorized evaluations (same clamping as ``__call__``).
        """
        j, tau = _locate(self._time_list, t)
        t2, t3 = tau * tau, tau * tau * tau
        basis = np.array([[1.0, tau, t2, t3, t3 * tau, t3 * t2],
                          [0.0, 1.0, 2.0 * tau, 3.0 * t2, 4.0 * t3, 5.0 * t3 * tau],
                          [0.0, 0.0, 2.0, 6.0 * tau, 12.0 * t2, 20.0 * t3]])
        return basis @ self.coefs[j]


def quintic_hermite(times: np.ndarray, positions: np.ndarray, velocities: np.ndarray,
                    accelerations: np.ndarray, t, derivative: int = 0) -> np.ndarray:
    """Evaluate the quintic Hermite interpolant of the points at t (one-shot helper)."""
    return QuinticHermite(times, positions, velocities, accelerations)(t, derivative)


def linear_interpolate(times: np.ndarray, values: np.ndarray, t) -> np.ndarray:
    """
    Interpolate values (m,) or (m, d) linearly at t, vectorized over columns.

    Outside [times[0], times[-1]] the end values are held.
    """
    one_dimensional = np.ndim(values) == 1
    times, values = _validate(times, values)
    scalar = np.ndim(t) == 0
    j, tau = interval_index(times, np.atleast_1d(t))
    w = (tau / (times[j + 1] - times[j]))[:, None]
    out = values[j] * (1.0 - w) + values[j + 1] * w
    if one_dimensional:
        out = out[:, 0]
    return out[0] if scalar else out


def quintic_error_bound(h: float, max_sixth_derivative: float) -> float:
    """Bound on the quintic Hermite error on an interval of length h."""
    return h ** 6 / 46080.0 * max_sixth_derivative


def linear_error_bound(h: float, max_second_derivative: float) -> float:
    """Bound on the linear interpolation error on an interval of length h."""
    return h * h / 8.0 * max_second_derivative


class PlanPoint(NamedTuple):
    """Every reference value a control tick needs at one time (each (2,), s2 (4,))."""

    com: np.ndarray
    com_velocity: np.ndarray
    com_acceleration: np.ndarray
    zmp: np.ndarray
    k2: np.ndarray
    s2: np.ndarray


class MessagePlan:
    """
    A plan rebuilt from one ``com_reference`` + ``lqr_gains`` pair (only their content).

    Same query methods as the core's plan (com, com_velocity, com_acceleration,
    zmp, k2, s2, control, K1, S1, zmp_final, t_start, t_final); times absolute.
    """

    def __init__(self, ref: dict, gains: dict, feedback_gain_scale: float = 1.0):
        """Build the interpolants; ValueError if the two messages do not belong together."""
        if ref['stamp_ns'] != gains['stamp_ns']:
            raise ValueError('com_reference and lqr_gains stamps differ')
        t_ref = ref['offsets_ns'].astype(float) * 1e-9
        t_gain = gains['offsets_ns'].astype(float) * 1e-9
        for name, t in (('com_reference', t_ref), ('lqr_gains', t_gain)):
            if len(t) < 2:
                raise ValueError(f'{name} needs at least 2 points, got {len(t)}')
            if np.any(np.diff(t) <= 0.0):
                raise ValueError(f'{name} time_from_start is not strictly increasing')
        for key in ('com', 'com_velocity', 'com_acceleration', 'zmp', 'zmp_velocity',
                    'zmp_acceleration'):
            finite_array(ref[key], f'com_reference {key}')
        finite_array(gains['values'], 'lqr_gains')
        self.stamp_ns = int(ref['stamp_ns'])
        self.t_start = self.stamp_ns * 1e-9
        self.times = self.t_start + t_ref
        self.t_final = float(self.times[-1])
        self.com_height = float(ref['com'][0, 2])
        self._com = QuinticHermite(self.times, ref['com'][:, :2], ref['com_velocity'][:, :2],
                                   ref['com_acceleration'][:, :2])
        self._zmp = QuinticHermite(self.times, ref['zmp'][:, :2], ref['zmp_velocity'][:, :2],
                                   ref['zmp_acceleration'][:, :2])
        self._gain_t = self.t_start + t_gain
        self._gain_time_list = self._gain_t.tolist()
        self._s2 = np.asarray(gains['s2'], float)
        self.K1 = np.asarray(gains['K1'], float)
        self.S1 = np.asarray(gains['S1'], float)
        self.zmp_final = np.asarray(gains['zmp_final'], float)
        self.feedback_gain_scale = float(feedback_gain_scale)

    def com(self, t):
        """Return the nominal COM position (2,) or (m, 2)."""
        return self._com(t)

    def com_velocity(self, t):
        """Return the nominal COM velocity."""
        return self._com(t, 1)

    def com_acceleration(self, t):
        """Return the nominal COM acceleration."""
        return self._com(t, 2)

    def zmp(self, t, derivative: int = 0):
        """Return the desired ZMP y_d (or a derivative)."""
        return self._zmp(t, derivative)

    def k2(self, t):
        """Return k2 = u - K1 xbar at t (eq. 20) from the COM's Hermite interpolant."""
        com, velocity, u = self._com(t), self._com(t, 1), self._com(t, 2)
        xbar = np.concatenate([com - self.zmp_final, velocity], axis=-1)
        return u - xbar @ self.K1.T

    def s2(self, t):
        """Return s2 at t (eq. 22), linearly interpolated."""
        return linear_interpolate(self._gain_t, self._s2, t)

    def at(self, t: float) -> PlanPoint:
        """
        Return com, com_velocity, com_acceleration, zmp, k2 and s2 at one time t in one pass.

        Equal to the separate query methods (the test checks), at a fraction of
        their cost: this is what a controller calls every tick.
        """
        com = self._com.values_at(t)
        xbar = np.concatenate([com[0] - self.zmp_final, com[1]])
        times = self._gain_time_list
        j, tau = _locate(times, t)
        w = tau / (times[j + 1] - times[j])
        s2 = self._s2[j] * (1.0 - w) + self._s2[j + 1] * w
        return PlanPoint(com[0], com[1], com[2], self._zmp.values_at(t)[0],
                         com[2] - self.K1 @ xbar, s2)

    def control(self, t: float, x) -> np.ndarray:
        """
        Return the COM acceleration command u (2,) for the measured state x = [x, y, xd, yd].

        u = u_nom + scale K1 (x - x_nom), with u_nom = K1 (x_nom - [y_f; 0]) + k2 the
        published COM acceleration: eq. 20 for scale 1.
        """
        x = np.asarray(x, float)
        x_nom = np.concatenate([self.com(t), self.com_velocity(t)])
        return self.com_acceleration(t) + self.feedback_gain_scale * (self.K1 @ (x - x_nom))
