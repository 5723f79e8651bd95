"""
ZmpLqr against Drake's closed-form planner, pydrake.planning.ZmpPlanner.

Drake's Plan(zmp_d, x0, height, gravity, Qy, R) solves the same problem (its
get_Vx is s2, its get_Vxx is S1, ComputeOptimalCoMdd is the policy (20)); it
needs the reference's last segment to be stationary.
"""

import numpy as np
import pytest

from zmp_lqr_ros.lqr import ZmpLqr
from zmp_lqr_ros.plan_files import load_plan
from zmp_lqr_ros.resources import config_path

pydrake_planning = pytest.importorskip('pydrake.planning')
pydrake_trajectories = pytest.importorskip('pydrake.trajectories')
ZmpPlanner = pydrake_planning.ZmpPlanner
PiecewisePolynomial = pydrake_trajectories.PiecewisePolynomial

HEIGHT = 0.87
GRAVITY = 9.81
Q_ND = np.array([[1.2, -0.35], [-0.35, 0.7]])
R_ND = np.array([[0.08, 0.015], [0.015, 0.12]])
TOL = 1e-8


def coefs_of(pp):
    """Return (breaks, coefs (n, k+1, 2)) of a Drake PiecewisePolynomial (local time)."""
    n = pp.get_number_of_segments()
    k = max(pp.getSegmentPolynomialDegree(j) for j in range(n))
    coefs = np.zeros((n, k + 1, 2))
    for j in range(n):
        for d in range(2):
            c = pp.getPolynomial(j, d, 0).GetCoefficients()
            coefs[j, :len(c), d] = c
    return np.array(pp.get_segment_times()), coefs


def knots(rng, m, t0=0.0):
    """Random knot times (m,) and points (2, m) with the last two points equal."""
    times = t0 + np.r_[0.0, np.cumsum(rng.uniform(0.2, 0.9, m - 1))]
    points = np.cumsum(rng.normal(scale=0.15, size=(2, m)), axis=1)
    points[:, -1] = points[:, -2]
    return times, points


def reference(kind, rng, m=14, t0=0.0):
    """Return a stationary-ending Drake reference of the given interpolation kind."""
    times, points = knots(rng, m, t0)
    if kind == 'zoh':
        return PiecewisePolynomial.ZeroOrderHold(times, points)
    if kind == 'foh':
        return PiecewisePolynomial.FirstOrderHold(times, points)
    if kind == 'cubic':
        slopes = rng.normal(scale=0.3, size=points.shape)
        slopes[:, -2:] = 0.0           # the last segment is constant
        return PiecewisePolynomial.CubicHermite(times, points, slopes)
    if kind == 'shape':
        return PiecewisePolynomial.CubicShapePreserving(times, points, True)
    raise ValueError(kind)


def drake_plan(pp, x0, Q=Q_ND, R=R_ND, height=HEIGHT):
    planner = ZmpPlanner()
    planner.Plan(pp, x0, height, GRAVITY, Q, R)
    return planner


def drake_series(planner, ts, getter, *args):
    return np.array([getattr(planner, getter)(t, *args).ravel() for t in ts])


@pytest.fixture(scope='module')
def lqr():
    return ZmpLqr(HEIGHT, Q_ND, R_ND, gravity=GRAVITY)


@pytest.mark.parametrize('kind, seed, t0', [('zoh', 0, 0.0), ('foh', 1, 0.0), ('cubic', 2, 0.0),
                                            ('shape', 3, 0.0), ('foh', 4, 37.5),
                                            ('cubic', 5, -3.0)])
def test_matches_drake(lqr, kind, seed, t0):
    rng = np.random.default_rng(seed)
    pp = reference(kind, rng, t0=t0)
    x0 = np.array([0.05, -0.1, 0.2, -0.15])
    planner = drake_plan(pp, x0)
    breaks, coefs = coefs_of(pp)
    assert coefs.shape[1] - 1 == {'zoh': 0, 'foh': 1, 'cubic': 3, 'shape': 3}[kind]
    # Drake is evaluated on [t0, t_f) (it would extrapolate beyond t_f).
    ts = np.r_[np.linspace(breaks[0], breaks[-1], 211)[:-1], breaks[:-1], breaks[1:-1] - 1e-9,
               breaks[1:-1] - 1e-13]
    assert np.max(np.abs(planner.get_Vxx() - lqr.S1)) <= TOL
    for method in ('fast', 'reference'):
        plan = lqr.solve(breaks, coefs, x0, method=method)
        assert np.allclose(plan.zmp_final, planner.get_final_desired_zmp().ravel(), atol=1e-14)
        assert np.max(np.abs(plan.zmp(ts) - drake_series(planner, ts, 'get_desired_zmp'))) <= TOL
        assert np.max(np.abs(plan.com(ts) - drake_series(planner, ts, 'get_nominal_com'))) <= TOL
        assert np.max(np.abs(plan.com_velocity(ts)
                             - drake_series(planner, ts, 'get_nominal_comd'))) <= TOL
        assert np.max(np.abs(plan.com_acceleration(ts)
                             - drake_series(planner, ts, 'get_nominal_comdd'))) <= TOL
        vx = drake_series(planner, ts, 'get_Vx')
        assert np.max(np.abs(plan.s2(ts) - vx)) <= TOL
        assert np.max(np.abs(vx)) > 0.05                  # s2 is not trivially zero
        states = rng.normal(scale=0.5, size=(ts.size, 4))
        u_drake = np.array([planner.ComputeOptimalCoMdd(t, x).ravel()
                            for t, x in zip(ts, states)])
        assert np.max(np.abs(plan.control(ts, states) - u_drake)) <= TOL


def test_x0_far_from_reference_matches_drake(lqr):
    rng = np.random.default_rng(7)
    pp = reference('foh', rng, m=6)
    x0 = np.array([12.0, -8.0, 3.0, 1.5])
    planner = drake_plan(pp, x0)
    breaks, coefs = coefs_of(pp)
    plan = lqr.solve(breaks, coefs, x0)
    ts = np.linspace(breaks[0], breaks[-1], 101)[:-1]
    assert np.max(np.abs(plan.com(ts) - drake_series(planner, ts, 'get_nominal_com'))) <= TOL
    assert np.max(np.abs(plan.com_velocity(ts)
                         - drake_series(planner, ts, 'get_nominal_comd'))) <= TOL


def test_one_constant_segment_matches_drake(lqr):
    points = np.array([[0.2, 0.2], [-0.1, -0.1]])
    pp = PiecewisePolynomial.ZeroOrderHold(np.array([0.0, 1.5]), points)
    x0 = np.array([0.0, 0.0, 0.3, 0.0])
    planner = drake_plan(pp, x0)
    breaks, coefs = coefs_of(pp)
    assert coefs.shape == (1, 1, 2)
    plan = lqr.solve(breaks, coefs, x0)
    ts = np.linspace(0, 1.5, 31)[:-1]
    assert np.max(np.abs(plan.com(ts) - drake_series(planner, ts, 'get_nominal_com'))) <= TOL
    assert np.max(np.abs(plan.s2(ts) - drake_series(planner, ts, 'get_Vx'))) <= TOL


def test_tiny_segments_match_drake(lqr):
    """Segments of 1e-4 s between ordinary ones."""
    times = np.r_[0.0, 0.5, 0.5001, 0.5002, 0.5003, 1.2, 1.2001, 2.0, 2.6]
    rng = np.random.default_rng(3)
    points = rng.normal(scale=0.2, size=(2, times.size))
    points[:, -1] = points[:, -2]
    pp = PiecewisePolynomial.FirstOrderHold(times, points)
    x0 = np.zeros(4)
    planner = drake_plan(pp, x0)
    breaks, coefs = coefs_of(pp)
    plan = lqr.solve(breaks, coefs, x0)
    ts = np.r_[np.linspace(0.499, 0.5004, 29), np.linspace(0, 2.6, 53)[:-1]]
    assert np.max(np.abs(plan.com(ts) - drake_series(planner, ts, 'get_nominal_com'))) <= TOL
    assert np.max(np.abs(plan.s2(ts) - drake_series(planner, ts, 'get_Vx'))) <= TOL


def test_10000_segments_match_drake(lqr):
    """Long horizon: 10,000 footstep-like segments over 4,000 s (fast path)."""
    n = 10000
    rng = np.random.default_rng(11)
    times = np.r_[0.0, np.cumsum(np.where(np.arange(n) % 2 == 0, 0.2, 0.6))]
    assert abs(times[-1] - 4000.0) < 1e-6
    points = np.zeros((2, n + 1))
    points[0] = 0.125 * np.arange(n + 1) + rng.normal(scale=0.01, size=n + 1)
    points[1] = np.where(np.arange(n + 1) % 4 < 2, 0.13, -0.13)
    points[:, -1] = points[:, -2]
    pp = PiecewisePolynomial.FirstOrderHold(times, points)
    x0 = np.array([0.0, 0.0, 0.0, 0.0])
    planner = drake_plan(pp, x0)
    breaks, coefs = coefs_of(pp)
    plan = lqr.solve(breaks, coefs, x0)
    assert plan.method == 'fast'
    ts = np.r_[rng.uniform(0, 4000, 300), np.linspace(0, 30, 50), np.linspace(3960, 4000, 50)]
    ts = ts[ts < times[-1]]
    for ours, getter in ((plan.com, 'get_nominal_com'), (plan.com_velocity, 'get_nominal_comd'),
                         (plan.s2, 'get_Vx')):
        got = ours(ts)
        assert np.all(np.isfinite(got))
        assert np.max(np.abs(got - drake_series(planner, ts, getter))) <= TOL


@pytest.mark.parametrize('interpolation', ['linear', 'cubic', 'cubic_clamped'])
def test_paper_walk_matches_drake(lqr, interpolation):
    """The paper's walk (config/paper_walk.yaml) through footsteps.py, against Drake."""
    ref = load_plan(config_path('paper_walk.yaml')).zmp_reference(interpolation, t0=1.5)
    points = ref.knot_points.T
    if interpolation == 'linear':
        pp = PiecewisePolynomial.FirstOrderHold(ref.knot_times, points)
    elif interpolation == 'cubic':   # shape-preserving cubic Hermite, zero end slopes
        pp = PiecewisePolynomial.CubicShapePreserving(ref.knot_times, points,
                                                      zero_end_point_derivatives=True)
    else:   # the clamped cubic spline is Drake's C2 cubic with zero end slopes
        pp = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
            ref.knot_times, points, np.zeros((2, 1)), np.zeros((2, 1)))
    x0 = np.r_[ref.value(ref.t_start), 0.05, -0.02]
    planner = drake_plan(pp, x0)
    plan = lqr.solve(ref.breaks, ref.coefs, x0)
    assert ref.segment_count == 34
    ts = np.r_[np.linspace(ref.t_start, ref.t_final, 401)[:-1], ref.breaks[1:-1] - 1e-13]
    assert np.max(np.abs(plan.zmp(ts) - drake_series(planner, ts, 'get_desired_zmp'))) <= 1e-12
    for ours, getter in ((plan.com, 'get_nominal_com'), (plan.com_velocity, 'get_nominal_comd'),
                         (plan.com_acceleration, 'get_nominal_comdd'), (plan.s2, 'get_Vx')):
        assert np.max(np.abs(ours(ts) - drake_series(planner, ts, getter))) <= TOL
    assert np.max(np.abs(plan.com(ref.t_final) - [2.0, 0.0])) < 0.05   # walked 2 m


@pytest.mark.parametrize('r_scale', [1e-9, 1e-6, 1e-3, 1.0])
def test_20_s_holds_match_drake_for_every_r(r_scale):
    """
    A 20 s hold mid-plan and a 20 s final hold, Q = I, R from 1e-9 I to I, every path.

    The previous reference path (exponentials from each segment's start) was
    6.6e8 m off here at R = 1e-3 I and 6.1e10 m at R = 1e-9 I (the default then).
    On 300 s holds Drake itself fails (NaN or a wrong s2), so those are checked
    against integration only (test_lqr_long_segments.py).
    """
    hold = 20.0
    times = np.array([0.0, 0.5, 1.0, 1.0 + hold, 1.5 + hold, 1.5 + 2 * hold])
    points = np.array([[0.0, 0.1, 0.2, 0.2, 0.4, 0.4], [0.0, 0.1, -0.1, -0.1, 0.1, 0.1]])
    pp = PiecewisePolynomial.FirstOrderHold(times, points)
    x0 = np.array([0.05, -0.02, 0.1, 0.0])
    Q, R = np.eye(2), r_scale * np.eye(2)
    planner = drake_plan(pp, x0, Q=Q, R=R, height=1.0)
    breaks, coefs = coefs_of(pp)
    lqr = ZmpLqr(1.0, Q, R, gravity=GRAVITY)
    ts = np.r_[np.linspace(0.0, times[-1], 801)[:-1], times[1:-1] - 1e-9]
    com = drake_series(planner, ts, 'get_nominal_com')
    comd = drake_series(planner, ts, 'get_nominal_comd')
    vx = drake_series(planner, ts, 'get_Vx')
    assert np.all(np.isfinite(com)) and np.max(np.abs(vx)) > 0.1
    methods = ['auto', 'reference'] + (['fast'] if lqr.fast_path_available else [])
    for method in methods:
        plan = lqr.solve(breaks, coefs, x0, method=method)
        assert np.max(np.abs(plan.com(ts) - com)) <= TOL, method
        assert np.max(np.abs(plan.com_velocity(ts) - comd)) <= TOL, method
        assert np.max(np.abs(plan.s2(ts) - vx)) <= TOL, method
