"""Reconstruction of the published reference between its points."""

import numpy as np
import pytest

from zmp_lqr_ros.footstep_plans import load_plan
from zmp_lqr_ros.replanning import WalkingSession
from zmp_lqr_ros.resources import config_path
from zmp_lqr_ros.trajectory_interpolation import (interval_index, linear_error_bound,
                                                  linear_interpolate, quintic_error_bound,
                                                  quintic_hermite, QuinticHermite)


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


@pytest.mark.parametrize('interpolation', ['linear', 'cubic'])
def test_published_reference_reconstructs_the_exact_plan_at_1khz(interpolation):
    plan = load_plan(config_path('paper_walk.yaml'))
    session = WalkingSession(com_height=0.9, Q=[[1.0, 0.2], [0.2, 0.8]],
                             R=[[0.1, 0.01], [0.01, 0.12]], interpolation=interpolation,
                             sample_period=0.05)
    for foot in (plan.initial_left, plan.initial_right):
        session.update_foot_pose(foot.side, foot.x, foot.y, 0.0, foot.yaw)
    session.update_com_state([0.05, -0.02, 0.1, 0.0])
    replan = session.set_plan(plan.steps, t0=0.0, now=2.345)
    s = replan.samples
    assert np.all(np.diff(s.times) <= 0.05 + 1e-9)
    t = np.arange(s.times[0], s.times[-1], 1e-3)
    exact_com = replan.plan.com(t)
    exact_zmp = replan.plan.zmp(t)
    com = QuinticHermite(s.times, s.com, s.com_velocity, s.com_acceleration)
    zmp = QuinticHermite(s.times, s.zmp, s.zmp_velocity, s.zmp_acceleration)
    assert np.abs(com(t) - exact_com).max() < 1e-4
    assert np.abs(zmp(t) - exact_zmp).max() < 1e-4
    # far tighter in fact: the documented bound for h = 0.05 s is ~1e-9 m
    assert np.abs(com(t) - exact_com).max() < 1e-8
    assert np.abs(com(t, 1) - replan.plan.com_velocity(t)).max() < 1e-6
    k2 = linear_interpolate(s.times, s.k2, t)
    k2_exact = replan.plan.k2(t)
    assert np.abs(k2 - k2_exact).max() < 0.01 * np.abs(k2_exact).max()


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
