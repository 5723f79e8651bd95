"""Reconstruction of the published reference between its points."""

import numpy as np
import pytest

from zmp_lqr_ros.nodes.plan_messages import (com_reference_from_msg, com_reference_to_msg,
                                             lqr_gains_from_msg, lqr_gains_to_msg,
                                             TrajectoryArrays)
from zmp_lqr_ros.plan_files import load_plan
from zmp_lqr_ros.planner_parameters import PARAMETERS
from zmp_lqr_ros.replanning import WalkingSession
from zmp_lqr_ros.resources import config_path
from zmp_lqr_ros.trajectory_interpolation import (interval_index, linear_error_bound,
                                                  linear_interpolate, MessagePlan,
                                                  quintic_error_bound, quintic_hermite,
                                                  QuinticHermite)


def _quintic(t):
    c = np.array([0.3, -1.0, 2.0, 0.5, -0.7, 0.25])
    p = sum(ci * t ** i for i, ci in enumerate(c))
    v = sum(i * ci * t ** (i - 1) for i, ci in enumerate(c) if i >= 1)
    a = sum(i * (i - 1) * ci * t ** (i - 2) for i, ci in enumerate(c) if i >= 2)
    return p, v, a


def test_quintic_hermite_reproduces_quintics_and_derivatives():
    knots = np.array([0.0, 0.1, 0.35, 0.4, 1.0])
    p, v, a = _quintic(knots)
    interp = QuinticHermite(knots, p, v, a)
    t = np.linspace(0.0, 1.0, 777)
    for derivative, exact in enumerate(_quintic(t)):
        np.testing.assert_allclose(interp(t, derivative), exact, atol=1e-11)
    assert np.ndim(interp(0.2)) == 0  # scalar in, scalar out for 1-D data


def test_hermite_is_c2_at_knots_and_matches_data():
    rng = np.random.default_rng(3)
    knots = np.cumsum(rng.uniform(0.01, 0.2, 12))
    p, v, a = rng.normal(size=(3, 12, 2))
    interp = QuinticHermite(knots, p, v, a)
    eps = 1e-12
    for derivative, data in enumerate((p, v, a)):
        np.testing.assert_allclose(interp(knots, derivative), data, atol=1e-9)
        left = interp(knots[1:-1] - eps, derivative)
        right = interp(knots[1:-1] + eps, derivative)
        np.testing.assert_allclose(left, right, atol=1e-3)


def test_outside_the_span_evaluates_at_the_end_points():
    knots = np.array([1.0, 2.0])
    interp = QuinticHermite(knots, [0.0, 1.0], [0.5, 0.5], [0.0, 0.0])
    assert interp(-5.0) == pytest.approx(0.0)
    assert interp(9.0) == pytest.approx(1.0)
    lin = linear_interpolate(knots, np.array([[0.0], [2.0]]), [0.0, 1.5, 3.0])
    np.testing.assert_allclose(lin, [[0.0], [1.0], [2.0]])
    j, tau = interval_index(knots, np.array([2.0]))
    assert j[0] == 0 and tau[0] == pytest.approx(1.0)


def test_invalid_inputs_raise_value_error():
    with pytest.raises(ValueError, match='strictly increasing'):
        QuinticHermite([0.0, 0.0], [0, 1], [0, 0], [0, 0])
    with pytest.raises(ValueError, match='NaN'):
        QuinticHermite([0.0, 1.0], [0, np.nan], [0, 0], [0, 0])
    with pytest.raises(ValueError, match='shape'):
        QuinticHermite([0.0, 1.0], [0, 1, 2], [0, 0], [0, 0])
    with pytest.raises(ValueError, match='at least 2'):
        linear_interpolate([0.0], [1.0], 0.0)
    with pytest.raises(ValueError, match='derivative'):
        QuinticHermite([0.0, 1.0], [0, 1], [0, 0], [0, 0])(0.5, 3)


def test_error_bounds_hold_and_are_not_vacuous():
    lam = 3.2
    for h in (0.05, 0.2):
        knots = np.arange(0.0, 2.0 + h / 2, h)
        f = np.exp(lam * knots)
        t = np.linspace(0.0, knots[-1], 5001)
        err = np.abs(quintic_hermite(knots, f, lam * f, lam * lam * f, t) - np.exp(lam * t))
        bound = quintic_error_bound(h, lam ** 6 * np.exp(lam * knots[-1]))
        assert err.max() <= bound
        assert err.max() >= 1e-3 * bound
        lin = np.abs(linear_interpolate(knots, f, t) - np.exp(lam * t))
        lin_bound = linear_error_bound(h, lam ** 2 * np.exp(lam * knots[-1]))
        assert lin.max() <= lin_bound
        assert lin.max() >= 0.1 * lin_bound


# The stated accuracy of a plan rebuilt from its messages at the planner's default
# sample_period (doc/planner_node.md): COM, COM velocity, u and k2, ZMP, s2 (relative)
ACCURACY = {'com': 2e-6, 'com_velocity': 5e-5, 'u': 1e-3, 'k2': 1e-3, 'zmp': 1e-9, 's2': 0.01}


def _messages(replan, epoch_ns=0):
    """Return the com_reference and lqr_gains of a replan, through real messages and back."""
    s = replan.samples
    arrays = TrajectoryArrays(epoch_ns + s.start_ns, s.offsets_ns, s.com, s.com_velocity,
                              s.com_acceleration, s.zmp, s.zmp_velocity,
                              s.zmp_acceleration, s.com_z, s.gains, zmp_z=s.ground_z)
    return (com_reference_from_msg(com_reference_to_msg(arrays, 'world')),
            lqr_gains_from_msg(lqr_gains_to_msg(arrays, 'world')))


@pytest.mark.parametrize('interpolation', ['linear', 'cubic'])
def test_published_reference_reconstructs_the_exact_plan_at_1khz(interpolation):
    """The bridge's MessagePlan against ZmpPlan evaluated exactly, at the stated accuracy."""
    plan = load_plan(config_path('paper_walk.yaml'))
    session = WalkingSession(com_height=PARAMETERS['com_height'][0], Q=np.eye(2),
                             R=1e-3 * np.eye(2), interpolation=interpolation,
                             sample_period=PARAMETERS['sample_period'][0])
    for foot in (plan.initial_left, plan.initial_right):
        session.update_foot_pose(foot.side, foot.x, foot.y, 0.0, foot.yaw)
    session.update_com_state([0.05, -0.02, 0.1, 0.0])  # off-nominal: a transient to rebuild
    session.set_plan(plan.steps, t0=0.0, now=0.0)
    replan = session.replan(2.345)
    s = replan.samples
    assert np.all(np.diff(s.times) <= PARAMETERS['sample_period'][0] + 1e-9)
    rebuilt = MessagePlan(*_messages(replan))
    t = np.arange(s.times[0], s.times[-1], 1e-3)
    exact = replan.plan.evaluate(t)
    errors = {
        'com': np.abs(rebuilt.com(t) - exact.com).max(),
        'com_velocity': np.abs(rebuilt.com_velocity(t) - exact.com_velocity).max(),
        'u': np.abs(rebuilt.com_acceleration(t) - exact.com_acceleration).max(),
        'k2': np.abs(rebuilt.k2(t) - exact.k2).max(),
        'zmp': np.abs(rebuilt.zmp(t) - exact.zmp).max(),
        's2': np.abs(rebuilt.s2(t) - exact.s2).max() / np.abs(exact.s2).max(),
    }
    for name, bound in ACCURACY.items():
        assert errors[name] <= bound, (name, errors[name])
    # the per-tick one-pass query, against the exact plan too (and clamped outside the span)
    queries = np.concatenate([t[::37], [t[0] - 1.0, s.times[-1] + 5.0]])
    exact_at = replan.plan.evaluate(np.clip(queries, s.times[0], s.times[-1]))
    points = [rebuilt.at(ti) for ti in queries]
    s2_scale = np.abs(exact.s2).max()
    for name, field, bound in (('com', 'com', ACCURACY['com']),
                               ('com_velocity', 'com_velocity', ACCURACY['com_velocity']),
                               ('u', 'com_acceleration', ACCURACY['u']),
                               ('k2', 'k2', ACCURACY['k2']), ('zmp', 'zmp', ACCURACY['zmp'])):
        got = np.array([getattr(p, field) for p in points])
        assert np.abs(got - getattr(exact_at, field)).max() <= bound, name
    got_s2 = np.array([p.s2 for p in points])
    assert np.abs(got_s2 - exact_at.s2).max() / s2_scale <= ACCURACY['s2']
    # the control law of the rebuilt plan is eq. 20 of the exact one
    x = np.array([0.31, 0.02, 0.2, -0.05])
    for ti in t[::997]:
        np.testing.assert_allclose(rebuilt.control(ti, x), replan.plan.control(ti, x),
                                   atol=ACCURACY['u'] + ACCURACY['k2'])
    # k2 interpolated linearly between its own points (the former reconstruction) misses
    # the stated accuracy by two orders of magnitude: the bound is not vacuous
    k2_linear = linear_interpolate(s.times, s.k2, t)
    assert np.abs(k2_linear - exact.k2).max() > 30 * ACCURACY['k2']


def test_hermite_without_left_limit_points_would_fail():
    """The left-limit points 1 us before the ZMP breaks are what keeps the ZMP exact."""
    plan = load_plan(config_path('paper_walk.yaml'))
    session = WalkingSession(com_height=0.9, interpolation='linear')
    replan = session.set_plan(plan.steps, t0=0.0, now=0.0)
    s = replan.samples
    right_only = np.concatenate([[True], np.diff(s.offsets_ns) > 1000])
    assert (~right_only).sum() > 10
    t = np.arange(s.times[0], s.times[-1], 1e-3)
    zmp = QuinticHermite(s.times[right_only], s.zmp[right_only], s.zmp_velocity[right_only],
                         s.zmp_acceleration[right_only])
    assert np.abs(zmp(t) - replan.plan.zmp(t)).max() > 1e-3
