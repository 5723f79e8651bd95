"""
Drake's ``ZmpPlanner.Plan`` on a plan's whole ZMP reference, which zmp-lqr-node-bench times.

Pure (no ROS): :class:`DrakePlan` runs Drake's planner with the zmp_planner
node's default parameters (height, gravity, Q, R) on the linear ZMP
reference of a footstep plan, times one ``Plan()`` call and checks once that
its COM agrees with :class:`~zmp_lqr_ros.lqr.ZmpLqr`'s, so that the two
timed calls solve the same problem.
"""

import time

import numpy as np

from zmp_lqr_ros.planner_parameters import PARAMETERS


def _default(name: str):
    return PARAMETERS[name][0]


class DrakePlan:
    """Drake's ZmpPlanner.Plan on a plan's whole ZMP reference, with the node's parameters."""

    def __init__(self, reference, x0: np.ndarray):
        try:
            from pydrake.planning import ZmpPlanner
            from pydrake.trajectories import PiecewisePolynomial
        except ImportError as err:
            raise RuntimeError('zmp-lqr-node-bench compares with Drake: pip install drake '
                               '(%s)' % err) from None
        if reference.degree != 1:
            raise ValueError('the Drake comparison needs the linear ZMP reference')
        knots = np.vstack([reference.coefs[:, 0], reference.value(reference.breaks[-1])])
        self.zmp = PiecewisePolynomial.FirstOrderHold(reference.breaks, knots.T)
        self.x0 = np.asarray(x0, dtype=float)
        self.height, self.gravity = _default('com_height'), _default('gravity')
        self.Q = np.reshape(_default('zmp_weight'), (2, 2))
        self.R = np.reshape(_default('input_weight'), (2, 2))
        self.planner = ZmpPlanner()
        self.reference = reference

    def plan(self) -> float:
        """Run Plan() once; return its wall time (s)."""
        start = time.perf_counter()
        self.planner.Plan(self.zmp, self.x0, self.height, self.gravity, self.Q, self.R)
        return time.perf_counter() - start

    def com_difference(self) -> float:
        """Largest COM distance between Drake's plan and ZmpLqr's on 200 times (m)."""
        from zmp_lqr_ros.lqr import ZmpLqr
        ours = ZmpLqr(self.height, self.Q, self.R, self.gravity).solve(
            self.reference.breaks, self.reference.coefs, self.x0)
        self.plan()
        t = np.linspace(self.reference.breaks[0], self.reference.breaks[-1], 200)
        nominal = self.planner.get_nominal_com()
        theirs = np.array([nominal.value(ti).ravel() for ti in t])
        return float(np.abs(theirs - ours.com(t)).max())
