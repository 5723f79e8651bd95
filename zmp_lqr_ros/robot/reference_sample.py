"""
The planner's outputs at one control tick: the COM reference and LQR gains (eq. 20).

:class:`ReferenceSample` is what the ROS messages carry at time t (the
published COM reference and ``lqr_gains``), checked for shape and finiteness;
its :meth:`ReferenceSample.control` is eq. 20. :func:`sample_plan` evaluates a
``zmp_lqr_ros.lqr`` plan exactly and :class:`PlanSampler` tabulates one for
the control loop. Both whole-body controllers (robot.walking_controller,
robot.qp_controller) consume these samples.
"""

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

#: COM hold gain (about K1 of ZmpLqr(1.14, I, 1e-3 I)) for ReferenceSample.hold.
HOLD_K1 = np.array([[-8.3, 0.0, -5.7, 0.0], [0.0, -8.3, 0.0, -5.7]])


@dataclass
class ReferenceSample:
    """
    The planner's outputs at time t, as the ROS messages carry them.

    com/com_velocity/com_acceleration: nominal COM (2,) each (com_reference);
    zmp: desired ZMP y_d(t) (2,); k2 (2,), s2 (4,), K1 (2, 4), S1 (4, 4) and
    zmp_final (2,) from lqr_gains.
    """

    t: float
    com: np.ndarray
    com_velocity: np.ndarray
    com_acceleration: np.ndarray
    zmp: np.ndarray
    k2: np.ndarray
    s2: np.ndarray
    K1: np.ndarray
    S1: np.ndarray
    zmp_final: np.ndarray

    _SHAPES = (('com', (2,)), ('com_velocity', (2,)), ('com_acceleration', (2,)),
               ('zmp', (2,)), ('k2', (2,)), ('s2', (4,)), ('K1', (2, 4)), ('S1', (4, 4)),
               ('zmp_final', (2,)))

    def __post_init__(self):
        self.t = float(self.t)
        if not math.isfinite(self.t):
            raise ValueError('reference time must be finite')
        total = 0.0
        for name, shape in self._SHAPES:
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != shape:
                raise ValueError(f'reference {name} must have shape {shape}, got {value.shape}')
            total += np.add.reduce(value, axis=None)
            setattr(self, name, value)
        if not math.isfinite(total):     # NaN or inf anywhere makes the sum non-finite
            for name, _ in self._SHAPES:
                if not math.isfinite(getattr(self, name).sum()):
                    raise ValueError(f'reference {name} must be finite')

    @classmethod
    def trusted(cls, t, com, com_velocity, com_acceleration, zmp, k2, s2, K1, S1, zmp_final
                ) -> 'ReferenceSample':
        """Build a sample from float arrays of the right shapes without checking them."""
        sample = cls.__new__(cls)
        sample.t, sample.com, sample.com_velocity = t, com, com_velocity
        sample.com_acceleration, sample.zmp, sample.k2, sample.s2 = com_acceleration, zmp, k2, s2
        sample.K1, sample.S1, sample.zmp_final = K1, S1, zmp_final
        return sample

    @classmethod
    def hold(cls, t: float, point, K1: Optional[np.ndarray] = None,
             S1: Optional[np.ndarray] = None) -> 'ReferenceSample':
        """
        Return a sample that holds the COM over ``point`` (2,) (standing still).

        With k2 = s2 = 0 and zmp_final = point, eq. 20 is u = K1 (x - [point; 0]).
        K1 defaults to HOLD_K1 (about the LQR gain of the walking defaults).
        """
        point = np.asarray(point, dtype=float).reshape(2)
        zero2 = np.zeros(2)
        return cls(t, point, zero2, zero2, point, zero2, np.zeros(4),
                   HOLD_K1 if K1 is None else K1, np.eye(4) if S1 is None else S1, point)

    def control(self, x: np.ndarray) -> np.ndarray:
        """Return u = K1 (x - [zmp_final; 0]) + k2 (eq. 20)."""
        xbar = np.asarray(x, dtype=float).copy()
        xbar[:2] -= self.zmp_final
        return self.K1 @ xbar + self.k2


def sample_plan(plan, t: float) -> ReferenceSample:
    """Return the ReferenceSample of a ``zmp_lqr_ros.lqr`` plan at time t."""
    state = plan.com_state(t)
    return ReferenceSample(
        t=t, com=state[:2], com_velocity=state[2:], com_acceleration=plan.com_acceleration(t),
        zmp=plan.zmp(t), k2=plan.k2(t), s2=plan.s2(t), K1=plan.lqr.K1, S1=plan.lqr.S1,
        zmp_final=plan.zmp_final)


class PlanSampler:
    """
    ReferenceSamples of a ``zmp_lqr_ros.lqr`` plan, tabulated once on a grid.

    Evaluating the closed-form plan costs far more than a control tick can
    afford; like the ROS bridge (which interpolates the published messages)
    this samples the plan every ``dt`` seconds up to ``horizon`` seconds past
    t_final and interpolates linearly in between (COM, ZMP and gains).
    """

    def __init__(self, plan, dt: float = 0.002, horizon: float = 10.0):
        """Tabulate the plan on [breaks[0], t_final + horizon] every dt seconds."""
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f'dt must be positive, got {dt}')
        self.plan = plan
        self.t0 = float(plan.breaks[0])
        self.dt = float(dt)
        times = np.arange(self.t0, plan.t_final + horizon + dt, dt)
        self._table = np.hstack([plan.com_state(times), plan.com_acceleration(times),
                                 plan.zmp(times), plan.k2(times), plan.s2(times)])
        self._last = len(times) - 1
        self.K1 = np.array(plan.lqr.K1, dtype=float)
        self.S1 = np.array(plan.lqr.S1, dtype=float)
        self.zmp_final = np.array(plan.zmp_final, dtype=float)

    def __call__(self, t: float) -> ReferenceSample:
        """Return the sample at time t (clamped to the table)."""
        x = (float(t) - self.t0) / self.dt
        if x <= 0.0:
            row = self._table[0]
        elif x >= self._last:
            row = self._table[self._last]
        else:
            i = int(x)
            f = x - i
            row = (1.0 - f) * self._table[i] + f * self._table[i + 1]
        return ReferenceSample.trusted(t, row[0:2], row[2:4], row[4:6], row[6:8], row[8:10],
                                       row[10:14], self.K1, self.S1, self.zmp_final)
