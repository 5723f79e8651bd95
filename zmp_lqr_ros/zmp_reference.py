"""
The desired ZMP y_d(t) as a piecewise polynomial (eq. 5), evaluated and cut for replans.

``ZmpReference`` holds ``breaks`` and ``coefs`` that feed ``ZmpLqr.solve``
directly: y_d(t) = sum_i coefs[j, i] (t - breaks[j])**i on
[breaks[j], breaks[j+1]), with the contact schedule it was built with
(``footsteps.build_zmp_reference``). Outside [t_start, t_final] the reference
is held at its end values (derivatives zero), as the LQR formulation does past
t_final. ``truncated(t)`` is the replan window: the same reference from t on,
its first segment re-expanded about t (a replan cuts the reference on every
contact change).
"""

from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from zmp_lqr_ros.contact_schedule import ContactSchedule
from zmp_lqr_ros.polynomials import segment_values, taylor_shift
from zmp_lqr_ros.validation import finite_array, finite_float

__all__ = ['ZmpReference']


@dataclass(eq=False)
class ZmpReference:
    """
    A piecewise polynomial desired ZMP y_d(t) with its contact schedule.

    ``breaks`` (n+1,) and ``coefs`` (n, k+1, 2) follow eq. 5:
    y_d(t) = sum_i coefs[j, i] (t - breaks[j])**i on [breaks[j], breaks[j+1]).
    ``knot_times``/``knot_points`` are the interpolated points (sole centres,
    midpoints); they coincide with the breaks.
    """

    breaks: np.ndarray
    coefs: np.ndarray
    knot_times: np.ndarray
    knot_points: np.ndarray
    interpolation: str
    schedule: ContactSchedule
    placement_map: Optional[np.ndarray] = None
    """knot_points = placement_map @ xy of the schedule's feet (read-only), None when cut."""

    @property
    def t_start(self) -> float:
        """First break (s)."""
        return float(self.breaks[0])

    @property
    def t_final(self) -> float:
        """Last break (s); the ZMP is held at zmp_final afterwards."""
        return float(self.breaks[-1])

    @property
    def segment_count(self) -> int:
        """Return the number n of polynomial segments."""
        return int(self.coefs.shape[0])

    @property
    def degree(self) -> int:
        """Polynomial degree k."""
        return int(self.coefs.shape[1] - 1)

    @property
    def zmp_final(self) -> np.ndarray:
        """y_d(t_f) (2,): the held final ZMP (midpoint of the final feet)."""
        dt = self.breaks[-1] - self.breaks[-2]
        powers = dt ** np.arange(self.coefs.shape[1])
        return powers @ self.coefs[-1]

    def value(self, t, derivative: int = 0) -> np.ndarray:
        """
        Evaluate y_d or its derivative at scalar or array times.

        Returns shape t.shape + (2,). Before t_start and from t_final on the
        reference is held (value at the end, derivatives zero).
        """
        if isinstance(derivative, bool) or int(derivative) != derivative or derivative < 0:
            raise ValueError(f'derivative must be a non-negative integer, got {derivative!r}')
        derivative = int(derivative)
        t = finite_array(t, 'times')
        shape = t.shape
        flat = t.ravel()
        n = self.coefs.shape[0]
        index = np.clip(np.searchsorted(self.breaks, flat, side='right') - 1, 0, n - 1)
        tau = np.clip(flat - self.breaks[index], 0.0, self.breaks[index + 1] - self.breaks[index])
        out = segment_values(self.coefs, index, tau, derivative)
        if derivative > 0:
            out[(flat < self.breaks[0]) | (flat >= self.breaks[-1])] = 0.0
        return out.reshape(shape + (2,))

    def truncated_arrays(self, t_start: float) -> Tuple[np.ndarray, np.ndarray]:
        """
        Return the (breaks, coefs) of ``truncated(t_start)`` (what a solve needs), new arrays.

        ``t_start`` must be finite (ValueError at or after t_final).
        """
        if t_start >= self.t_final:
            raise ValueError(f't_start {t_start} is at or after the end of the reference '
                             f'({self.t_final}): nothing left to plan')
        breaks, coefs = self.breaks, self.coefs
        if t_start < breaks[0]:
            first = np.zeros(coefs.shape[1:])
            first[0] = coefs[0, 0]   # held start value
            j = -1
        else:
            j = int(np.searchsorted(breaks, t_start, side='right') - 1)
            if breaks[j + 1] - t_start < 1e-9 and j + 1 < coefs.shape[0]:
                j += 1  # extend the next segment backward by less than 1e-9 s
            first = taylor_shift(coefs[j], t_start - breaks[j])
        new_breaks = np.empty(breaks.size - j)
        new_breaks[0] = t_start
        new_breaks[1:] = breaks[j + 1:]
        new_coefs = np.empty((coefs.shape[0] - j,) + coefs.shape[1:])
        new_coefs[0] = first
        new_coefs[1:] = coefs[j + 1:]
        return new_breaks, new_coefs

    def truncated(self, t_start: float) -> 'ZmpReference':
        """
        Return the reference from t_start on, identical to this one there.

        The segment containing t_start is re-expanded (Taylor shift) about
        t_start, so breaks[0] == t_start exactly; a remainder shorter than 1e-9 s
        is merged into the next segment. t_start before the plan prepends a
        constant hold; t_start at or after t_final raises ValueError.
        """
        t_start = finite_float(t_start, 't_start')
        new_breaks, new_coefs = self.truncated_arrays(t_start)
        keep = int(np.searchsorted(self.knot_times, t_start, side='right'))
        knot_times = np.empty(self.knot_times.size - keep + 1)
        knot_times[0] = t_start
        knot_times[1:] = self.knot_times[keep:]
        knot_points = np.empty((knot_times.size, 2))
        knot_points[0] = new_coefs[0, 0]
        knot_points[1:] = self.knot_points[keep:]
        return ZmpReference(new_breaks, new_coefs, knot_times, knot_points,
                            self.interpolation, self.schedule.truncated(t_start))
